"""Which subset the RF-verified polish starts from, and what it reaches from there.

    python experiments/start_choice.py [--agent-seeds 0,...,7] [--cache runs/polish_starts.pkl]

The default run (``python -m jaxsel.train``) is trained once per agent seed with the polish off;
each run's candidate subsets (greedy rollouts, the best seen, their proxy hill climbs), its
calibrated reward map and its RF verdicts are kept under ``--cache`` (``polish_sweep.py``'s
capture and cache, reused while the dataset and seeds match: delete it after changing the
training code). Then each way of choosing the
start is run on a fresh copy of those verdicts, followed by the default polish budget, and the
RF reward reached and the judge's fits spent (verification included) are printed per seed:

- ``proxy``: the shipped rule, the 6 best candidates by calibrated proxy, RF-verified, best wins;
- ``screen``: every candidate screened by the judge's first 10 trees, the 3 best verified;
- ``two starts``: the proxy's 6 verified, the best two polished with half the budget each.

``--neighbours a,b,c`` instead judges every single flip and swap of that subset in full (the
reward rows of the default run, ~0.45 s a fit) and prints the 12 best, each with the second
forest's verdict (seed + 1), the one the polish asks before it takes an add or a swap.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from polish_sweep import capture_starts

from jaxsel import select as S
from jaxsel.reward import Reward
from jaxsel.train import build_parser, dataset_from_args


def by_proxy(reward, cands, budget):
    top = cands[np.argsort(-reward.proxy(cands)["reward"], kind="stable")[:6]]
    return S.rf_polish(reward, top[int(np.argmax(reward.rf_reward(top)["reward"]))], budget)[0]


def by_screen(reward, cands, budget):
    screen = reward.rf_screen(cands, S.SCREEN_TREES)
    top = cands[np.argsort(-screen, kind="stable")[:3]]
    return S.rf_polish(reward, top[int(np.argmax(reward.rf_reward(top)["reward"]))], budget)[0]


def two_starts(reward, cands, budget):
    top = cands[np.argsort(-reward.proxy(cands)["reward"], kind="stable")[:6]]
    best2 = np.argsort(-reward.rf_reward(top)["reward"], kind="stable")[:2]
    ends = np.array([S.rf_polish(reward, top[i], budget / 2)[0] for i in best2])
    return ends[int(np.argmax(reward.rf_reward(ends)["reward"]))]


RULES = {"proxy": by_proxy, "screen": by_screen, "two starts": two_starts}


def neighbours(dataset, subset: list[str]) -> None:
    names = np.array(dataset.feature_names)
    unknown = sorted(set(subset) - set(names))
    if unknown:
        raise SystemExit(f"unknown feature(s): {', '.join(unknown)}")
    mask = np.isin(names, subset)
    flips = np.eye(len(mask), dtype=bool)
    moves = [mask ^ flips[i] for i in range(len(mask))]
    moves += [
        mask ^ flips[i] ^ flips[j] for i in np.flatnonzero(mask) for j in np.flatnonzero(~mask)
    ]
    moves = np.array(moves)
    reward = Reward(dataset)
    base = reward.rf_reward(mask[None])["reward"][0]
    base2 = reward.rf_reward(mask[None], second_forest=True)["reward"][0]
    judged = reward.rf_reward(moves)["reward"]
    best = np.argsort(-judged, kind="stable")[:12]
    second = reward.rf_reward(moves[best], second_forest=True)["reward"]
    print(
        f"{', '.join(subset)}: RF reward {base:.4f}, second forest {base2:.4f}; {len(moves)} moves"
    )
    print("\n| move | RF reward | second forest |\n|---|---|---|")
    for k, r2 in zip(best, second, strict=True):
        move = " ".join(
            ("−" if mask[i] else "+") + names[i] for i in np.flatnonzero(moves[k] ^ mask)
        )
        print(f"| {move} | {judged[k]:.4f} | {r2:.4f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent-seeds", default="0,1,2,3,4,5,6,7")
    ap.add_argument("--cache", default="runs/polish_starts.pkl")
    ap.add_argument("--neighbours", help="comma-separated subset whose moves to judge instead")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.agent_seeds.split(",")]
    dataset = dataset_from_args(build_parser().parse_args([]))
    if args.neighbours:
        return neighbours(dataset, [n.strip() for n in args.neighbours.split(",")])
    runs = capture_starts(dataset, seeds, Path(args.cache))
    names = np.array(dataset.feature_names)
    for rule, choose in RULES.items():
        print(
            f"\n## start: {rule}\n\n| agent seed | RF reward | fits | subset |\n|---|---|---|---|"
        )
        rows = []
        for s, run in runs.items():
            reward = Reward(dataset)
            reward.rf_cache, reward.rf_second_cache = dict(run["rf_cache"]), dict(run["second"])
            reward.params = reward.params.replace(calibration=run["calibration"])
            trees, forests = reward.rf_trees_grown, reward.rf_forest_fits
            mask = choose(reward, run["cands"], S.POLISH_FITS)
            work = reward.rf_trees_grown - trees + S.FOREST_COST * (reward.rf_forest_fits - forests)
            fits = work / (reward.config.rf_trees + S.FOREST_COST)
            r = float(reward.rf_reward(mask[None])["reward"][0])
            rows.append((r, fits))
            print(f"| {s} | {r:.4f} | {fits:.1f} | {', '.join(names[mask])} |", flush=True)
        r, fits = np.mean(rows, axis=0)
        print(f"| mean | {r:.4f} | {fits:.1f} | |", flush=True)


if __name__ == "__main__":
    main()
