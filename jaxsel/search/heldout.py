"""A selection measured on the dataset's test split, which selection never looked at: a
subset's metrics by the run's judge (fitted on the train split), and the points of an
accuracy–size front, each with its own."""

from __future__ import annotations

import numpy as np

from jaxsel import bitmask, distributed
from jaxsel.io.export import named_metrics
from jaxsel.reward import verdict_store
from jaxsel.reward.config import RewardConfig
from jaxsel.reward.judge_spec import make_estimator
from jaxsel.reward.metrics import metric_names, task_metrics_np


def heldout_metrics(
    dataset, mask, seed: int = 0, trees: int = 100, n_jobs: int = -1, judge=None
) -> dict:
    """RF(trees) (a regressor for a regression target), or a clone of the ``judge`` (its
    ``random_state`` set to ``seed``), fitted on the train split with the masked columns and
    scored on the test split, both weighted by the dataset's row weights where it has them.
    The forest, and so the result, does not depend on ``n_jobs``; the default forest's metrics
    are kept in the verdict store (``reward.verdict_store``), where a later run finds them."""
    mask = np.asarray(mask, dtype=bool)
    tr, te = dataset.train(), dataset.test()
    regression = dataset.is_regression
    names = metric_names(dataset.task) + (("mae", "rmse") if regression else ())
    store = _store_path(tr, te, dataset, seed, trees) if judge is None else None
    key = (verdict_store.TEST, trees, bitmask.key_of(bitmask.pack_np(mask)))
    if store is not None:
        row = verdict_store.load(store).get(key)
        if row is not None:
            return {name: float(v) for name, v in zip(names, row, strict=True)}
    out = _fitted_metrics(dataset, tr, te, mask, seed, trees, n_jobs, judge)
    if store is not None:
        verdict_store.add(store, key, [out[name] for name in names])
    return out


def _store_path(tr, te, dataset, seed: int, trees: int):
    """The verdict store's file of the forest fitted on ``tr`` and scored on ``te`` (None where
    the store is off or the run spans processes)."""
    folder = verdict_store.folder()
    if folder is None or distributed.multi_process():
        return None
    arrays = (tr.X, tr.y, tr.weight, te.X, te.y, te.weight)
    settings = {"judge": "test split", "trees": trees, "seed": seed, "task": dataset.task}
    return folder / f"{verdict_store.judge_key(arrays, settings)}.npz"


def _fitted_metrics(dataset, tr, te, mask, seed, trees, n_jobs, judge) -> dict:
    """``heldout_metrics`` by a model fitted now."""
    regression = dataset.is_regression
    weight = {} if tr.weight is None else {"sample_weight": tr.weight}
    if not mask.any():
        empty = (
            np.average(tr.y, weights=tr.weight)
            if regression
            else np.bincount(tr.y, weights=tr.weight).argmax()
        )
        pred = np.full(len(te.y), empty)
    else:
        model = make_estimator(judge, dataset.task, trees, seed, n_jobs)
        model.fit(tr.X[:, mask], tr.y, **weight)
        pred = model.predict(te.X[:, mask])
    vals = task_metrics_np(dataset.task, te.y, pred, dataset.n_classes, te.weight)
    out = {name: float(v) for name, v in zip(metric_names(dataset.task), vals, strict=True)}
    if regression:  # and the errors themselves, in the target's units
        w = np.ones(len(te.y)) if te.weight is None else te.weight
        err = np.asarray(pred, np.float64) - te.y
        out["mae"] = float(np.average(np.abs(err), weights=w))
        out["rmse"] = float(np.sqrt(np.average(err**2, weights=w)))
    return out


def test_metrics(dataset, mask, rc: RewardConfig, n_jobs: int | None = None) -> dict:
    """The test split's metrics of ``mask`` by the judge that ``rc`` configures, its forest on
    ``n_jobs`` (default ``rc.n_jobs``)."""
    return heldout_metrics(
        dataset,
        mask,
        seed=rc.seed,
        trees=rc.rf_trees,
        n_jobs=rc.n_jobs if n_jobs is None else n_jobs,
        judge=rc.judge_estimator(),
    )


def front_points(front: list, dataset, rc: RewardConfig) -> list[dict]:
    """``mask.json``'s front: one point per distinct subset of the λ grid's selections
    (``Selection``s in increasing λ; the λ that chose the same subset merged into one point),
    each RF-verified on the reward's held-out rows and measured on the test split."""
    points: dict[bytes, dict] = {}
    for p in front:
        key = bitmask.key_of(bitmask.pack_np(p.mask))
        if key in points:
            points[key]["count_penalty"].append(p.count_penalty)
            points[key]["polish_rf_fits"] += float(p.polish["rf_fits"])
            continue
        points[key] = {
            "count_penalty": [p.count_penalty],
            "k": int(p.mask.sum()),
            "selected": names_of(dataset, p.mask),
            "rf_reward": float(p.rf["reward"]),
            "rf_validation": named_metrics(p.rf["metrics"], dataset.task),
            "rf_test": test_metrics(dataset, p.mask, rc),
            "polish_rf_fits": float(p.polish["rf_fits"]),
        }
    return list(points.values())


def names_of(dataset, mask) -> list[str]:
    """The names of ``mask``'s columns of ``dataset``."""
    return [n for n, m in zip(dataset.feature_names, mask, strict=True) if m]
