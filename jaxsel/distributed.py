"""One run over several processes (and hosts) on JAX's distributed runtime.

``start(Cluster)`` joins the processes in two steps. First a jaxsel rendezvous on the
coordinator's port + 1, which refuses what JAX's runtime would answer with an abort after a
long wait: an unreachable coordinator, process ids out of range or repeated, mismatched process
counts, a process that never joins, each a one-line ``JaxselError`` after at most
``timeout`` seconds. Then ``jax.distributed.initialize`` on the coordinator's port, which
makes every process's devices one global mesh.

The rendezvous connections stay open as a watchdog: a process that dies (even by SIGKILL)
closes them, and every other process then prints one line and exits with code 2 at once
instead of waiting in a collective for JAX's heartbeat timeout. A process that finishes says so
first (``finish``), so its exit is not taken for a failure.

The rest is what the run needs of several processes: which process this is, the agents'
arrays placed on the global mesh (``to_global``) and brought back whole (``gather``), and
host work spread over the processes with every process getting every result
(``spread_rows``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import sys
import threading
import time

import jax
import numpy as np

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


# --------------------------------------------------------------------------- joining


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
                "this process stops too (rerun every process with --resume to continue from "
                "the last checkpoint)\n"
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
                    f"not join within {cluster.timeout:g} s (--distributed-timeout)"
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
                raise JaxselError(problem)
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


def _check_hello(hello, cluster: Cluster, peers) -> str | None:
    if not isinstance(hello, dict) or not isinstance(hello.get("id"), int):
        return f"something that is not a jaxsel process connected to port {cluster.port + 1}"
    pid, n = hello["id"], hello.get("n")
    if n != cluster.num_processes:
        return (
            f"mismatched process counts: process {pid} was started with --num-processes {n}, "
            f"process 0 with {cluster.num_processes}"
        )
    if pid in peers or pid == 0:
        return f"two processes were started with --process-id {pid}"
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
                    f"({exc.strerror or exc}; --distributed-timeout)"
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
            f"within {cluster.timeout:g} s (--distributed-timeout)"
        ) from None
    if not isinstance(reply, dict) or not reply.get("ok"):
        conn.close()
        problem = reply.get("error") if isinstance(reply, dict) else None
        raise JaxselError(problem or f"process 0 at {where} closed the rendezvous")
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


# --------------------------------------------------------------------------- the run's needs


def process_count() -> int:
    return jax.process_count()


def multi_process() -> bool:
    return jax.process_count() > 1


def is_primary() -> bool:
    """Process 0: the one that writes the run's files."""
    return jax.process_index() == 0


def global_devices(count: int | None) -> list:
    """``count`` devices of the global mesh, the same number from every process (all of them
    where ``count`` is None)."""
    available = jax.devices()
    n_proc = jax.process_count()
    count = len(available) if count is None else count
    if count > len(available):
        raise JaxselError(
            f"devices {count}: only {len(available)} device(s) in the global mesh of "
            f"{n_proc} process(es) (on CPU, more per process: "
            "XLA_FLAGS=--xla_force_host_platform_device_count=N)",
            "devices",
        )
    if count % n_proc:
        raise JaxselError(
            f"devices {count} does not split evenly over {n_proc} processes: give a multiple "
            f"of {n_proc}",
            "devices",
        )
    per = count // n_proc
    by_process: dict[int, list] = {}
    for d in available:
        by_process.setdefault(d.process_index, []).append(d)
    return [d for p in sorted(by_process) for d in by_process[p][:per]]


def to_global(tree, sharding):
    """Host values (the same on every process) placed on ``sharding``; one process:
    ``jax.device_put``."""
    if not multi_process():
        return jax.device_put(tree, sharding)

    def place(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

    return jax.tree_util.tree_map(place, tree)


def gather(tree):
    """Numpy copies of ``tree``'s arrays, whole on every process (a collective where the run
    spans processes: every process must call it at the same point)."""
    if not multi_process():
        return jax.tree_util.tree_map(np.asarray, tree)
    from jax.experimental import multihost_utils

    def whole(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(x)

    return jax.tree_util.tree_map(whole, tree)


def replicated(tree):
    """``tree``'s arrays as numpy, so that a program over the global mesh takes them as the
    same value on every process; one process: unchanged."""
    if not multi_process():
        return tree
    return jax.tree_util.tree_map(
        lambda x: np.asarray(x) if isinstance(x, jax.Array | np.ndarray) else x, tree
    )


def spread_rows(items: list, owners: list[int], compute, width: int) -> np.ndarray:
    """(len(items), width) rows, row i computed as ``compute(items[i])`` by process
    ``owners[i]`` alone and then known to every process (a collective: every process calls it
    with the same ``items`` and ``owners``). One process computes them all."""
    out = np.zeros((len(items), width))
    if not multi_process():
        for i, item in enumerate(items):
            out[i] = compute(item)
        return out

    me = jax.process_index()
    for i, item in enumerate(items):
        if owners[i] == me:
            out[i] = compute(item)
    every = _allgather_exact(out)  # (P, n, width)
    return every[np.asarray(owners, int), np.arange(len(items))]


def _allgather_exact(x: np.ndarray) -> np.ndarray:
    """(P, *x.shape) float64 from every process, bit for bit: sent as uint32 words, since JAX
    without x64 would carry float64 as float32."""
    from jax.experimental import multihost_utils

    words = np.ascontiguousarray(x, np.float64).view(np.uint32)  # last axis doubled
    every = np.asarray(multihost_utils.process_allgather(words))
    return np.ascontiguousarray(every, np.uint32).view(np.float64)


def barrier(name: str) -> None:
    """Every process waits here for the others; one process: nothing."""
    if multi_process():
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)


def check_same(value, what: str) -> None:
    """Refuse, on every process, a ``value`` that is not the same on all of them (a collective):
    decisions each process makes on the gathered verdicts must agree, which holds where every
    host runs the same software on the same kind of CPU."""
    if not multi_process():
        return

    every = _allgather_exact(np.asarray(value, np.float64).reshape(1, -1))
    if not (every == every[:1]).all():
        raise JaxselError(
            f"the processes disagree on {what}: run every process with the same jaxsel, jax and "
            "data, on hosts of the same kind"
        )


def each_process(value: float) -> list[float]:
    """Every process's ``value``, in process order (a collective); one process: [value]."""
    if not multi_process():
        return [float(value)]

    return [float(x) for x in _allgather_exact(np.asarray([value], np.float64)).ravel()]
