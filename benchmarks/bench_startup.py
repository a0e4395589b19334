"""Seconds from the keystroke to the answer for what needs no training: ``--help`` and a usage
error of ``python -m jaxsel.train``, and to the first line a default run prints on a terminal
(a pseudo-terminal; the run is stopped there), each a fresh process, median of ``--runs``.

    python benchmarks/bench_startup.py [--runs 5] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import os
import pty
import select
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from machine import machine_line  # noqa: E402

from jaxsel.io.atomic import write_json  # noqa: E402

CASES = {"--help": ["--help"], "usage error": ["--frobnicate"]}


def seconds(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "jaxsel.train", *argv], capture_output=True, check=False)
    return time.perf_counter() - t0


def first_line_seconds(timeout: float = 60.0) -> float:
    """Seconds until a default run's first output byte on a terminal."""
    leader, follower = pty.openpty()
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-m", "jaxsel.train", "--out", out],
            stdin=follower,
            stdout=follower,
            stderr=follower,
        )
        os.close(follower)
        try:
            ready, _, _ = select.select([leader], [], [], timeout)
            took = time.perf_counter() - t0
            if not ready or not os.read(leader, 1024).strip():
                raise RuntimeError(f"no output within {timeout:g} s")
            return took
        finally:
            proc.kill()
            proc.wait()
            os.close(leader)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    print(machine_line())
    out = {}
    for name, case in CASES.items():
        times = [seconds(case) for _ in range(args.runs)]
        out[name] = {"median_s": statistics.median(times), "runs_s": times}
        print(
            f"python -m jaxsel.train {' '.join(case)}: median {out[name]['median_s']:.2f} s "
            f"over {args.runs} runs (min {min(times):.2f}, max {max(times):.2f})"
        )
    times = [first_line_seconds() for _ in range(args.runs)]
    out["first line of a run"] = {"median_s": statistics.median(times), "runs_s": times}
    print(
        f"python -m jaxsel.train, first line on a terminal: median {statistics.median(times):.2f} "
        f"s over {args.runs} runs (min {min(times):.2f}, max {max(times):.2f})"
    )
    if args.json:
        write_json(args.json, {"machine": machine_line(), "cases": out})


if __name__ == "__main__":
    main()
