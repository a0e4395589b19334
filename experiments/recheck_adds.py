"""The polish's recheck of its own adds, on scikit-learn's synthetic tasks.

    python experiments/recheck_adds.py [--tasks 0,1,2,3,4,5]

``PPOSelector()`` (defaults) with ``rf_polish(recheck_adds=False)`` and with the shipped
recheck, on ``make_classification`` tasks of 40 columns: 6 informative (columns 0–5), 4 linear
combinations of them (6–9) and 30 noise columns (10–39), 3 classes. First the 3,000-row task
of ``random_state=0`` fitted on all rows and scored by 5-fold cross-validated macro-F1 of a
RandomForest(100), forest seeds 0–2; then 6,000-row tasks of ``random_state`` in ``--tasks``,
fitted on the even rows and scored on the odd ones (forest seeds 0–1). Printed per task and
setting: the subset, its noise columns, the RF reward the selector verified, and the F1.
"""

from __future__ import annotations

import argparse
import functools

import numpy as np
from sklearn.datasets import make_classification
from sklearn.ensemble import RandomForestClassifier
from sklearn.metrics import f1_score
from sklearn.model_selection import cross_val_score

from jaxsel import PPOSelector
from jaxsel import select as S


def task(rows: int, seed: int):
    return make_classification(
        n_samples=rows,
        n_features=40,
        n_informative=6,
        n_redundant=4,
        n_classes=3,
        random_state=seed,
        shuffle=False,
    )


def fit(X, y, recheck: bool):
    real = S.rf_polish
    S.rf_polish = functools.partial(real, recheck_adds=recheck)
    try:
        sel = PPOSelector().fit(X, y)
    finally:
        S.rf_polish = real
    return sel.get_support(), sel.mask_document_["reward"]["rf"]["total"]


def forest(seed: int) -> RandomForestClassifier:
    return RandomForestClassifier(100, random_state=seed, n_jobs=-1)


def row(label, mask, reward, f1) -> None:
    cols = np.flatnonzero(mask)
    noise = cols[cols >= 10].tolist()
    print(f"| {label} | {cols.tolist()} | {noise or '–'} | {reward:.4f} | {f1:.4f} |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="0,1,2,3,4,5")
    args = ap.parse_args(argv)
    print("| task, recheck | columns | noise columns | RF reward (verified) | macro-F1 |")
    print("|---|---|---|---|---|")
    X, y = task(3000, 0)
    for recheck in (False, True):
        mask, reward = fit(X, y, recheck)
        cv = [
            cross_val_score(forest(s), X[:, mask], y, cv=5, scoring="f1_macro").mean()
            for s in range(3)
        ]
        row(f"3,000 rows, 5-fold CV, {'on' if recheck else 'off'}", mask, reward, np.mean(cv))
    for seed in [int(s) for s in args.tasks.split(",")]:
        X, y = task(6000, seed)
        Xtr, ytr, Xte, yte = X[::2], y[::2], X[1::2], y[1::2]
        for recheck in (False, True):
            mask, reward = fit(Xtr, ytr, recheck)
            f1 = [
                f1_score(
                    yte, forest(s).fit(Xtr[:, mask], ytr).predict(Xte[:, mask]), average="macro"
                )
                for s in range(2)
            ]
            row(
                f"task {seed}, held-out half, {'on' if recheck else 'off'}",
                mask,
                reward,
                np.mean(f1),
            )


if __name__ == "__main__":
    main()
