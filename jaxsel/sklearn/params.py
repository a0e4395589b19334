"""``PPOSelector``'s parameters as the library's: the ``RunSpec`` they make, column names for
the columns given by position, the library's parameter names as the estimator's (for its
one-line errors), and the parameters back from a mask document's config."""

from __future__ import annotations

import numbers
import warnings

import numpy as np
from sklearn.utils import check_random_state

from jaxsel.agents.config import (
    Hyperparams,
    TrainConfig,
    check_lambdas,
    check_seed,
    front_lambdas,
)
from jaxsel.errors import JaxselError
from jaxsel.groups import COUNT_BY
from jaxsel.reward import RewardConfig, RewardWeights
from jaxsel.run.options import all_options, estimator_names, options_of
from jaxsel.search.config import FORMER_KEYS, SelectionConfig

# A former parameter name → the present one (kept one release with a ``FutureWarning``).
DEPRECATED = {"k": "n_features_to_select", "judge": "estimator", "fixed_features": "keep_features"}


def resolved_options(est, n_features=None, warn: bool = False) -> dict:
    """``est``'s size, judge and kept columns from the present names, or from a former name
    where only that is set (with a ``FutureWarning``): {"k": None for "auto" or an int,
    "estimator", "keep_features"}. A fraction of ``n_features`` columns needs ``n_features``
    (in ``fit``; None until then). ``warn``: say which former names are set (``fit`` does,
    once)."""
    given = {}
    for old, new in DEPRECATED.items():
        value = getattr(est, old)
        if value is None:
            continue
        if warn:
            warnings.warn(
                f"{old} is deprecated and will be removed in a later release: use {new}",
                FutureWarning,
                stacklevel=3,
            )
        given[new] = value
    size = est.n_features_to_select
    if "n_features_to_select" in given and size == "auto":
        size = given["n_features_to_select"]
    if isinstance(size, numbers.Real) and not isinstance(size, numbers.Integral):
        size = None if n_features is None else max(1, int(round(size * n_features)))
    estimator = est.estimator if est.estimator is not None else given.get("estimator", "rf")
    keep = est.keep_features if est.keep_features is not None else given.get("keep_features")
    return {"k": None if size == "auto" else size, "estimator": estimator, "keep_features": keep}


def seed_of(random_state, draw: bool = True) -> int:
    """The run's seed from ``random_state`` as scikit-learn reads it: an int as it is; None or
    a ``RandomState``, an int drawn from it (``draw=False``: 0, for checks before ``fit``)."""
    if isinstance(random_state, numbers.Integral) and not isinstance(random_state, bool):
        return check_seed(int(random_state), "random_state")
    if not draw:
        return 0
    return int(check_random_state(random_state).randint(np.iinfo(np.int32).max))


def run_spec_of(est, options: dict, seed: int, feature_names=None):
    """The ``RunSpec`` (unvalidated) that ``PPOSelector`` ``est``'s parameters make, its size,
    judge and kept columns from ``resolved_options`` and its seed from ``seed_of``; every other
    field is its parameter's value, or the value ``PPOSelector`` sets (``options``), or the
    field's default."""
    from jaxsel.run import RunSpec

    batch = est.num_envs * est.num_steps
    config = TrainConfig(
        **_fields_of(
            est, "train", hidden=tuple(est.hidden), num_minibatches=2 if batch % 2 == 0 else 1
        )
    )
    weights = RewardWeights.default(**_fields_of(est, "reward"))
    grid = {}
    if est.front or est.front_lambdas is not None:
        grid["count_penalty"] = (
            check_lambdas(list(est.front_lambdas), "front_lambdas")
            if est.front_lambdas is not None
            else front_lambdas(weights.count_penalty)
        )
    selection = SelectionConfig(
        **_fields_of(
            est,
            "selection",
            k=options["k"],
            keep_features=fixed_names(options["keep_features"], feature_names),
            groups=group_names(est.feature_groups, est.count_by, feature_names),
        )
    )
    return RunSpec(
        config=config,
        base=Hyperparams(**_fields_of(est, "ppo")),
        grid=grid,
        seeds=[seed],
        weights=weights,
        reward_config=RewardConfig(
            **_fields_of(
                est,
                "reward_rows",
                seed=seed,
                judge=options["estimator"],
                rf_trees=int(est.rf_trees),
            )
        ),
        selection=selection,
    )


