"""Which visited subsets the RF calibration judges during training, and what the run selects.

    python experiments/calibration_choice.py [--agent-seeds 0,...,7] [--rule top|random]

The shipped rule (``train._calibrate``) RF-scores ``calibration_subsets`` distinct visited
subsets drawn at random, plus each agent's best seen. ``--rule top`` judges instead the
visited subsets the current proxy scores highest, so that the map is fitted where the agent
is heading (near the optimum the proxy and the judge disagree: experiments/README.md, session
11). Each agent seed runs the whole default command (training, selection, polish) in this
process; printed per seed: the subset and its RF reward, and the mean.
"""

from __future__ import annotations

import argparse

import numpy as np

from jaxsel import bitmask
from jaxsel import train as T
from jaxsel.train import build_parser, dataset_from_args, spec_from_args, train_run


def top_by_proxy(real):
    """``_calibrate`` that hands it the proxy's best unjudged visited subsets only."""

    def calibrate(reward, visited, best_words, count, rng):
        d = reward.n_features
        words = np.asarray(visited["words"])[np.asarray(visited["done"])]
        masks = bitmask.unpack_np(np.unique(words.reshape(-1, words.shape[-1]), axis=0), d)
        new = np.array(
            [m for m in masks if bitmask.key_of(bitmask.pack_np(m)) not in reward.rf_cache]
        ).reshape(-1, d)
        if len(new) <= count:  # nothing to choose
            return real(reward, visited, best_words, count, rng)
        new = new[np.argsort(-reward.proxy(new)["reward"], kind="stable")[:count]]
        done = np.ones((1, len(new)), bool)
        keep = {"words": np.stack([bitmask.pack_np(m) for m in new])[None], "done": done}
        return real(reward, keep, best_words, count, rng)

    return calibrate


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent-seeds", default="0,1,2,3,4,5,6,7")
    ap.add_argument("--rule", choices=["top", "random"], default="top")
    args = ap.parse_args(argv)
    dataset = dataset_from_args(build_parser().parse_args([]))
    real = T._calibrate
    if args.rule == "top":
        T._calibrate = top_by_proxy(real)
    rewards = []
    try:
        print(
            f"## calibration subsets: {args.rule}\n\n| agent seed | RF reward | subset |\n|---|---|---|"
        )
        targs = build_parser().parse_args(["--no-progress"])
        for s in (int(x) for x in args.agent_seeds.split(",")):
            targs.seeds = str(s)
            doc = train_run(dataset, spec_from_args(targs), progress=False)
            rewards.append(doc["reward"]["rf"]["total"])
            print(f"| {s} | {rewards[-1]:.4f} | {', '.join(doc['selected'])} |", flush=True)
    finally:
        T._calibrate = real
    print(f"| mean | {np.mean(rewards):.4f} | |")


if __name__ == "__main__":
    main()
