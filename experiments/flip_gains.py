"""Every single-feature flip of a selected subset, judged by the RF and ranked by the proxy.

    python experiments/flip_gains.py --mask runs/robot/mask.json

For a mask.json selected on the default robot data (all loads, seed 0), RF-scores each of the
d subsets one flip away (add an unchosen feature or drop a chosen one) and prints them in the
(uncalibrated) proxy's order with the RF reward and whether it beats the subset itself: how often drops vs adds gain, and how well the proxy's order finds them (the
evidence behind ``select.rf_polish`` trying drops first). Costs d RF fits (~0.5 s each).
"""

from __future__ import annotations

import argparse

import numpy as np

from jaxsel import data
from jaxsel.export import load_mask
from jaxsel.reward import Reward


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mask", required=True, help="a mask.json from python -m jaxsel.train")
    args = ap.parse_args(argv)
    doc = load_mask(args.mask)
    ds = data.robot_dataset(seed=0)
    if list(doc["feature_names"]) != list(ds.feature_names):
        raise SystemExit("the mask's features are not the default robot data's")
    rw = Reward(ds)
    mask = np.array(doc["mask"], dtype=bool)
    base = rw.rf_reward(mask[None])["reward"][0]
    neigh = mask[None] ^ np.eye(len(mask), dtype=bool)
    rf = rw.rf_reward(neigh)["reward"]
    proxy = rw.proxy(neigh)["reward"]
    print(f"RF reward of the subset: {base:.4f}\n")
    print("| flip | feature | proxy | RF | gains |\n|---|---|---|---|---|")
    for i in np.argsort(-proxy, kind="stable"):
        kind = "drop" if mask[i] else "add"
        gain = "yes" if rf[i] > base else ""
        print(f"| {kind} | {ds.feature_names[i]} | {proxy[i]:.4f} | {rf[i]:.4f} | {gain} |")
    drops = mask.sum()
    print(
        f"\ngaining drops {int((rf[mask] > base).sum())} of {drops}, "
        f"gaining adds {int((rf[~mask] > base).sum())} of {len(mask) - drops}"
    )


if __name__ == "__main__":
    main()
