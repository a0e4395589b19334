"""Wall-clock of the default command, ``python -m jaxsel.train``, as a user times it.

    python benchmarks/bench_cli.py [--runs 3] [--against DIR | --versus="FLAGS"] [--cache pair] [--json OUT.json] [-- ARGS...]

ARGS go to ``python -m jaxsel.train`` (none: the default run). ``--table NAME`` runs it on
one of ``quality_datasets``' tables written as a CSV (``--data FILE --target label``), as a
user with that table would: ``madelon`` (d = 500) and ``wide`` (d = 1,000) are the wide-data
figures. ``--smoke``: one tiny run (1 kg data, 512 steps, no polish), for the test suite.

Each run is a fresh process (interpreter start, imports, the simulated robot data, compile,
training, RF calibration, selection, test-split metrics, plots, mask.json): the figure the
"≤ 60 s on 2 cores, compile included" target is about. Printed per run: the process's
wall-clock, the run's own ``provenance.wall_clock_s`` (from ``train_run`` entry to mask.json),
its RF seconds, the subset and its RF reward. ``--against DIR`` runs a second checkout (a
``git worktree`` of another commit) alternately with this one, so that the ratio is read side
by side on the same machine state; this VM's speed drifts by 20 % between hours. ``--versus="FLAGS"``
does the same for this checkout with FLAGS added (``--versus=--front``: the whole
accuracy–size front against one default run). Every run starts on an empty persistent
compilation cache and an empty verdict store (its own temporary ``JAXSEL_COMPILATION_CACHE``
and ``JAXSEL_VERDICT_CACHE``); ``--cache pair`` follows each with a second run on what the
first left in both, as a user's second run would; ``--cache pair-compile`` with a second run
on the compiled programs alone (an empty verdict store: the compile's share).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from machine import machine_line  # noqa: E402

from jaxsel.io.atomic import write_json  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def one_run(checkout: Path, args: list[str], cache: str, verdicts: str) -> dict:
    """One ``python -m jaxsel.train`` in a fresh process from ``checkout``, its persistent
    compilation cache in the folder ``cache`` and its verdict store in ``verdicts``; its
    figures."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
        env |= {
            "PYTHONPATH": str(checkout),
            "JAXSEL_COMPILATION_CACHE": cache,
            "JAXSEL_VERDICT_CACHE": verdicts,
        }
        cmd = [sys.executable, "-m", "jaxsel.train", "--out", str(out), "--no-progress", *args]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=checkout, env=env, capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} exited {proc.returncode}: {proc.stderr.strip()}")
        doc = json.loads((out / "mask.json").read_text())
    return {
        "process_s": seconds,
        "train_run_s": doc["provenance"]["wall_clock_s"],
        "rf_s": doc["provenance"]["rf_seconds"],
        "selected": doc["selected"],
        "rf_reward": doc["reward"]["rf"]["total"],
        "front": [{"k": p["k"], "count_penalty": p["count_penalty"]} for p in doc.get("front", [])],
    }


