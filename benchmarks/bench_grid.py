"""A 27-agent grid (3 lr × 3 clip × 3 seeds) as one program vs 27 sequential runs vs SB3.

    python benchmarks/bench_grid.py [--quick] [--json OUT.json]

All on the robot data (all loads) with the uncalibrated proxy reward, the same TrainConfig
(32 envs × 16 steps per update) and the same env steps per agent. The grid: one jitted
program (``jaxsel.run.training.compiled_train``, the agents one after another) for the 27
agents. Sequential: the same code, one
agent at a time, 27 times in one process (the same one-agent program, reused) — plus what 27
separate CLI invocations would add, one compile each, from the measured compile time. SB3: one PPO run (32 DummyVecEnv envs, matched
hyperparameters) of the same length is measured and scaled × 27, which the table says.
Compile is reported on its own and excluded from the rates.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).parent))

from machine import machine_line  # noqa: E402
from program_timing import time_chunks  # noqa: E402

from jaxsel import data  # noqa: E402
from jaxsel.agents.config import Hyperparams, TrainConfig, expand_grid  # noqa: E402
from jaxsel.io.atomic import write_json  # noqa: E402
from jaxsel.reward.host import Reward  # noqa: E402

GRID = {"lr": [1e-4, 1e-3, 1e-2], "clip_eps": [0.2, 0.3, 0.4]}
SEEDS = [0, 1, 2]
SMOKE_GRID, SMOKE_SEEDS = {"lr": [1e-3, 1e-2]}, [0, 1]  # 4 agents


def run_program(reward, config: TrainConfig, hps, seeds) -> tuple[float, float]:
    """(compile + first chunk seconds, seconds for the remaining chunks)."""
    return time_chunks(reward, config, hps, seeds, config.num_chunks - 1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps per agent")
    ap.add_argument("--smoke", action="store_true", help="tiny budget, for the smoke test")
    ap.add_argument("--no-sb3", action="store_true", help="skip the SB3 row")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    print(machine_line())
    reward = Reward(data.robot_dataset(seed=0))
    chunks = 2 if args.smoke else 4 if args.quick else 8
    upc = 1 if args.smoke else 5
    config = TrainConfig(
        num_envs=32,
        num_steps=16,
        updates_per_chunk=upc,
        total_steps=32 * 16 * upc * chunks,
        calibrate_every=0,
        checkpoint_every=0,
    )
    steps = config.num_envs * config.num_steps * config.updates_per_chunk  # per chunk, agent
    grid, seed_list = (SMOKE_GRID, SMOKE_SEEDS) if args.smoke else (GRID, SEEDS)
    hps, seeds, rows = expand_grid(Hyperparams(), grid, seed_list)
    n = len(seeds)
    grid_first, grid_rest = run_program(reward, config, hps, seeds)
    grid_rate = n * steps * (chunks - 1) / grid_rest
    print(f"grid: {n} agents, compile + first chunk {grid_first:.1f} s, then {grid_rest:.1f} s")
    # The grid and a single agent run the same one-agent program: the compile one process
    # pays is the grid's first call less one steady chunk.
    seq_compile = grid_first - grid_rest / (chunks - 1)
    seq_rest = 0.0
    for i in range(n):  # the program compiled for the grid, reused
        one = jax.tree_util.tree_map(lambda x, i=i: x[i : i + 1], hps)
        _, rest = run_program(reward, config, one, [seeds[i]])
        seq_rest += rest
    seq_rate = n * steps * (chunks - 1) / seq_rest
    # steady-state seconds for the whole job (all chunks), at the measured rates
    total_steps = n * steps * chunks
    grid_s = total_steps / grid_rate
    seq_s = total_steps / seq_rate
    records = [
        {"system": "jaxsel grid (one program)", "seconds": grid_s, "compile_s": grid_first},
        {"system": "jaxsel sequential (one process)", "seconds": seq_s, "compile_s": seq_compile},
        {
            "system": f"jaxsel sequential ({n} CLI calls: + {n} compiles)",
            "seconds": seq_s + n * seq_compile,
            "compile_s": n * seq_compile,
        },
    ]
    try:
        from bench_vs_sb3 import sb3_rate
    except ImportError:  # the bench extra is not installed
        sb3_rate = None
        print("stable-baselines3/gymnasium not installed (pip install -e '.[bench]'): no SB3 row")
    if not args.no_sb3 and sb3_rate is not None:
        sb3_steps = min(steps * chunks, 256 if args.smoke else 8192)
        rate = sb3_rate(reward, 32, sb3_steps)
        records.append(
            {
                "system": f"SB3 × {n} (one run of {sb3_steps} steps measured, scaled)",
                "seconds": total_steps / rate,
                "compile_s": None,
            }
        )
    print(
        f"\n{n} agents × {steps * chunks} env steps each (32 envs, 16 steps per update)\n"
        "\n| system | seconds (steady state) | compile s | vs grid |\n|---|---|---|---|"
    )
    for r in records:
        comp = f"{r['compile_s']:.1f}" if r["compile_s"] is not None else "–"
        print(f"| {r['system']} | {r['seconds']:.1f} | {comp} | {r['seconds'] / grid_s:.1f}× |")
    summary = {
        "agents": n,
        "steps_per_agent": steps * chunks,
        "grid_steps_per_s": grid_rate,
        "sequential_steps_per_s": seq_rate,
        "ratio_sequential_over_grid": seq_s / grid_s,
    }
    print(
        f"\ngrid {grid_rate:,.0f} env-steps/s vs sequential {seq_rate:,.0f}: "
        f"{summary['ratio_sequential_over_grid']:.2f}× (target 10×)"
    )
    if args.json:
        write_json(args.json, [*records, summary])


if __name__ == "__main__":
    main()
