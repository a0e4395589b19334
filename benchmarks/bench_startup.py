"""Seconds from the keystroke to the answer for what needs no training: ``--help`` and a usage
error of ``python -m jaxsel.train``, each a fresh process, median of ``--runs``.

    python benchmarks/bench_startup.py [--runs 5] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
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
    if args.json:
        write_json(args.json, {"machine": machine_line(), "cases": out})


if __name__ == "__main__":
    main()
