"""Which rows a verdict is fitted and scored on, and how: the judge's fit and held-out rows
together for an out-of-bag or out-of-fold verdict, their folds by blocks, and the verdict's
kind resolved from the config, the judge and the rows' blocks."""

from __future__ import annotations

import warnings

import numpy as np

from jaxsel.errors import JaxselError
from jaxsel.reward.config import RewardConfig


def verdict_kind(cfg: RewardConfig, estimator, blocks) -> str:
    """``cfg.verdict`` resolved: "auto" is out-of-bag for the forest (``estimator`` None) on
    independent rows (every judge row its own block in ``blocks``), else folds by block."""
    if cfg.verdict == "oob" and estimator is not None:
        raise JaxselError(
            "verdict 'oob' needs the forest judge; another estimator has no out-of-bag "
            "estimate (use 'kfold')"
        )
    n_blocks = len(np.unique(blocks))
    if cfg.verdict == "kfold" and n_blocks < 2:
        raise JaxselError("verdict 'kfold' needs at least 2 blocks among the judge's rows")
    if cfg.verdict != "auto":
        return cfg.verdict
    if n_blocks < 2:  # one run: nothing to fold by, the held-out rows judge
        return "holdout"
    independent = n_blocks == len(blocks)
    return "oob" if estimator is None and independent else "kfold"


def verdict_rows(reward) -> tuple:
    """(X, y, weight or None, blocks) of every judge row: its fit rows, then its held-out
    rows, the rows an out-of-bag or out-of-fold verdict is fitted and scored on."""
    X = np.concatenate([reward.X_rf_fit, reward.X_rf_val])
    y = np.concatenate([reward.y_rf_fit, reward.y_rf_val])
    w = None if reward.w_rf_fit is None else np.concatenate([reward.w_rf_fit, reward.w_rf_val])
    return X, y, w, np.concatenate([reward.b_rf_fit, reward.b_rf_val])


def verdict_folds(y, blocks, n_folds: int, seed: int, task: str) -> np.ndarray:
    """(n,) each row's fold: whole blocks to a fold, each class spread over the folds
    (scikit-learn's ``StratifiedGroupKFold``; ``GroupKFold`` for a regression target); as
    many folds as blocks where there are fewer (``verdict_kind`` gives one block a holdout)."""
    from sklearn.model_selection import GroupKFold, StratifiedGroupKFold

    n_folds = min(n_folds, len(np.unique(blocks)))
    if task == "regression":
        cv = GroupKFold(n_splits=n_folds, shuffle=True, random_state=seed)
    else:
        cv = StratifiedGroupKFold(n_splits=n_folds, shuffle=True, random_state=seed)
    folds = np.zeros(len(y), np.int64)
    with warnings.catch_warnings():  # a class with fewer blocks than folds: spread as it can
        warnings.filterwarnings("ignore", "The least populated class", UserWarning)
        for f, (_, held) in enumerate(cv.split(np.zeros(len(y)), y, groups=blocks)):
            folds[held] = f
    return folds
