"""The default run against greedy forward selection, over whole-run seeds.

    python experiments/seeds_vs_greedy.py [--seeds 0,1,2,3,4,5] [--forests 2] [TRAIN FLAGS...]

``seed_sweep.py`` varies only the agent's seed on seed 0's reward; here ``--seed`` changes
everything a run draws: the data split, the reward rows, the judge's forest and the agent. For
each seed the default run (``python -m jaxsel.train --seed S``, further flags passed on) and
greedy forward selection on that run's RF reward are judged side by side: by the judge, by
``--forests`` other forest seeds on the same rows, and by the composite reward on the test
split (forests of seeds 0 … K−1 fitted on the train split), which neither side ever scored.
Is a gap at one seed a bias of the method or one forest's chance? Their mean over seeds says.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from selection_report import test_split

from jaxsel.cli.train import build_parser, dataset_from_args, spec_from_args
from jaxsel.reward.host import Reward
from jaxsel.run import train_run
from jaxsel.search.classic import greedy_forward


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2,3,4,5", help="comma-separated whole-run seeds")
    ap.add_argument("--forests", type=int, default=2, help="other forest seeds (and test forests)")
    args, train_flags = ap.parse_known_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"# python -m jaxsel.train --seed S {' '.join(train_flags)}  (S in {seeds})\n")
    print(
        "| seed | side | #features | noise | RF reward (judge) | other forests | "
        "test-split reward | judge fits | s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    diffs = []
    for s in seeds:
        targs = build_parser().parse_args(["--no-progress", "--seed", str(s), *train_flags])
        dataset, spec = dataset_from_args(targs), spec_from_args(targs)
        t0 = time.perf_counter()
        doc = train_run(dataset, spec, progress=False)
        run_s = time.perf_counter() - t0
        names = np.array(dataset.feature_names)
        selected = np.isin(names, doc["selected"])
        reward = Reward(dataset, spec.weights, spec.reward_config)
        t0 = time.perf_counter()
        greedy, _ = greedy_forward(reward)
        greedy_s, greedy_fits = time.perf_counter() - t0, reward.judge.forest_fits
        row = {}
        for side, mask, fits, sec in (
            ("selected", selected, None, run_s),
            ("greedy forward", greedy, greedy_fits, greedy_s),
        ):
            judge = float(reward.rf_reward(mask[None])["reward"][0])
            others = reward.rf_reward_other_forests(mask[None], args.forests)[:, 0]
            test = test_split(reward, dataset, mask, args.forests)[1]
            row[side] = (judge, others.mean(), test.mean())
            noise = sum(n.startswith("noise_") for n in names[mask])
            print(
                f"| {s} | {side} | {int(mask.sum())} | {noise} | {judge:.4f} | "
                f"{others.mean():.4f} ± {others.std():.4f} | {test.mean():.4f} ± {test.std():.4f} | "
                f"{'' if fits is None else fits} | {sec:.1f} |",
                flush=True,
            )
        diffs.append(np.subtract(row["selected"], row["greedy forward"]))
    d = np.array(diffs)
    wins = (d > 0).sum(0)
    print(
        f"\nselected − greedy, mean over {len(seeds)} seeds: judge {d[:, 0].mean():+.4f} "
        f"(ahead at {wins[0]}), other forests {d[:, 1].mean():+.4f} (ahead at {wins[1]}), "
        f"test split {d[:, 2].mean():+.4f} (ahead at {wins[2]})"
    )


if __name__ == "__main__":
    main()