def _fields_of(est, section: str, **given) -> dict:
    """``section``'s fields that ``est`` sets: ``given``, then each field's parameter, then
    the value ``PPOSelector`` sets where it differs from the field's default."""
    kw = {}
    for o in options_of(section):
        if o.name in given:
            kw[o.name] = given[o.name]
        elif o.estimator is not None:
            kw[o.name] = getattr(est, o.estimator)
        elif o.differs:
            kw[o.name] = o.estimator_default
    return kw


def fixed_names(keep_features, feature_names=None) -> tuple:
    """``keep_features`` as column names: names as given, integers as positions in
    ``feature_names`` (in ``fit``; ``()`` until then)."""
    fixed = () if keep_features is None else keep_features
    if isinstance(fixed, str | numbers.Integral):
        fixed = (fixed,)
    names = []
    for f in fixed:
        if isinstance(f, str):
            names.append(f)
        elif isinstance(f, numbers.Integral) and not isinstance(f, bool):
            if feature_names is None:
                continue
            if not 0 <= f < len(feature_names):
                raise JaxselError(
                    f"keep_features index {f} is out of range for {len(feature_names)} columns"
                )
            names.append(feature_names[int(f)])
        else:
            raise JaxselError(f"keep_features must be column names or indices, got {f!r}")
    return tuple(names)


def group_names(feature_groups, count_by: str, feature_names=None) -> dict | None:
    """``feature_groups`` as ``{name: [column names]}``: positions become the columns of
    ``feature_names`` (in ``fit``; a placeholder until then, checked there)."""
    groups = feature_groups
    if groups is None or groups == "prefix":  # "prefix": a CLI run's, by its signals
        return groups
    if count_by not in COUNT_BY:
        raise JaxselError(f"count_by must be one of {', '.join(COUNT_BY)}, got {count_by!r}")
    if isinstance(groups, dict):
        items = list(groups.items())
    elif isinstance(groups, list | tuple) and groups:
        items = [(f"group_{i + 1}", cols) for i, cols in enumerate(groups)]
    else:
        raise JaxselError(
            "feature_groups must be a list of column lists or a {name: [columns]} mapping"
        )
    out = {}
    for name, cols in items:
        if isinstance(cols, str | numbers.Integral) or not isinstance(cols, list | tuple):
            raise JaxselError(f"feature group '{name}' must be a list of columns, got {cols!r}")
        named = []
        for c in cols:
            if isinstance(c, numbers.Integral) and not isinstance(c, bool):
                if feature_names is None:
                    named.append(f"#{int(c)}")
                    continue
                if not 0 <= c < len(feature_names):
                    raise JaxselError(
                        f"feature group '{name}': index {c} is out of range for "
                        f"{len(feature_names)} columns"
                    )
                named.append(feature_names[int(c)])
            elif isinstance(c, str):
                named.append(c)
            else:
                raise JaxselError(
                    f"feature group '{name}': columns must be names or indices, got {c!r}"
                )
        out[str(name)] = named
    return out


# A library parameter → this estimator's, for its one-line errors.
ESTIMATOR_NAMES = {k: v for k, v in estimator_names().items() if k != v} | {"judge": "estimator"}

# A CLI run's resolved config, by section and key, for the parameters it records.
CONFIG_KEYS = {o.estimator: (o.section, o.name) for o in all_options() if o.estimator is not None}


def params_from_config(config: dict, known) -> dict:
    """``PPOSelector`` parameters (of the names ``known``) from a mask document's ``config``."""
    own = config.get("estimator", {}).get("params")
    if own is not None:
        params = dict(own)
    else:
        selection = config.get("selection", {})
        former = {new: selection[old] for old, new in FORMER_KEYS.items() if old in selection}
        config = config | {"selection": former | selection}  # a mask of a former release
        params = {
            name: config[section][key]
            for name, (section, key) in CONFIG_KEYS.items()
            if key in config.get(section, {})
        }
    if "hidden" in params:
        params["hidden"] = tuple(params["hidden"])
    if own is None and "count_penalty" in config.get("grid", {}):
        params["front_lambdas"] = tuple(config["grid"]["count_penalty"])
    for old, new in DEPRECATED.items():  # a mask written before the names changed
        if old in params:
            value = params.pop(old)
            if new not in params and value is not None and value != "rf":
                params[new] = value
    for name in ("front_lambdas", "keep_features"):
        if isinstance(params.get(name), list):
            params[name] = tuple(params[name])
    return {k: v for k, v in params.items() if k in known}
