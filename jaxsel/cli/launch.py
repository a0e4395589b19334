"""``python -m jaxsel.launch -n N -- <train arguments>``: one run as N local processes.

Starts N copies of ``python -m jaxsel.train`` on this machine, joined over 127.0.0.1 on a free
port pair (``--coordinator``, ``--num-processes``, ``--process-id`` added to the arguments),
each with ``--cpu-devices`` CPU devices. Their output passes through; process 0 writes the run's
files and prints the summary. Where one process fails the others stop by themselves (each
exits with code 2 as soon as a peer's connection drops); any still running after ``--grace``
seconds are terminated. The exit code is the first failure's, else 0.

On N real hosts, run on each (I = 0 … N-1, HOST0 the first host's address, --out on storage
every host shares)::

    python -m jaxsel.train <arguments> --coordinator HOST0:PORT --num-processes N --process-id I
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time

from jaxsel.cli.common import ArgumentParser, HelpFormatter, cli_main
from jaxsel.errors import JaxselError

OWN_FLAGS = ("--coordinator", "--num-processes", "--process-id")


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(
        prog="python -m jaxsel.launch",
        description=__doc__.split("\n\n")[0].split(": ", 1)[1],
        formatter_class=HelpFormatter,
    )
    ap.add_argument("-n", "--num-processes", type=int, required=True, help="processes to start")
    ap.add_argument(
        "--cpu-devices",
        type=int,
        default=1,
        help="CPU devices per process (XLA_FLAGS=--xla_force_host_platform_device_count)",
    )
    ap.add_argument(
        "--cores",
        help="pin process I to the I-th comma-separated CPU core list, e.g. '0;1' or '0-1;2-3' "
        "(Linux; default: unpinned)",
    )
    ap.add_argument(
        "--grace",
        type=float,
        default=60.0,
        help="seconds the other processes get to stop by themselves after one fails",
    )
    ap.add_argument(
        "train_args", nargs=argparse.REMAINDER, help="-- then python -m jaxsel.train's arguments"
    )
    return ap


def free_port_pair() -> int:
    """A port P with P and P + 1 both free on 127.0.0.1 (JAX's coordinator and jaxsel's
    rendezvous)."""
    for _ in range(100):
        with socket.socket() as a:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            if port >= 65534:
                continue
            with socket.socket() as b:
                try:
                    b.bind(("127.0.0.1", port + 1))
                except OSError:
                    continue
        return port
    raise JaxselError("no free pair of ports on 127.0.0.1")


def _core_sets(text, n) -> list[set[int]] | None:
    if text is None:
        return None
    groups = text.split(";")
    if len(groups) != n:
        raise JaxselError(f"--cores gives {len(groups)} core list(s) for {n} processes")
    sets = []
    for g in groups:
        cores = set()
        for part in g.split(","):
            lo, _, hi = part.partition("-")
            if not lo.strip().isdigit() or (hi and not hi.strip().isdigit()):
                raise JaxselError(f"--cores: {g!r} is not a core list like 0,2 or 0-3")
            cores.update(range(int(lo), int(hi or lo) + 1))
        sets.append(cores)
    if hasattr(os, "sched_getaffinity"):
        have = os.sched_getaffinity(0)
        for cores in sets:
            if not cores <= have:
                raise JaxselError(
                    f"--cores: core(s) {sorted(cores - have)} not available (have {sorted(have)})"
                )
    return sets


def child_env(cpu_devices: int) -> dict:
    env = dict(os.environ)
    flags = [f for f in env.get("XLA_FLAGS", "").split() if "device_count" not in f]
    env["XLA_FLAGS"] = " ".join([*flags, f"--xla_force_host_platform_device_count={cpu_devices}"])
    env.setdefault("JAX_PLATFORMS", "cpu")
    return env


@cli_main
def main(argv=None):
    args = build_parser().parse_args(argv)
    train_args = args.train_args[1:] if args.train_args[:1] == ["--"] else args.train_args
    n = args.num_processes
    if n < 1:
        raise JaxselError(f"-n must be at least 1, got {n}")
    if args.cpu_devices < 1:
        raise JaxselError(f"--cpu-devices must be at least 1, got {args.cpu_devices}")
    for flag in OWN_FLAGS:
        if any(a == flag or a.startswith(flag + "=") for a in train_args):
            raise JaxselError(f"jaxsel.launch sets {flag} itself: leave it out of the arguments")
    cores = _core_sets(args.cores, n)
    port = free_port_pair()
    env = child_env(args.cpu_devices)
    procs = []
    for i in range(n):
        cmd = [
            sys.executable, "-m", "jaxsel.train", *train_args,
            "--coordinator", f"127.0.0.1:{port}", "--num-processes", str(n), "--process-id", str(i),
        ]  # fmt: skip
        pin = None if cores is None else (lambda c=cores[i]: os.sched_setaffinity(0, c))
        procs.append(subprocess.Popen(cmd, env=env, preexec_fn=pin))
    raise SystemExit(wait_all(procs, args.grace))


def wait_all(procs, grace: float) -> int:
    """Wait for every process; after the first failure give the rest ``grace`` seconds, then
    terminate them. The first failure's exit code, else 0."""
    failed_at, code = None, 0
    try:
        while True:
            codes = [p.poll() for p in procs]
            if all(c is not None for c in codes):
                break
            bad = [c for c in codes if c not in (None, 0)]
            if bad and failed_at is None:
                failed_at, code = time.monotonic(), _exit_code(bad[0])
            if failed_at is not None and time.monotonic() - failed_at > grace:
                for p in procs:
                    if p.poll() is None:
                        p.terminate()
            time.sleep(0.1)
    except KeyboardInterrupt:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            p.wait()
        return 130
    if code == 0:
        bad = [c for c in (p.returncode for p in procs) if c != 0]
        code = _exit_code(bad[0]) if bad else 0
    return code


def _exit_code(returncode: int) -> int:
    return 128 - returncode if returncode < 0 else returncode


if __name__ == "__main__":
    main()
