"""The reward's rows, an inner block split of the training side, and the feature columns a
reward can be fitted on.

The proxy is fitted on the fit rows and scored on the validation rows; the RF judge fits on a
random sample of the fit rows and scores on a larger sample of the held-out side. A column
with no variance on the training rows or on the fit rows gives the proxy nothing to
standardize, so ``flat_columns`` names it before a run starts.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from jaxsel.data import Dataset, block_split
from jaxsel.errors import JaxselError, JaxselWarning
from jaxsel.reward.config import CONSTANT_COLUMNS, RewardConfig


@dataclasses.dataclass(frozen=True)
class RewardRows:
    """Indices into the dataset's training rows (``dataset.train()``)."""

    fit: np.ndarray  # the proxy's fit rows
    val: np.ndarray  # the proxy's validation rows
    rf_val: np.ndarray  # the RF judge's held-out rows (a superset of ``val``)
    rf_fit: np.ndarray  # the RF judge's fit rows, as positions within ``fit``


def _subsample(rng, rows, limit):
    return rows if len(rows) <= limit else np.sort(rng.choice(rows, limit, replace=False))


def reward_rows(dataset: Dataset, config: RewardConfig) -> RewardRows:
    """The inner block split of the training rows and the samples each part of the reward
    uses; every class must appear on the fit and the validation side."""
    train = dataset.train()
    inner_test = block_split(train.strata(), train.block, config.val_fraction, config.seed)
    rng = np.random.default_rng([config.seed, 11])
    fit = _subsample(rng, np.flatnonzero(~inner_test), config.max_fit_rows)
    rf_val = _subsample(
        rng, np.flatnonzero(inner_test), max(config.rf_max_val_rows, config.max_val_rows)
    )
    val = _subsample(rng, rf_val, config.max_val_rows)
    for side, rows in (("fit", fit), ("validation", val)):
        if dataset.is_regression:
            if len(np.unique(train.y[rows])) < 2:
                raise JaxselError(f"the reward's {side} rows hold fewer than 2 target values")
            continue
        missing = sorted(set(range(dataset.n_classes)) - set(np.unique(train.y[rows]).tolist()))
        if missing:
            names = ", ".join(dataset.class_names[i] for i in missing)
            raise JaxselError(
                f"the reward's {side} rows have no class {names}; the held-out split is "
                "missing a class"
            )
    # The RF judge's own random sample of the fit rows (a prefix would miss whole runs).
    rf_fit = _subsample(rng, np.arange(len(fit)), config.rf_max_fit_rows)
    return RewardRows(fit=fit, val=val, rf_val=rf_val, rf_fit=rf_fit)


def flat_columns(dataset: Dataset, config: RewardConfig) -> dict[int, str]:
    """Columns with no variance on the rows they would be fitted on: index → where."""
    train = dataset.train().X
    flat = {int(j): "the training rows" for j in np.flatnonzero(np.ptp(train, axis=0) == 0)}
    if len(train) and len(flat) < dataset.n_features:
        fit = train[reward_rows(dataset, config).fit]
        for j in np.flatnonzero(np.ptp(fit, axis=0) == 0):
            flat.setdefault(int(j), "the reward's fit rows (an inner split of the training rows)")
    return dict(sorted(flat.items()))


def screen_columns(dataset: Dataset, config: RewardConfig, constant_columns: str = "drop"):
    """The dataset without its flat columns, and what was left out (name and where it is
    flat). ``constant_columns="error"`` refuses such a column instead; a dataset of nothing
    but flat columns is refused either way."""
    if constant_columns not in CONSTANT_COLUMNS:
        raise JaxselError(
            f"constant_columns must be one of {', '.join(CONSTANT_COLUMNS)}, got {constant_columns!r}"
        )
    flat = flat_columns(dataset, config)
    if not flat:
        return dataset, []
    names = dataset.feature_names
    j, where = next(iter(flat.items()))
    if constant_columns == "error" or len(flat) == dataset.n_features:
        every = "every feature column is" if len(flat) == dataset.n_features else None
        raise JaxselError(
            f"{every} constant on {where}; nothing to select"
            if every
            else f"feature column '{names[j]}' is constant on {where}; drop it "
            "(or leave it to the run: constant_columns drop)",
            mentions=("constant_columns",),
        )
    dropped = [{"name": names[i], "constant_on": w} for i, w in flat.items()]
    listed = ", ".join(f"'{d['name']}'" for d in dropped[:6]) + (" …" if len(flat) > 6 else "")
    warnings.warn(
        f"left out {len(flat)} constant feature column(s), no variance on the rows they are "
        f"fitted on: {listed}",
        JaxselWarning,
        stacklevel=2,
    )
    kept = [n for i, n in enumerate(names) if i not in flat]
    return dataset.columns(kept), dropped
