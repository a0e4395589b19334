"""Should a feature stay only if both forests back it, as an add must? A what-if, not shipped.

    python experiments/keep_rule.py CACHE [CACHE ...]

Each CACHE is a capture written by ``polish_sweep.py --cache CACHE`` (``--agent-seeds`` or
``--run-seeds``). For every captured run the shipped polish (``select.polish``) runs as the
run would, then a keep rule: while some chosen feature's drop costs the judge no more than
``select.ADD_MARGIN``, or the second forest (seed + 1) scores the drop at least as high, drop
the one whose drop the judge scores best. Printed per run: the judge's reward before and
after, the same by forests of seeds + 2 and + 3 (which neither the polish nor the rule asked)
and the features dropped; then the means.
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np
from polish_sweep import run_reward

from jaxsel import select as S


def keep_rule(reward, mask, margin: float = S.ADD_MARGIN) -> np.ndarray:
    mask = np.array(mask, dtype=bool)
    while mask.sum() > 1:
        here = reward.rf_reward(mask[None])["reward"][0]
        here2 = reward.rf_reward(mask[None], second_forest=True)["reward"][0]
        drops = mask[None] ^ np.eye(len(mask), dtype=bool)[np.flatnonzero(mask)]
        judge = reward.rf_reward(drops)["reward"]
        second = reward.rf_reward(drops, second_forest=True)["reward"]
        weak = (here - judge <= margin) | (here2 <= second)
        if not weak.any():
            break
        mask = drops[int(np.argmax(np.where(weak, judge, -np.inf)))]
    return mask


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("caches", nargs="+", help="captures written by polish_sweep.py --cache")
    args = ap.parse_args(argv)
    for cache in args.caches:
        starts = pickle.loads(Path(cache).read_bytes())["starts"]
        print(f"\n## {cache}\n")
        print("| seed | judge | judge, kept | forests +2, +3 | the same, kept | dropped |")
        print("|---|---|---|---|---|---|")
        rows = []
        for s, st in starts.items():
            dataset, reward = run_reward(st["run_seed"])
            reward.rf_cache, reward.rf_second_cache = dict(st["rf_cache"]), dict(st["second"])
            reward.params = reward.params.replace(calibration=st["calibration"])
            mask = S.polish(reward, st["mask"], S.POLISH_FITS)[0]
            kept = keep_rule(reward, mask)
            both = np.stack([mask, kept])
            judge = reward.rf_reward(both)["reward"]
            fresh = reward.rf_reward_other_forests(both, 3)[1:].mean(0)
            rows.append([*judge, *fresh])
            dropped = ", ".join(np.array(dataset.feature_names)[mask & ~kept]) or "—"
            print(
                f"| {s} | {judge[0]:.4f} | {judge[1]:.4f} | {fresh[0]:.4f} | {fresh[1]:.4f} | "
                f"{dropped} |",
                flush=True,
            )
        m = np.mean(rows, axis=0)
        print(f"| mean | {m[0]:.4f} | {m[1]:.4f} | {m[2]:.4f} | {m[3]:.4f} | |")


if __name__ == "__main__":
    main()
