"""Joining the processes of one run: the ``Cluster`` the flags or environment describe, a
jaxsel rendezvous on the coordinator's port + 1 that refuses cleanly what JAX's runtime would
abort on after a long wait, then ``jax.distributed.initialize``, and the watchdog that ends
every process at once when one of them dies (``jaxsel.distributed``'s docstring)."""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import sys
import threading
import time

import jax

from jaxsel.errors import JaxselError

COORDINATOR_ENV = "JAX_COORDINATOR_ADDRESS"  # read by jax.distributed.initialize itself
NUM_PROCESSES_ENV = "JAX_NUM_PROCESSES"
PROCESS_ID_ENV = "JAX_PROCESS_ID"
_BYE = b"B"


@dataclasses.dataclass(frozen=True)
class Cluster:
    """Where this process sits in a multi-process run."""

    coordinator: str  # HOST:PORT of process 0; jaxsel's rendezvous listens on PORT + 1
    num_processes: int
    process_id: int
    timeout: float = 120.0  # seconds to wait for the coordinator and for every process to join

    @property
    def host(self) -> str:
        return self.coordinator.rsplit(":", 1)[0].strip("[]")

    @property
    def port(self) -> int:
        return int(self.coordinator.rsplit(":", 1)[1])


def cluster_from(coordinator=None, num_processes=None, process_id=None, timeout=120.0):
    """The ``Cluster`` that flags (else ``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES``,
    ``JAX_PROCESS_ID``) describe, checked; None where none of them is set (one process)."""
    coordinator = coordinator or os.environ.get(COORDINATOR_ENV) or None
    num_processes = _int_or_env(num_processes, NUM_PROCESSES_ENV, "num_processes")
    process_id = _int_or_env(process_id, PROCESS_ID_ENV, "process_id")
    if coordinator is None and num_processes is None and process_id is None:
        return None
    if coordinator is None or num_processes is None or process_id is None:
        raise JaxselError(
            "a multi-process run needs all of coordinator HOST:PORT, num_processes N and "
            "process_id I (or JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES, JAX_PROCESS_ID)",
            mentions=("coordinator", "num_processes", "process_id"),
        )
    host, sep, port = coordinator.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65535:
        raise JaxselError(
            f"coordinator must be HOST:PORT with a port below 65535, got {coordinator!r}",
            "coordinator",
        )
    if num_processes < 1:
        raise JaxselError(f"num_processes must be at least 1, got {num_processes}", "num_processes")
    if not 0 <= process_id < num_processes:
        raise JaxselError(
            f"process_id must lie in 0..{num_processes - 1} (num_processes {num_processes}), "
            f"got {process_id}",
            "process_id",
            mentions=("num_processes",),
        )
    if not timeout > 0:
        raise JaxselError(f"timeout must be positive, got {timeout}", "timeout")
    return Cluster(coordinator, num_processes, process_id, float(timeout))


def _int_or_env(value, env, param):
    if value is not None:
        return value
    text = os.environ.get(env)
    if text is None or text == "":
        return None
    try:
        return int(text)
    except ValueError:
        raise JaxselError(f"{env} (for {param}) must be an integer, got {text!r}") from None


class _Watchdog:
    """The open rendezvous connections; a peer's connection closing without a goodbye ends
    this process with one line on stderr and exit code 2."""

    def __init__(self, cluster: Cluster, peers: dict[int, socket.socket]):
        self.cluster, self.peers = cluster, peers
        self.finished: set[int] = set()
        for pid, conn in peers.items():
            conn.settimeout(None)
            _keepalive(conn)
            threading.Thread(target=self._watch, args=(pid, conn), daemon=True).start()

    def _watch(self, pid: int, conn: socket.socket) -> None:
        try:
            while True:
                data = conn.recv(64)
                if not data:
                    break
                if _BYE in data:
                    self.finished.add(pid)
                    return
        except OSError:
            pass
        if pid not in self.finished:
            who = "process 0 (the coordinator)" if pid == 0 else f"process {pid}"
            sys.stderr.write(
                f"error: {who} of {self.cluster.num_processes} stopped before the run ended; "
                "this process stops too (rerun every process, resuming, to continue from the "
                "last checkpoint)\n"
            )
            sys.stderr.flush()
            os._exit(2)

    def goodbye(self) -> None:
        for conn in self.peers.values():
            try:
                conn.sendall(_BYE)
            except OSError:
                pass


_state: dict = {"cluster": None, "watchdog": None}


def start(cluster: Cluster) -> None:
    """Join ``cluster``: the rendezvous (clean refusals), then ``jax.distributed.initialize``,
    then the watchdog. Before anything else touches a JAX device."""
    if cluster.process_id == 0:
        peers = _host_rendezvous(cluster)
    else:
        peers = {0: _join_rendezvous(cluster)}
    jax.distributed.initialize(
        coordinator_address=cluster.coordinator,
        num_processes=cluster.num_processes,
        process_id=cluster.process_id,
        initialization_timeout=max(1, int(cluster.timeout)),
    )
    _state["cluster"] = cluster
    _state["watchdog"] = _Watchdog(cluster, peers)


