"""``PPOSelector``'s parameter constraints in scikit-learn's own form, so that a bad value
raises scikit-learn's ``InvalidParameterError`` naming the parameter, as its estimators do.

scikit-learn keeps these helpers in ``sklearn.utils._param_validation``, the module its own
estimators and the maintained third-party ones (imbalanced-learn) use; the version floor in
``pyproject.toml`` is the oldest that CI runs them on (``docs/decisions.md``).
"""

from __future__ import annotations

import os
from numbers import Integral, Real

from sklearn.utils._param_validation import HasMethods, Interval, Options, RealNotInt, StrOptions

from jaxsel.groups import COUNT_BY
from jaxsel.reward.config import CONSTANT_COLUMNS, REGRESSION_METRICS, TEACHERS
from jaxsel.search.config import SCREENS

SPLITS = {"auto", "stratified", "group", "block"}
TASKS = {"auto", "classification", "regression"}


def _positive(kind=Integral):
    return Interval(kind, 1, None, closed="left")


def _non_negative(kind=Integral):
    return Interval(kind, 0, None, closed="left")


JUDGE = [None, str, HasMethods(["fit", "predict"])]

PARAMETER_CONSTRAINTS = {
    "total_steps": [_positive()],
    "num_envs": [_positive()],
    "num_steps": [_positive()],
    "hidden": [tuple, list],
    "lr": [Interval(Real, 0, None, closed="neither")],
    "clip": [Interval(Real, 0, 1, closed="neither")],
    "ent_coef": [_non_negative(Real)],
    "gamma": [Interval(Real, 0, 1, closed="both")],
    "count_penalty": [_non_negative(Real)],
    "corr_penalty": [_non_negative(Real)],
    "calibrate_every": [_non_negative()],
    "patience": [_non_negative()],
    "test_size": [Interval(RealNotInt, 0, 1, closed="neither")],
    "split": [StrOptions(SPLITS)],
    "block_rows": [None, _positive()],
    "selection_starts": [_non_negative()],
    "verify_top": [_positive()],
    "polish_fits": [_non_negative()],
    "rf_trees": [_positive()],
    "teacher": [StrOptions(set(TEACHERS))],
    "estimator": JUDGE,
    "judge": JUDGE,
    "constant_columns": [StrOptions(set(CONSTANT_COLUMNS))],
    "screen": [StrOptions(set(SCREENS))],
    "size_tolerance": [Interval(Real, 0, 100, closed="left")],
    "max_loss": [Interval(Real, 0, 1, closed="both")],
    "n_features_to_select": [
        StrOptions({"auto"}),
        _positive(),
        Interval(RealNotInt, 0, 1, closed="neither"),
    ],
    "k": [None, _positive()],
    "front": ["boolean"],
    "front_lambdas": [None, "array-like"],
    "front_polish_fits": [_non_negative()],
    "keep_features": [None, str, Integral, "array-like"],
    "fixed_features": [None, str, Integral, "array-like"],
    "stability": [Options(Integral, {0}), Interval(Integral, 2, None, closed="left")],
    "feature_groups": [None, StrOptions({"prefix"}), dict, list, tuple],
    "count_by": [StrOptions(set(COUNT_BY))],
    "task": [StrOptions(TASKS)],
    "regression_metric": [StrOptions(set(REGRESSION_METRICS))],
    "n_jobs": [None, Integral],
    "random_state": ["random_state"],
    "cache_dir": [None, str, os.PathLike],
    "verbose": ["verbose"],
}
