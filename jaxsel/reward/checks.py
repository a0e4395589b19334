"""What a reward refuses before anything is fitted: settings a regression target cannot use,
and row weights that leave a class without weight or meet a judge that cannot take them."""

from __future__ import annotations

import dataclasses

import numpy as np
from sklearn.utils.validation import has_fit_parameter

from jaxsel.errors import JaxselError
from jaxsel.reward.config import RewardConfig


def teacher_mode(cfg: RewardConfig, task: str, weighted: bool) -> str:
    """``cfg.teacher`` resolved: "auto" is "rf" where the network cannot serve (a regression
    target, weighted rows)."""
    if cfg.teacher == "auto" and (task == "regression" or weighted):
        return "rf"
    return cfg.teacher


def check_task(task: str, cfg: RewardConfig) -> None:
    """Refuse settings a regression target cannot use: the masked-network teacher, the soft
    map (both read class probabilities), mixture components per class, a classifier judge."""
    if task != "regression":
        return
    if cfg.teacher == "masked_net":
        raise JaxselError(f"teacher {cfg.teacher!r} scores classes; a regression target uses 'rf'")
    if cfg.soft_map:
        raise JaxselError("soft_map reads class probabilities; a regression target has none")
    if cfg.components != 1:
        raise JaxselError("components are per class; a regression target takes components = 1")
    dataclasses.replace(cfg, task=task).judge_estimator()  # a regressor, or refused


def check_weighted(reward, cfg: RewardConfig) -> None:
    """Refuse row weights that leave a class without weight, or a judge or teacher that
    cannot take them."""
    sides = (
        ("fit", reward.y_fit, reward.w_fit, 2),  # a class's covariance needs two rows
        ("held-out", reward.y_rf_val, reward.w_rf_val, 1),
    )
    for side, y, w, least in sides if reward.task != "regression" else ():
        rows = np.bincount(y, weights=(w > 0).astype(float), minlength=reward.n_classes)
        if (rows < least).any():
            name = reward.dataset.class_names[int(np.argmin(rows))]
            what = "no weight" if rows.min() == 0 else "weight on one row only"
            raise JaxselError(
                f"sample_weight gives class {name} {what} on the reward's {side} rows"
            )
    if cfg.teacher == "masked_net":
        raise JaxselError(f"sample_weight is not supported with teacher {cfg.teacher!r}")
    judge = cfg.judge_estimator()
    if judge is not None and not has_fit_parameter(judge, "sample_weight"):
        raise JaxselError(
            f"judge {type(judge).__name__}'s fit takes no sample_weight; choose another judge"
        )
