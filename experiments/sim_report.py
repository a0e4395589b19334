"""Simulator calibration: RandomForest(100) macro-F1 per load combination of Table 4.

    python experiments/sim_report.py [--seed 0] [--split block|run]

Prints a Markdown table (17 real features and all 23) using the dataset's leak-free split.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
from sklearn.ensemble import RandomForestClassifier
from sklearn.metrics import f1_score

from jaxsel.data import robot_dataset

COMBOS = {
    "1 kg": (1.0,),
    "1+2 kg": (1.0, 2.0),
    "1+2+3 kg": (1.0, 2.0, 3.0),
    "1+2+3+5 kg": (1.0, 2.0, 3.0, 5.0),
}


def rf_f1(ds, n_features):
    tr, te = ds.train(), ds.test()
    rf = RandomForestClassifier(n_estimators=100, random_state=0, n_jobs=-1)
    rf.fit(tr.X[:, :n_features], tr.y)
    return f1_score(te.y, rf.predict(te.X[:, :n_features]), average="macro", zero_division=0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--split", default="block", choices=["block", "run"])
    args = ap.parse_args()
    t0 = time.time()
    print(f"# python experiments/sim_report.py --seed {args.seed} --split {args.split}")
    print(
        f"# {time.strftime('%Y-%m-%d')} · {platform.processor() or platform.machine()} · {platform.python_version()}"
    )
    print()
    print(
        "| loads | rows (train/test) | class balance | RF macro-F1, 17 real | RF macro-F1, all 23 |"
    )
    print("|---|---|---|---|---|")
    for name, loads in COMBOS.items():
        ds = robot_dataset(loads, seed=args.seed, split=args.split)
        bal = np.bincount(ds.y) / len(ds.y)
        print(
            f"| {name} | {(~ds.is_test).sum()}/{ds.is_test.sum()} | "
            f"{'/'.join(f'{b:.2f}' for b in bal)} | {rf_f1(ds, 17):.3f} | {rf_f1(ds, 23):.3f} |"
        )
    print(f"\n({time.time() - t0:.0f} s)")


if __name__ == "__main__":
    main()