def write_table_csv(name: str) -> str:
    """The whole ``quality_datasets`` table ``name`` as a CSV in a temporary folder: its
    feature columns, then ``label``."""
    import numpy as np
    from quality_datasets import TABLES, table

    if name not in TABLES:
        raise SystemExit(f"--table must be one of {', '.join(TABLES)}, got {name!r}")
    t = table(name)
    path = Path(tempfile.mkdtemp()) / f"{name}.csv"
    data = np.column_stack([t.X, t.y])
    fmt = ["%.6g"] * t.X.shape[1] + ["%d"]
    np.savetxt(
        path,
        data,
        fmt=fmt,
        delimiter=",",
        header=",".join([*t.feature_names, "label"]),
        comments="",
    )
    return str(path)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    extra = argv[argv.index("--") + 1 :] if "--" in argv else []
    own = argv[: argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--against", help="another checkout to run alternately with this one")
    ap.add_argument("--versus", help="flags for a second variant of this checkout, run alternately")
    ap.add_argument("--json")
    ap.add_argument("--smoke", action="store_true", help="one tiny run, for the test suite")
    ap.add_argument("--table", help="a quality_datasets table (madelon, wide, …) as the data")
    ap.add_argument(
        "--cache",
        choices=["cold", "pair", "pair-compile"],
        default="cold",
        help="cold: every run on an empty compilation cache and verdict store; pair: every "
        "run twice, the second on what the first left (a user's second run); pair-compile: "
        "the second on the first's compiled programs alone",
    )
    args = ap.parse_args(own)
    if args.table:
        extra = ["--data", write_table_csv(args.table), "--target", "label", *extra]
    if args.smoke:
        args.runs = 1
        extra = extra or ["--conditions", "1", "--total-steps", "512", "--polish-fits", "0"]
    print(machine_line())
    if args.against and args.versus:
        raise SystemExit("error: --against or --versus, not both")
    checkouts = {"this": (ROOT, extra)}
    if args.against:
        checkouts["against"] = (Path(args.against).resolve(), extra)
    if args.versus:
        checkouts["versus"] = (ROOT, [*extra, *shlex.split(args.versus)])
    paired = args.cache != "cold"
    if paired:
        checkouts = {f"{n} {order}": v for n, v in checkouts.items() for order in ("1st", "2nd")}
    rows = []
    for i in range(args.runs):
        for name, (path, flags) in checkouts.items():
            second = name.endswith(" 2nd")
            if not second:  # a first run: an empty cache and store
                cache = tempfile.mkdtemp(prefix="jaxsel-bench-xla-")
            if not second or args.cache == "pair-compile":
                verdicts = tempfile.mkdtemp(prefix="jaxsel-bench-verdicts-")
            r = one_run(path, flags, cache, verdicts) | {"checkout": name, "run": i}
            rows.append(r)
            print(
                f"{name:8s} run {i}: process {r['process_s']:.1f} s, train_run "
                f"{r['train_run_s']:.1f} s (RF {r['rf_s']:.1f} s), {len(r['selected'])} features, "
                f"RF reward {r['rf_reward']:.4f}"
                + (f", front k {[p['k'] for p in r['front']]}" if r["front"] else ""),
                flush=True,
            )
    print("\n| checkout | runs | process s (mean, min–max) | train_run s (mean) | RF s (mean) |")
    print("|---|---|---|---|---|")
    for name in checkouts:
        mine = [r for r in rows if r["checkout"] == name]
        p = [r["process_s"] for r in mine]
        print(
            f"| {name} | {len(mine)} | {sum(p) / len(p):.1f} ({min(p):.1f}–{max(p):.1f}) | "
            f"{sum(r['train_run_s'] for r in mine) / len(mine):.1f} | "
            f"{sum(r['rf_s'] for r in mine) / len(mine):.1f} |"
        )
    if paired:
        for name in [n for n in checkouts if n.endswith(" 1st")]:
            first, second = (
                sum(r["process_s"] for r in rows if r["checkout"] == n) / args.runs
                for n in (name, name.replace("1st", "2nd"))
            )
            print(f"\n{name[:-4]}: second run / first (process): {second / first:.3f}")
    elif len(checkouts) > 1:
        other = next(n for n in checkouts if n != "this")
        mean = {
            n: sum(r["process_s"] for r in rows if r["checkout"] == n) / args.runs
            for n in checkouts
        }
        if args.versus:
            print(f"\nwith {args.versus} / without (process): {mean[other] / mean['this']:.3f}")
        else:
            print(f"\nthis / against (process): {mean['this'] / mean[other]:.3f}")
    if args.json:
        doc = {
            "machine": machine_line(),
            "args": extra,
            "versus": args.versus,
            "cache": args.cache,
            "runs": rows,
        }
        write_json(args.json, doc)


if __name__ == "__main__":
    main()
