"""How jaxsel's training throughput grows with envs, features, agents and CPU devices.

    python benchmarks/bench_scaling.py [--quick] [--json OUT.json] [--png OUT.png]

Steady-state env-steps/s of the compiled PPO (uncalibrated proxy reward; compile timed apart
and excluded) as one quantity varies: envs per agent 1 → 4096 (robot data, d = 23); features
d = 23 → 1024 (synthetic wide data: 3 classes, 2 000 rows, a few informative columns); agents in
a grid 1 → 64 (64 envs each); CPU devices 1 and 2 (16 agents sharded over
``--xla_force_host_platform_device_count`` devices, in a subprocess each). On the features
axis episodes start from the empty set: a Bernoulli start costs a fresh masked inverse per
initial subset, O(d³), where a step is a rank-1 update, O(d²). A point whose
predicted time (from the previous point's rate) exceeds the per-point budget is not run and
is reported as skipped with the prediction. Writes a log-log PNG and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from machine import machine_line  # noqa: E402
from program_timing import time_chunks  # noqa: E402

from jaxsel import data  # noqa: E402
from jaxsel.agents.config import Hyperparams, TrainConfig, expand_grid  # noqa: E402
from jaxsel.io.atomic import atomic_path, write_json  # noqa: E402
from jaxsel.reward.host import Reward  # noqa: E402


def rate(
    reward,
    num_envs,
    num_steps=16,
    updates=2,
    chunks=2,
    agents=1,
    devices=1,
    init_mode="bernoulli",
    max_steps=0,
):
    """(steady env-steps/s over all agents, compile + first chunk seconds)."""
    config = TrainConfig(
        num_envs=num_envs,
        num_steps=num_steps,
        num_minibatches=1 if num_envs * num_steps < 4 else 4,
        updates_per_chunk=updates,
        total_steps=num_envs * num_steps * updates * (chunks + 1),
        calibrate_every=0,
        checkpoint_every=0,
        max_steps=max_steps,
    )
    hps, seeds, _ = expand_grid(Hyperparams(), {}, list(range(agents)))
    first, timed = time_chunks(reward, config, hps, seeds, chunks, devices, init_mode)
    steps = agents * num_envs * num_steps * updates * chunks
    return steps / timed, first


def wide_reward(d: int, n: int = 2000, seed: int = 0) -> Reward:
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 3, n)
    X = rng.standard_normal((n, d)).astype(np.float32)
    X[:, : min(d, 8)] += 0.7 * y[:, None]
    return Reward(data.from_arrays(X, y, block_rows=20))


def _worker(devices: int, d: int) -> None:
    """Run in a subprocess whose XLA_FLAGS give ``devices`` CPU devices; print one JSON line.
    d = 23: 16 agents on the robot data; wider: 2 agents on synthetic data from the empty set."""
    if d == 23:
        r, first = rate(Reward(data.robot_dataset(seed=0)), 64, agents=16, devices=devices)
    else:
        r, first = rate(wide_reward(d), 64, chunks=1, agents=2, devices=devices, init_mode="empty")
    print(json.dumps({"devices": devices, "steps_per_s": r, "compile_s": first}))


def device_point(devices: int, d: int = 23) -> dict:
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    res = subprocess.run(
        [sys.executable, __file__, "--worker-devices", str(devices), "--worker-d", str(d)],
        capture_output=True,
        text=True,
        env=env,
        timeout=1800,
    )
    if res.returncode:
        raise SystemExit(f"device worker failed: {res.stderr.strip().splitlines()[-1:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer points, 60 s budget per point")
    ap.add_argument("--smoke", action="store_true", help="tiny, for the smoke test")
    ap.add_argument("--json")
    ap.add_argument("--png", default=str(Path(__file__).parent / "scaling.png"))
    ap.add_argument(
        "--axes",
        default="envs,features,agents,devices",
        help="comma-separated axes to run (default all: envs,features,agents,devices)",
    )
    ap.add_argument("--worker-devices", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--worker-d", type=int, default=23, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker_devices:
        return _worker(args.worker_devices, args.worker_d)
    print(machine_line())
    budget = 10 if args.smoke else 60 if args.quick else 300
    robot = Reward(data.robot_dataset(seed=0))
    records = []

    def record(axis, value, r, first, note=""):
        records.append(
            {"axis": axis, "value": value, "steps_per_s": r, "compile_s": first, "note": note}
        )
        shown = f"{r:,.1f}" if r is not None else "skipped"
        comp = f"{first:.1f}" if first is not None else "–"
        print(f"| {axis} | {value} | {shown} | {comp} | {note} |", flush=True)

    print("\n| axis | value | env-steps/s | compile s | note |\n|---|---|---|---|---|")
    axes = set(args.axes.split(","))
    envs = (64,) if args.smoke else (1, 16, 64, 256, 1024, 4096)
    envs = envs if "envs" in axes else ()
    for n in envs:
        r, first = rate(robot, n)
        record("envs", n, r, first)
    dims = (23, 40) if args.smoke else (23, 64, 128, 256, 512, 1024)
    dims = dims if "features" in axes else ()
    prev = None
    for d in dims:
        reward = robot if d == 23 else wide_reward(d)
        steps = 64 * 16 * 2  # per chunk
        if prev is not None:
            pd, pr = prev  # env-steps/s at the previous d; a step costs ∝ d² (rank-1 update)
            predicted = 2 * steps * (d / pd) ** 2 / pr  # first chunk + one timed chunk
            if predicted > budget:
                record(
                    "features", d, None, None, f"predicted {predicted:,.0f} s > {budget} s budget"
                )
                continue
        r, first = rate(reward, 64, chunks=1, init_mode="empty")
        prev = (d, r)
        record("features", d, r, first, "64 envs × 16 steps, episodes from the empty set")
        if d >= 256:  # a step budget of d/8 features: the factored cache (K·d, not d²)
            r, first = rate(reward, 64, chunks=1, init_mode="empty", max_steps=d // 8)
            record("features_factored", d, r, first, f"max_steps = {d // 8}, from the empty set")
    agents = (1, 2) if args.smoke else (1, 4, 16, 64)
    agents = agents if "agents" in axes else ()
    for a in agents:
        r, first = rate(robot, 64, agents=a)
        record("agents", a, r, first, "64 envs each; total over agents")
    if not args.smoke and "devices" in axes:
        for dev in (1, 2):
            p = device_point(dev)
            record("devices", dev, p["steps_per_s"], p["compile_s"], "16 agents × 64 envs")
        for dev in (1, 2):
            p = device_point(dev, d=1024)
            record(
                "devices_d1024",
                dev,
                p["steps_per_s"],
                p["compile_s"],
                "d = 1024: 2 agents × 64 envs from the empty set, total",
            )
    _plot(records, args.png)
    print(f"\nwrote {args.png}")
    if args.json:
        write_json(args.json, records)


def _plot(records, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = [
        a
        for a in ("envs", "features", "features_factored", "agents", "devices", "devices_d1024")
        if any(r["axis"] == a for r in records)
    ]
    fig, ax = plt.subplots(1, len(axes), figsize=(4 * len(axes), 3.4))
    for a, axis in zip(np.atleast_1d(ax), axes, strict=True):
        pts = [r for r in records if r["axis"] == axis and r["steps_per_s"]]
        a.loglog([r["value"] for r in pts], [r["steps_per_s"] for r in pts], "o-")
        a.set(xlabel=axis, ylabel="env-steps/s", title=f"throughput vs {axis}")
        a.grid(True, which="both", alpha=0.3)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


if __name__ == "__main__":
    main()
