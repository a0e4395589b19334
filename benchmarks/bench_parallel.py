"""``PPOSelector`` inside a parallel ``GridSearchCV``: the wall-clock and the machine's load
with the search's ``n_jobs=2`` over selectors of ``n_jobs=1``, against the search on one job.

    python benchmarks/bench_parallel.py [--smoke] [--json OUT.json]

Breast cancer (569 rows, 30 columns), 3 folds × 2 learning rates and the refit. The load is
the run queue's length (``/proc/loadavg``'s runnable tasks, this process and every other)
sampled every 0.2 s while the search runs: near the cores where each job keeps to its share,
above them where forests or XLA's threads oversubscribe.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from bench_refit import settings  # noqa: E402
from machine import machine_line  # noqa: E402
from sklearn.datasets import load_breast_cancer  # noqa: E402
from sklearn.ensemble import RandomForestClassifier  # noqa: E402
from sklearn.model_selection import GridSearchCV  # noqa: E402
from sklearn.pipeline import Pipeline  # noqa: E402

from jaxsel.io.atomic import write_json  # noqa: E402
from jaxsel.sklearn import PPOSelector  # noqa: E402


class LoadSampler:
    """The mean and peak of the runnable tasks while it is open (Linux)."""

    def __init__(self, every: float = 0.2):
        self.every, self.samples, self._stop = every, [], threading.Event()

    def __enter__(self):
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    def _run(self):
        while not self._stop.wait(self.every):
            running = Path("/proc/loadavg").read_text().split()[3].split("/")[0]
            self.samples.append(int(running) - 1)  # less this sampler's own read

    def summary(self) -> dict:
        s = self.samples or [0]
        return {"mean": sum(s) / len(s), "peak": max(s), "samples": len(s)}


def search(search_jobs: int, settings: dict, X, y) -> dict:
    pipe = Pipeline(
        [
            ("select", PPOSelector(**settings, n_jobs=1, random_state=0)),
            ("clf", RandomForestClassifier(100, random_state=0, n_jobs=1)),
        ]
    )
    lrs = [1e-3, 3e-3]
    grid = GridSearchCV(pipe, {"select__lr": lrs}, cv=3, n_jobs=search_jobs)
    t0 = time.perf_counter()
    with LoadSampler() as load:
        grid.fit(X, y)
    wall = time.perf_counter() - t0
    return {
        "search_n_jobs": search_jobs,
        "wall_s": wall,
        "load": load.summary(),
        "best_lr": grid.best_params_["select__lr"],
        "selected": int(grid.best_estimator_[0].get_support().sum()),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="a tiny budget: the smoke test")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    print(machine_line(), f"· {os.cpu_count()} cores")
    X, y = load_breast_cancer(return_X_y=True)
    rows = []
    for jobs in (1, 2):
        row = search(jobs, settings(args.smoke), X, y)
        rows.append(row)
        print(
            f"GridSearchCV(n_jobs={jobs}) over PPOSelector(n_jobs=1): {row['wall_s']:.1f} s, "
            f"load mean {row['load']['mean']:.2f} (peak {row['load']['peak']}), "
            f"best lr {row['best_lr']:g}, {row['selected']} columns"
        )
    ratio = rows[0]["wall_s"] / rows[1]["wall_s"]
    print(f"speed-up of n_jobs=2 over n_jobs=1: {ratio:.2f}×")
    if args.json:
        write_json(args.json, {"machine": machine_line(), "runs": rows, "speedup": ratio})


if __name__ == "__main__":
    main()
