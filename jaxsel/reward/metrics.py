"""The reward's metrics, jitted for the proxy's batches and in NumPy for the judge:
accuracy and macro precision / recall / F1 for classification, R² and the MAE skill for
regression; and the rank agreement of two rewards."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats

METRICS = ("accuracy", "precision", "recall", "f1")
# R² and the MAE skill, 1 − MAE / mean |y − ȳ| (0: the mean's error, 1: exact), both scale
# free and higher-is-better like the classification metrics they stand in for.
REGRESSION_METRICS = ("r2", "mae_skill")


def metric_names(task: str) -> tuple:
    return REGRESSION_METRICS if task == "regression" else METRICS


def headline(task: str) -> str:
    """The metric a summary quotes: macro-F1, or R² for regression."""
    return "r2" if task == "regression" else "f1"


def regression_metrics(y_true, y_pred, weight):
    """(..., 2) R² and MAE skill of ``y_pred`` (leading batch axes allowed) against the (n,)
    ``y_true``, rows weighted by (n,) ``weight`` (0 for padding rows, which count nowhere);
    both are measured against the weighted mean of ``y_true``, as scikit-learn's r2_score."""
    w = weight / jnp.maximum(weight.sum(), 1e-30)
    mean = (w * y_true).sum()
    sst = (w * (y_true - mean) ** 2).sum()
    sad = (w * jnp.abs(y_true - mean)).sum()
    sse = (w * (y_true - y_pred) ** 2).sum(-1)
    sae = (w * jnp.abs(y_true - y_pred)).sum(-1)
    return jnp.stack([1.0 - sse / jnp.maximum(sst, 1e-30), 1.0 - sae / jnp.maximum(sad, 1e-30)], -1)


def regression_metrics_np(y_true, y_pred, weight=None) -> np.ndarray:
    """NumPy twin of ``regression_metrics`` (the judge, the test split)."""
    y_true, y_pred = np.asarray(y_true, np.float64), np.asarray(y_pred, np.float64)
    w = np.ones(len(y_true)) if weight is None else np.asarray(weight, np.float64)
    w = w / w.sum()
    mean = (w * y_true).sum()
    sst, sad = (w * (y_true - mean) ** 2).sum(), (w * np.abs(y_true - mean)).sum()
    sse, sae = (w * (y_true - y_pred) ** 2).sum(), (w * np.abs(y_true - y_pred)).sum()
    return np.array([1.0 - sse / max(sst, 1e-300), 1.0 - sae / max(sad, 1e-300)])


def task_metrics_np(task: str, y_true, y_pred, n_classes: int, weight=None) -> np.ndarray:
    """The task's metrics (``metric_names``) in NumPy."""
    if task == "regression":
        return regression_metrics_np(y_true, y_pred, weight)
    return classification_metrics_np(y_true, y_pred, n_classes, weight)


def classification_metrics(y_true, y_pred, n_classes: int, weight=None):
    """accuracy and macro precision / recall / F1 (zero_division=0), as scikit-learn computes
    them when every class occurs in ``y_true``; ``weight``: (n,) row weights (its
    ``sample_weight``), None for ones. ``y_true`` is (n,); ``y_pred`` may carry leading batch
    axes. Rows whose true label is −1 are padding and count nowhere. The counts are one small
    matrix product per predicted class (measured ~8× faster than a one-hot (…, n, C)
    reduction inside the vmapped env step)."""
    true_1h = jax.nn.one_hot(y_true, n_classes)  # padding rows (label −1) are all zero
    valid = (y_true >= 0).astype(jnp.float32)
    if weight is not None:
        true_1h, valid = true_1h * weight[:, None], valid * weight
    counts_of = jnp.concatenate([true_1h, valid[:, None]], axis=1)  # (n, C + 1)
    counts = [
        jnp.einsum("...n,nk->...k", (y_pred == c).astype(jnp.float32), counts_of)
        for c in range(n_classes)
    ]
    tp = jnp.stack([k[..., c] for c, k in enumerate(counts)], axis=-1)
    n_pred = jnp.stack([k[..., n_classes] for k in counts], axis=-1)
    n_true = true_1h.sum(axis=0)
    acc = tp.sum(axis=-1) / jnp.maximum(valid.sum(), _least(weight))
    prec = jnp.where(n_pred > 0, tp / jnp.maximum(n_pred, _least(weight)), 0.0).mean(axis=-1)
    rec = jnp.where(n_true > 0, tp / jnp.maximum(n_true, _least(weight)), 0.0).mean(axis=-1)
    denom = n_pred + n_true
    f1 = jnp.where(denom > 0, 2 * tp / jnp.maximum(denom, _least(weight)), 0.0).mean(axis=-1)
    return jnp.stack([acc, prec, rec, f1], axis=-1)


def _least(weight):
    """A floor for the denominators that guards 0/0 only: 1 for counts, tiny for weights."""
    return 1.0 if weight is None else 1e-30


def classification_metrics_np(y_true, y_pred, n_classes: int, weight=None) -> np.ndarray:
    """NumPy twin of ``classification_metrics`` for host-side scoring (the RF judge): no
    per-shape compilation."""
    y_true, y_pred = np.asarray(y_true), np.asarray(y_pred)
    w = np.ones(len(y_true)) if weight is None else np.asarray(weight, np.float64)
    cm = np.zeros((n_classes, n_classes))
    np.add.at(cm, (y_true, y_pred), w)
    tp, n_pred, n_true = np.diag(cm), cm.sum(0), cm.sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        prec = np.where(n_pred > 0, tp / np.where(n_pred > 0, n_pred, 1), 0.0).mean()
        rec = np.where(n_true > 0, tp / np.where(n_true > 0, n_true, 1), 0.0).mean()
        both = n_pred + n_true
        f1 = np.where(both > 0, 2 * tp / np.where(both > 0, both, 1), 0.0).mean()
    total = w.sum()
    return np.array([tp.sum() / total if total > 0 else 0.0, prec, rec, f1])


def agreement(proxy_reward, rf_reward) -> dict:
    """Spearman rank correlation and mean absolute error between two reward vectors."""
    p, r = np.asarray(proxy_reward, np.float64), np.asarray(rf_reward, np.float64)
    rho = (
        stats.spearmanr(p, r).statistic
        if len(p) > 2 and p.std() > 0 and r.std() > 0
        else float("nan")
    )
    return {"spearman": float(rho), "mae": float(np.abs(p - r).mean())}
