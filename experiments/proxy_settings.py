"""How the proxy's regularization moves its agreement with the RF judge on the robot data.

    python experiments/proxy_settings.py [--subsets 200] [--calibration 100]

Scores random subsets of any size once with the RandomForest judge, then, for each
``RewardConfig`` variant, rebuilds the proxy (same rows: the judge's scores are reused from
its cache), fits the calibration map on the calibration subsets and prints the proxy↔RF
Spearman on the evaluation subsets before and after calibration. A lead for issue 3's
agreement target, not a tuning loop: every variant also has to keep seeing XOR-like
interactions (``tests/test_reward.py``) and agree on the other datasets.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent.parent / "benchmarks"))

from bench_reward import random_masks  # noqa: E402
from machine import machine_line  # noqa: E402

from jaxsel import data  # noqa: E402
from jaxsel import reward as R  # noqa: E402

VARIANTS = (
    {},
    {"components": 2},
    {"shrinkage": 0.1},
    {"shrinkage": 0.6},
    {"rda_gamma": 0.0},
    {"rda_gamma": 0.8},
    {"shrinkage": 0.6, "rda_gamma": 0.8},
    {"max_val_rows": 4000},
)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subsets", type=int, default=200, help="evaluation subsets")
    ap.add_argument("--calibration", type=int, default=100, help="calibration subsets")
    args = ap.parse_args(argv)
    print(machine_line())
    ds = data.robot_dataset(seed=0)
    judge = R.Reward(ds)
    rng = np.random.default_rng(0)
    ev = random_masks(rng, args.subsets, ds.n_features)
    fit = random_masks(rng, args.calibration, ds.n_features)
    t0 = time.perf_counter()
    rf_ev = judge.rf_reward(ev)["reward"]
    judge.rf_reward(fit)
    print(f"RF judge: {len(judge.rf_cache)} subsets in {time.perf_counter() - t0:.0f} s")
    print("\n| RewardConfig change | Spearman before | after calibration |\n|---|---|---|")
    for change in VARIANTS:
        rw = R.Reward(ds, config=dataclasses.replace(judge.config, **change))
        rw.rf_cache = dict(judge.rf_cache)  # same rows for every variant: scores reused
        before = R.agreement(rw.proxy(ev)["reward"], rf_ev)["spearman"]
        params, _ = rw.fit_calibration(fit)
        after = R.agreement(rw.proxy(ev, params)["reward"], rf_ev)["spearman"]
        name = ", ".join(f"{k} = {v}" for k, v in change.items()) or "defaults"
        print(f"| {name} | {before:.3f} | {after:.3f} |", flush=True)


if __name__ == "__main__":
    main()