def finish() -> None:
    """Tell the other processes that this one is done with every collective step, so that its
    exit is not reported as a failure."""
    if _state["watchdog"] is not None:
        _state["watchdog"].goodbye()


def _host_rendezvous(cluster: Cluster) -> dict[int, socket.socket]:
    """Process 0: accept the other processes' hellos on PORT + 1 and check them."""
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        server.bind(("", cluster.port + 1))
    except OSError as exc:
        raise JaxselError(
            f"process 0 cannot listen on port {cluster.port + 1} (the coordinator's port + 1, "
            f"jaxsel's rendezvous): {exc.strerror or exc}"
        ) from None
    server.listen(cluster.num_processes)
    deadline = time.monotonic() + cluster.timeout
    peers: dict[int, socket.socket] = {}
    try:
        while len(peers) < cluster.num_processes - 1:
            server.settimeout(max(0.01, deadline - time.monotonic()))
            try:
                conn, _ = server.accept()
            except TimeoutError:
                missing = sorted(set(range(1, cluster.num_processes)) - set(peers))
                raise JaxselError(
                    f"process(es) {', '.join(map(str, missing))} of {cluster.num_processes} did "
                    f"not join within {cluster.timeout:g} s (timeout)",
                    mentions=("timeout",),
                ) from None
            conn.settimeout(max(0.01, deadline - time.monotonic()))
            try:
                hello = _read_line(conn)
            except TimeoutError:  # connected but said nothing: not a jaxsel process
                hello = None
            problem = _check_hello(hello, cluster, peers)
            if problem:
                _send_line(conn, {"error": problem})
                for other in peers.values():
                    _send_line(other, {"error": problem})
                raise JaxselError(problem, mentions=HELLO_PARAMS)
            peers[hello["id"]] = conn
        for conn in peers.values():
            _send_line(conn, {"ok": True})
    except BaseException:
        for conn in peers.values():
            conn.close()
        raise
    finally:
        server.close()
    return peers


# The parameters a rendezvous refusal names (a command renames them to its flags).
HELLO_PARAMS = ("num_processes", "process_id")


def _check_hello(hello, cluster: Cluster, peers) -> str | None:
    if not isinstance(hello, dict) or not isinstance(hello.get("id"), int):
        return f"something that is not a jaxsel process connected to port {cluster.port + 1}"
    pid, n = hello["id"], hello.get("n")
    if n != cluster.num_processes:
        return (
            f"mismatched process counts: process {pid} was started with num_processes {n}, "
            f"process 0 with {cluster.num_processes}"
        )
    if pid in peers or pid == 0:
        return f"two processes were started with process_id {pid}"
    return None


def _join_rendezvous(cluster: Cluster) -> socket.socket:
    """Process I > 0: reach process 0 (retrying until the timeout), say who this is, wait for
    every process to join."""
    deadline = time.monotonic() + cluster.timeout
    where = f"{cluster.host}:{cluster.port + 1}"
    while True:
        try:
            conn = socket.create_connection(
                (cluster.host, cluster.port + 1), timeout=max(0.01, deadline - time.monotonic())
            )
            break
        except OSError as exc:
            if time.monotonic() >= deadline:
                raise JaxselError(
                    f"coordinator {cluster.coordinator} unreachable: no jaxsel process 0 "
                    f"answered on {where} within {cluster.timeout:g} s "
                    f"({exc.strerror or exc}; timeout)",
                    mentions=("timeout",),
                ) from None
            time.sleep(0.2)
    try:
        conn.settimeout(max(0.01, deadline - time.monotonic()))
        _send_line(conn, {"id": cluster.process_id, "n": cluster.num_processes})
        reply = _read_line(conn)
    except TimeoutError:
        conn.close()
        raise JaxselError(
            f"process 0 at {where} did not see all {cluster.num_processes} processes join "
            f"within {cluster.timeout:g} s (timeout)",
            mentions=("timeout",),
        ) from None
    if not isinstance(reply, dict) or not reply.get("ok"):
        conn.close()
        problem = reply.get("error") if isinstance(reply, dict) else None
        raise JaxselError(
            problem or f"process 0 at {where} closed the rendezvous", mentions=HELLO_PARAMS
        )
    return conn


def _send_line(conn: socket.socket, obj) -> None:
    try:
        conn.sendall((json.dumps(obj) + "\n").encode())
    except OSError:
        pass


def _read_line(conn: socket.socket):
    buf = b""
    while not buf.endswith(b"\n"):
        try:
            part = conn.recv(4096)
        except TimeoutError:  # an OSError too, but the caller's to report
            raise
        except OSError:
            return None
        if not part:
            return None
        buf += part
        if len(buf) > 65536:
            return None
    try:
        return json.loads(buf)
    except ValueError:
        return None


def _keepalive(conn: socket.socket) -> None:
    """TCP keepalive probes, so that a host lost without closing its connections (a network
    cut, a power loss) is noticed within about 15 s."""
    conn.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
    for name, value in (("TCP_KEEPIDLE", 5), ("TCP_KEEPINTVL", 2), ("TCP_KEEPCNT", 4)):
        if hasattr(socket, name):
            conn.setsockopt(socket.IPPROTO_TCP, getattr(socket, name), value)
