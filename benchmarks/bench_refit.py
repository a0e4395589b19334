"""Seconds per fit of ``PPOSelector`` inside a ``GridSearchCV``: the first fit compiles the
training and scoring programs, the later folds reuse them wherever their shapes match (the
proxy's validation rows are padded to a power of two, so folds of similar size share one
shape).

    python benchmarks/bench_refit.py [--smoke] [--json OUT.json]

Breast cancer (569 rows, 30 columns), 3 folds × 2 learning rates, then the refit on all rows;
each fit is timed by the estimator's own wall clock, one process, no persistent cache.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from machine import machine_line  # noqa: E402
from sklearn.datasets import load_breast_cancer  # noqa: E402
from sklearn.ensemble import RandomForestClassifier  # noqa: E402
from sklearn.model_selection import GridSearchCV  # noqa: E402
from sklearn.pipeline import Pipeline  # noqa: E402

from jaxsel.io.atomic import write_json  # noqa: E402
from jaxsel.sklearn import PPOSelector  # noqa: E402


class TimedSelector(PPOSelector):
    """``PPOSelector`` that records each fit's seconds and rows in ``FITS``."""

    def fit(self, X, y=None, **kw):
        t0 = time.perf_counter()
        out = super().fit(X, y, **kw)
        FITS.append({"rows": int(len(X)), "seconds": time.perf_counter() - t0})
        return out


FITS: list[dict] = []


def settings(smoke: bool) -> dict:
    """The selector's budget: the smoke test's tiny one, or a short real run's."""
    if smoke:
        return dict(total_steps=256, num_envs=16, num_steps=8, hidden=(32,), polish_fits=2) | dict(
            selection_starts=2, verify_top=2, rf_trees=20, teacher="rf"
        )
    return dict(total_steps=8_192, polish_fits=4)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--smoke", action="store_true", help="2 folds, one lr, a tiny budget: the smoke test"
    )
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    print(machine_line())
    X, y = load_breast_cancer(return_X_y=True)
    pipe = Pipeline(
        [
            ("select", TimedSelector(**settings(args.smoke), random_state=0)),
            ("clf", RandomForestClassifier(100, random_state=0)),
        ]
    )
    lrs = [1e-3] if args.smoke else [1e-3, 3e-3]
    search = GridSearchCV(pipe, {"select__lr": lrs}, cv=2 if args.smoke else 3, n_jobs=1)
    search.fit(X, y)
    for i, f in enumerate(FITS):
        label = "refit on all rows" if i == len(FITS) - 1 else f"fold fit {i + 1}"
        print(f"{label}: {f['rows']} rows, {f['seconds']:.1f} s")
    later = [f["seconds"] for f in FITS[1:-1]]
    summary = {
        "first_fit_s": FITS[0]["seconds"],
        "later_fold_fit_s_mean": sum(later) / len(later),
        "refit_s": FITS[-1]["seconds"],
    }
    print(
        f"first fit {summary['first_fit_s']:.1f} s; later folds "
        f"{summary['later_fold_fit_s_mean']:.1f} s on average; refit {summary['refit_s']:.1f} s"
    )
    if args.json:
        write_json(args.json, {"machine": machine_line(), "fits": FITS, "summary": summary})


if __name__ == "__main__":
    main()
