"""A 16-agent grid laid out three ways on this machine's cores: 1 process × 1 core, 1 process ×
2 cores (two CPU devices, ``--devices 2``), 2 processes × 1 core (``python -m jaxsel.launch -n
2``, one device each).

    python benchmarks/bench_distributed.py                 # the robot data, 16 agents
    python benchmarks/bench_distributed.py --total-steps 20480 --layouts 1x1,2x1

Each layout is one fresh ``python -m jaxsel.train`` run (or two, joined) pinned to its cores
with ``sched_setaffinity``: compile, training with RF calibration, selection with its RF
verification and polish, test-split metrics, mask.json. Printed per layout: the wall-clock of
the whole command, the training's env-steps/s (the chunks after the first, which compiles),
the RF seconds of each process (``provenance.rf_seconds_per_process``) and whether the
selection equals the first layout's. Writes ``--json`` (default
``benchmarks/results/distributed.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from machine import machine_line  # noqa: E402

from jaxsel.io.atomic import write_json  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
GRID = ["--grid", "lr=1e-4,3e-4", "clip=0.2,0.3", "--seeds", "0,1,2,3"]  # 2 × 2 × 4 = 16
LAYOUTS = {  # name: (processes, cores per process)
    "1x1": (1, 1),
    "1x2": (1, 2),
    "2x1": (2, 1),
}


def command(layout: str, out: Path, train_args: list[str]) -> tuple[list[str], dict, object]:
    """The command, environment and affinity setter of one layout."""
    procs, cores = LAYOUTS[layout]
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT))
    args = [*train_args, "--out", str(out), "--no-progress"]
    if procs == 1:
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={cores}"
        cmd = [sys.executable, "-m", "jaxsel.train", *args, "--devices", str(cores)]
        pin = set(range(cores))
        return cmd, env, lambda: os.sched_setaffinity(0, pin)
    spec = ";".join(
        f"{i * cores}-{(i + 1) * cores - 1}" if cores > 1 else str(i) for i in range(procs)
    )
    cmd = [
        sys.executable, "-m", "jaxsel.launch", "-n", str(procs), "--cpu-devices", str(cores),
        "--cores", spec, "--", *args,
    ]  # fmt: skip
    return cmd, env, None


def run_layout(layout: str, train_args: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd, env, pin = command(layout, out, train_args)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=env, preexec_fn=pin, capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"{layout}: exited {proc.returncode}: {proc.stderr.strip()[-2000:]}")
        doc = json.loads((out / "mask.json").read_text())
        lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    agents = len(doc["agents"])
    per_chunk = [
        (x["env_steps_per_agent"] - (lines[i - 1]["env_steps_per_agent"] if i else 0)) * agents
        for i, x in enumerate(lines)
    ]
    steady = sum(per_chunk[1:]) / sum(x["train_seconds"] for x in lines[1:])
    prov = doc["provenance"]
    return {
        "layout": layout,
        "processes": LAYOUTS[layout][0],
        "cores_per_process": LAYOUTS[layout][1],
        "agents": agents,
        "wall_s": seconds,
        "train_run_s": prov["wall_clock_s"],
        "first_chunk_s": lines[0]["train_seconds"],
        "env_steps_per_s": steady,
        "rf_seconds_per_process": prov.get("rf_seconds_per_process", [prov["rf_seconds"]]),
        "selected": doc["selected"],
        "agents_selected": [a["selected"] for a in doc["agents"]],
    }


def table(rows: list[dict]) -> str:
    base = rows[0]
    out = [
        "| layout | wall-clock s | vs first | env-steps/s (training) | RF s per process | same selection |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        rf = " + ".join(f"{x:.1f}" for x in r["rf_seconds_per_process"])
        same = r["selected"] == base["selected"] and r["agents_selected"] == base["agents_selected"]
        out.append(
            f"| {r['processes']} process(es) × {r['cores_per_process']} core(s) | "
            f"{r['wall_s']:.1f} | {base['wall_s'] / r['wall_s']:.2f}× | "
            f"{r['env_steps_per_s']:,.0f} | {rf} | {'yes' if same else 'no'} |"
        )
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--layouts", default=",".join(LAYOUTS), help="of " + ", ".join(LAYOUTS))
    ap.add_argument("--total-steps", type=int, help="env steps per agent (default: the run's)")
    ap.add_argument("--json", type=Path, default=RESULTS / "distributed.json")
    ap.add_argument("train_args", nargs="*", help="more python -m jaxsel.train arguments")
    args = ap.parse_args(argv)
    layouts = args.layouts.split(",")
    for name in layouts:
        if name not in LAYOUTS:
            ap.error(f"--layouts: {name!r} is not one of {', '.join(LAYOUTS)}")
    need = max(LAYOUTS[n][0] * LAYOUTS[n][1] for n in layouts)
    if len(os.sched_getaffinity(0)) < need:
        ap.error(f"the layouts need {need} cores, {len(os.sched_getaffinity(0))} available")
    train_args = [*GRID, *args.train_args]
    if args.total_steps:
        train_args += ["--total-steps", str(args.total_steps)]
    print(machine_line())
    rows = []
    for name in layouts:
        rows.append(run_layout(name, train_args))
        r = rows[-1]
        print(
            f"{name}: {r['wall_s']:.1f} s, {r['env_steps_per_s']:,.0f} env-steps/s, RF "
            f"{r['rf_seconds_per_process']} s, selected {', '.join(r['selected'])}",
            flush=True,
        )
    text = table(rows)
    print(text)
    write_json(
        args.json,
        {"machine": machine_line(), "train_args": train_args, "layouts": rows, "table": text},
    )


if __name__ == "__main__":
    main()
