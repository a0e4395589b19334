"""Independent default runs of ``python -m jaxsel.train`` over agent seeds: how robust is it?

    python experiments/seed_sweep.py [--agent-seeds 0,1,2,3] [TRAIN FLAGS...]

Any further flags go to ``python -m jaxsel.train`` unchanged (``--polish-fits 40``,
``--config FILE.toml``, ``--total-steps 8192``...). Data split and reward rows stay those of
``--seed`` (default 0); only the agent's seed changes, so the rows compare policies on one
reward. Runs share one process, so compiled programs are reused after the first (its
``seconds`` include the compile; later ones do not). Prints one row per seed — features,
noise features, RF-verified reward on the reward rows, test macro-F1 — and their means.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from jaxsel.cli.train import build_parser, dataset_from_args, spec_from_args
from jaxsel.run import train_run


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent-seeds", default="0,1,2,3", help="comma-separated agent seeds")
    args, train_flags = ap.parse_known_args()
    seeds = [int(s) for s in args.agent_seeds.split(",")]
    targs = build_parser().parse_args(["--no-progress", *train_flags])
    dataset = dataset_from_args(targs)
    print(f"# python -m jaxsel.train {' '.join(train_flags)}  (agent seeds {seeds})")
    print(
        "\n| agent seed | features | noise | RF reward | polish gain | RF-verified F1 | "
        "all-features RF-verified F1 | test F1 | all-features test F1 | s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for s in seeds:
        targs.seeds = str(s)
        t0 = time.perf_counter()
        doc = train_run(dataset, spec_from_args(targs), progress=False)
        sec = time.perf_counter() - t0
        noise = sum(name.startswith("noise_") for name in doc["selected"])
        pol = doc["reward"]["polish"]
        row = (
            len(doc["selected"]),
            noise,
            doc["reward"]["rf"]["total"],
            pol["rf_reward_after"] - pol["rf_reward_before"],
            doc["metrics"]["rf_validation"]["f1"],
            doc["metrics"]["rf_validation_all_features"]["f1"],
            doc["metrics"]["rf_test"]["f1"],
            doc["metrics"]["rf_test_all_features"]["f1"],
            sec,
        )
        rows.append(row)
        print(
            f"| {s} | {row[0]} | {row[1]} | {row[2]:.4f} | {row[3]:+.4f} | {row[4]:.3f} | "
            f"{row[5]:.3f} | {row[6]:.3f} | {row[7]:.3f} | {row[8]:.1f} |",
            flush=True,
        )
        print(f"  selected: {', '.join(doc['selected'])}", file=sys.stderr)
    m = np.mean(rows, axis=0)
    print(
        f"| mean | {m[0]:.1f} | {m[1]:.1f} | {m[2]:.4f} | {m[3]:+.4f} | {m[4]:.3f} | {m[5]:.3f} | "
        f"{m[6]:.3f} | {m[7]:.3f} | {m[8]:.1f} |"
    )


if __name__ == "__main__":
    main()
