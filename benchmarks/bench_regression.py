"""Regression selection on scikit-learn's diabetes table, judged on data the selection never
saw, beside RFE and SelectKBest (f_regression) at the same k.

    python benchmarks/bench_regression.py             # 5 outer splits
    python benchmarks/bench_regression.py --splits 2

The data: ``sklearn.datasets.load_diabetes`` (442 rows, 10 columns) with 4 pure-noise
columns appended (seeded), so a selector can be seen to leave them out. Outer splits:
``ShuffleSplit`` (30 % test, seed 0; the rows are independent patients). Every selector sees
only the outer training part. The judge: RandomForestRegressor(200 trees, seed 0) fitted on
the outer training part with the selected columns, R² on the outer test part; mean ±
standard error over splits, paired differences against jaxsel (a tie within one SE).

Methods: ``jaxsel`` (``PPOSelector()``: the target is continuous, so a regression run: R²
reward, forest-regressor judge); ``skb`` (``SelectKBest(f_regression)``) and ``rfe``
(``RFE(RandomForestRegressor(100))``), each at jaxsel's k of that split; ``all`` columns.
Writes ``--json`` (default ``benchmarks/results/regression.json``) and a markdown table
beside it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from bench_quality import mean_se  # noqa: E402
from machine import machine_line  # noqa: E402

from jaxsel.io.atomic import write_json, write_text  # noqa: E402

METHODS = ("jaxsel", "skb", "rfe", "all")
NOISE = 4
JUDGE_TREES = 200
RESULTS = Path(__file__).parent / "results"


def table():
    from sklearn.datasets import load_diabetes

    X, y = load_diabetes(return_X_y=True)
    noise = np.random.default_rng(0).standard_normal((len(y), NOISE))
    return np.concatenate([X, noise], axis=1), y


def outer_split(r: int):
    from sklearn.model_selection import ShuffleSplit

    X, y = table()
    train, test = list(ShuffleSplit(r + 1, test_size=0.3, random_state=0).split(X))[r]
    return X[train], y[train], X[test], y[test]


def judge(r: int, mask) -> float:
    from sklearn.ensemble import RandomForestRegressor
    from sklearn.metrics import r2_score

    X_tr, y_tr, X_te, y_te = outer_split(r)
    mask = np.asarray(mask, bool)
    if not mask.any():
        return float(r2_score(y_te, np.full(len(y_te), y_tr.mean())))
    forest = RandomForestRegressor(JUDGE_TREES, random_state=0, n_jobs=-1)
    return float(r2_score(y_te, forest.fit(X_tr[:, mask], y_tr).predict(X_te[:, mask])))


def run_split(r: int) -> dict:
    from sklearn.ensemble import RandomForestRegressor
    from sklearn.feature_selection import RFE, SelectKBest, f_regression

    from jaxsel import PPOSelector

    X, y, _, _ = outer_split(r)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sel = PPOSelector(random_state=0, n_jobs=-1).fit(X, y)
    out = {"jaxsel": {"mask": sel.get_support().tolist(), "seconds": time.perf_counter() - t0}}
    k = int(sel.get_support().sum())
    t0 = time.perf_counter()
    skb = SelectKBest(f_regression, k=k).fit(X, y)
    out["skb"] = {"mask": skb.get_support().tolist(), "seconds": time.perf_counter() - t0}
    t0 = time.perf_counter()
    forest = RandomForestRegressor(100, random_state=0, n_jobs=-1)
    rfe = RFE(forest, n_features_to_select=k, step=1).fit(X, y)
    out["rfe"] = {"mask": rfe.get_support().tolist(), "seconds": time.perf_counter() - t0}
    out["all"] = {"mask": [True] * X.shape[1], "seconds": 0.0}
    return out


def markdown(result: dict) -> str:
    d = result["d"]
    lines = [
        f"Regression on `load_diabetes` + {NOISE} noise columns (d = {d}), "
        f"{result['splits']} outer splits; judge RandomForestRegressor({JUDGE_TREES}), R² on "
        f"the outer test part. {result['machine']}",
        "",
        "| method | R² (mean ± SE) | vs jaxsel (paired) | k | noise columns kept | seconds |",
        "|---|---|---|---|---|---|",
    ]
    ref = result["methods"]["jaxsel"]["r2"]
    for method, e in result["methods"].items():
        m, se, n = mean_se(e["r2"])
        diff = "—"
        if method != "jaxsel":
            dm, dse, _ = mean_se([a - b for a, b in zip(e["r2"], ref, strict=True)])
            diff = f"{dm:+.3f} ± {dse:.3f}" + (" (tie)" if abs(dm) <= dse else "")
        lines.append(
            f"| {method} | {m:.3f} ± {se:.3f} (n={n}) | {diff} | {mean_se(e['k'])[0]:.1f} | "
            f"{mean_se(e['noise'])[0]:.1f} | {mean_se(e['seconds'])[0]:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--splits", type=int, default=5)
    ap.add_argument("--json", type=Path, default=RESULTS / "regression.json")
    ap.add_argument("--out", type=Path, default=RESULTS / "regression_runs")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    d = table()[0].shape[1]
    per = {m: {"r2": [], "k": [], "noise": [], "seconds": []} for m in METHODS}
    for r in range(args.splits):
        path = args.out / f"split_{r}.json"
        runs = json.loads(path.read_text()) if path.exists() else None
        if runs is None:
            runs = run_split(r)
            write_json(path, runs)
        for m in METHODS:
            mask = np.asarray(runs[m]["mask"], bool)
            score = judge(r, mask)
            for key, v in (
                ("r2", score),
                ("k", int(mask.sum())),
                ("noise", int(mask[d - NOISE :].sum())),
                ("seconds", runs[m]["seconds"]),
            ):
                per[m][key].append(v)
            print(f"split {r} {m:7s} R² {score:.3f}  k {int(mask.sum())}", flush=True)
    result = {"splits": args.splits, "d": d, "machine": machine_line(), "methods": per}
    write_json(args.json, result)
    write_text(args.json.with_suffix(".md"), markdown(result))
    print(markdown(result))


if __name__ == "__main__":
    main()
