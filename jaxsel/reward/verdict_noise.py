"""How much of a verdict is chance: the standard error of a judge's score from its per-row
predictions, by clusters of rows (a time series' blocks, a table's single rows), alone or
paired with another subset's verdict on the same rows.

A verdict's headline is a mix of accuracy and macro precision / recall / F1 (R² and the MAE
skill for regression); its noise is measured on the per-row loss whose mean the first metric
is (1 − correct for classification, the squared error over the rows' variance for regression),
so that a standard error is a mean's, clustered where rows come in blocks: rows of one block
are not independent draws.
"""

from __future__ import annotations

import numpy as np


def row_losses(task: str, y, pred, weight=None) -> np.ndarray:
    """(n,) each row's share of the loss: 1 − correct, or for regression the squared error
    over the (weighted) variance of ``y``, whose mean is 1 − R²."""
    y, pred = np.asarray(y), np.asarray(pred)
    if task != "regression":
        return (y != pred).astype(np.float64)
    w = np.ones(len(y)) if weight is None else np.asarray(weight, np.float64)
    mean = np.average(y, weights=w)
    var = max(float(np.average((y - mean) ** 2, weights=w)), 1e-300)
    return (y.astype(np.float64) - pred) ** 2 / var


def standard_error(losses, clusters, weight=None) -> float:
    """The cluster-robust standard error of the weighted mean of ``losses`` (n,) whose rows
    come in ``clusters`` (n,) ids; each row its own cluster gives the plain one."""
    losses = np.asarray(losses, np.float64)
    w = np.ones(len(losses)) if weight is None else np.asarray(weight, np.float64)
    total = w.sum()
    if total <= 0 or len(losses) < 2:
        return float("inf")
    resid = w * (losses - (w * losses).sum() / total)
    _, ids = np.unique(clusters, return_inverse=True)
    sums = np.bincount(ids, weights=resid)
    g = len(sums)
    if g < 2:
        return float("inf")
    return float(np.sqrt(g / (g - 1) * (sums**2).sum()) / total)


def paired_standard_error(losses_a, losses_b, clusters, weight=None) -> float:
    """The standard error of the difference between two verdicts on the same rows."""
    return standard_error(np.asarray(losses_a) - np.asarray(losses_b), clusters, weight)


def expected_best_null(n_compared: int) -> float:
    """About how many standard errors the best of ``n_compared`` moves that change nothing
    gains by chance: the expected maximum of that many standard normals (Blom's
    approximation; 0.56 for 2, 1.54 for 10, 2.25 for 50). An accepted move must clear it."""
    from scipy.stats import norm

    n = max(int(n_compared), 1)
    if n == 1:
        return 0.0
    return float(norm.ppf((n - 0.375) / (n + 0.25)))
