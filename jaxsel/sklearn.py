"""``PPOSelector``: the PPO feature selector as a scikit-learn selector (fit / transform /
get_support), usable inside ``Pipeline`` and ``GridSearchCV``; ``to_json`` writes the same
mask JSON as the CLI and ``from_json`` restores a fitted selector from it."""

from __future__ import annotations

import dataclasses
import numbers

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.feature_selection import SelectorMixin
from sklearn.utils.multiclass import check_classification_targets, type_of_target
from sklearn.utils.validation import check_is_fitted, validate_data

from jaxsel import data
from jaxsel.agents.config import (
    Hyperparams,
    TrainConfig,
    check_lambdas,
    check_seed,
    front_lambdas,
)
from jaxsel.data.readers import infer_task
from jaxsel.errors import JaxselError
from jaxsel.groups import COUNT_BY
from jaxsel.io.export import load_mask, save_mask
from jaxsel.reward import RewardConfig, RewardWeights
from jaxsel.reward.judge_spec import judge_label
from jaxsel.search.config import SelectionConfig, estimator_names


class PPOSelector(SelectorMixin, BaseEstimator):
    """Select features with a PPO agent over the bitmask environment.

    ``split``: what the held-out splits (the test split and the reward's inner one) keep
    whole: ``"stratified"`` single rows, stratified by class (a table of independent rows);
    ``"group"`` the ``groups`` passed to ``fit`` (runs, recordings, subjects); ``"block"``
    consecutive blocks of ``block_rows`` rows in the order given (a time series). ``"auto"``:
    group where ``groups`` are given, block where ``block_rows`` is, else stratified.
    ``rf_trees`` sizes the random-forest judge (calibration, verification, held-out scores);
    ``judge``, an unfitted scikit-learn classifier (or ``"module:Class"``), replaces it with
    clones of that one.
    ``teacher="masked_net"`` fits the calibration map to a masked-input network's scores of
    many visited subsets instead of the judge's of a few (``RewardConfig.teacher``).
    A column with no variance on the rows it is fitted on is left out with a warning
    (``constant_columns="drop"``, listed in ``mask_document_["dropped"]``) or refused
    (``"error"``). ``k``: select exactly k features. ``front=True``: agents for a grid of
    count penalties (``front_lambdas``, default multiples 0…16 of ``count_penalty``) trained
    as one program; ``front_`` lists a subset per penalty (k, names, RF-verified and test
    macro-F1) and the support stays ``count_penalty``'s, the only point polished unless
    ``front_polish_fits`` gives the others a budget too. ``fixed_features`` (column names, or
    positions in X): always selected, counted in the size, never offered to the agent.
    ``patience``: training stops once the best RF-judged reward has not risen for that many
    calibrations. ``stability=B``: the selection repeated on B block bootstrap resamples of
    the rows; ``stability_`` holds each feature's frequency and Nogueira's index.
    ``feature_groups`` (lists of column names or positions, or ``{name: [columns]}``): each
    group is selected or left out whole (the agent adds groups, every search flips them);
    ``count_by`` says whether the count penalty counts groups or their columns;
    ``selected_groups_`` names the groups selected. ``task``: "auto" selects for regression
    where y is continuous (``type_of_target``), the reward's metric then R² or, with
    ``regression_metric="mae"``, the MAE skill, and the judge a RandomForestRegressor.
    """

    def __init__(
        self,
        total_steps: int = 20_000,
        num_envs: int = 32,
        num_steps: int = 8,
        hidden: tuple = (64,),
        lr: float = 1e-3,
        clip: float = 0.2,
        ent_coef: float = 0.01,
        gamma: float = 0.95,
        count_penalty: float = RewardWeights.count_penalty,
        corr_penalty: float = RewardWeights.corr_penalty,
        calibrate_every: int = 3,
        patience: int = 0,
        test_size: float = 0.3,
        split: str = "auto",
        block_rows: int | None = None,
        selection_starts: int = SelectionConfig.starts,
        verify_top: int = SelectionConfig.verify_top,
        polish_fits: int = SelectionConfig.polish_fits,
        rf_trees: int = 100,
        teacher: str = "rf",
        judge="rf",
        constant_columns: str = "drop",
        k: int | None = None,
        front: bool = False,
        front_lambdas: tuple | None = None,
        front_polish_fits: int = 0,
        fixed_features: tuple | None = None,
        stability: int = 0,
        feature_groups=None,
        count_by: str = "groups",
        task: str = "auto",
        regression_metric: str = "r2",
        random_state: int = 0,
    ):
        self.total_steps = total_steps
        self.num_envs = num_envs
        self.num_steps = num_steps
        self.hidden = hidden
        self.lr = lr
        self.clip = clip
        self.ent_coef = ent_coef
        self.gamma = gamma
        self.count_penalty = count_penalty
        self.corr_penalty = corr_penalty
        self.calibrate_every = calibrate_every
        self.patience = patience
        self.test_size = test_size
        self.split = split
        self.block_rows = block_rows
        self.selection_starts = selection_starts
        self.verify_top = verify_top
        self.polish_fits = polish_fits
        self.rf_trees = rf_trees
        self.teacher = teacher
        self.judge = judge
        self.constant_columns = constant_columns
        self.k = k
        self.front = front
        self.front_lambdas = front_lambdas
        self.front_polish_fits = front_polish_fits
        self.fixed_features = fixed_features
        self.stability = stability
        self.feature_groups = feature_groups
        self.count_by = count_by
        self.task = task
        self.regression_metric = regression_metric
        self.random_state = random_state

    def run_spec(self, feature_names=None):
        """The ``RunSpec`` that ``fit`` trains with (``feature_names``: the columns of X, for
        ``fixed_features`` and ``feature_groups`` given by position). A refusal names this
        estimator's parameter."""
        from jaxsel.run import RunSpec

        try:
            return self._run_spec(RunSpec, feature_names).validate()
        except JaxselError as exc:
            raise exc.renamed(_ESTIMATOR_NAMES) from None

    def _run_spec(self, RunSpec, feature_names):
        config = TrainConfig(
            num_envs=self.num_envs,
            num_steps=self.num_steps,
            total_steps=self.total_steps,
            num_minibatches=2 if (self.num_envs * self.num_steps) % 2 == 0 else 1,
            hidden=tuple(self.hidden),
            updates_per_chunk=5,
            calibrate_every=self.calibrate_every,
            patience=self.patience,
            checkpoint_every=0,
        )
        weights = RewardWeights.default(
            count_penalty=self.count_penalty, corr_penalty=self.corr_penalty
        )
        grid = {}
        if self.front or self.front_lambdas is not None:
            grid["count_penalty"] = (
                check_lambdas(list(self.front_lambdas), "front_lambdas")
                if self.front_lambdas is not None
                else front_lambdas(weights.count_penalty)
            )
        selection = SelectionConfig(
            starts=self.selection_starts,
            verify_top=self.verify_top,
            polish_fits=self.polish_fits,
            front_polish_fits=self.front_polish_fits,
            constant_columns=self.constant_columns,
            k=self.k,
            keep_features=self._fixed_names(feature_names),
            stability=self.stability,
            groups=self._group_names(feature_names),
            count_by=self.count_by,
        )
        return RunSpec(
            config=config,
            base=Hyperparams(
                lr=self.lr, clip_eps=self.clip, ent_coef=self.ent_coef, gamma=self.gamma
            ),
            grid=grid,
            seeds=[check_seed(int(self.random_state), "random_state")],
            weights=weights,
            reward_config=RewardConfig(
                seed=int(self.random_state),
                rf_trees=int(self.rf_trees),
                teacher=self.teacher,
                judge=self.judge,
                regression_metric=self.regression_metric,
            ),
            selection=selection,
        )

    def _fixed_names(self, feature_names=None) -> tuple:
        """``fixed_features`` as column names: names as given, integers as positions in
        ``feature_names`` (in ``fit``; ``()`` until then)."""
        fixed = () if self.fixed_features is None else self.fixed_features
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
                        f"fixed_features index {f} is out of range for {len(feature_names)} columns"
                    )
                names.append(feature_names[int(f)])
            else:
                raise JaxselError(f"fixed_features must be column names or indices, got {f!r}")
        return tuple(names)

    def _group_names(self, feature_names=None) -> dict | None:
        """``feature_groups`` as ``{name: [column names]}``: positions become the columns of
        ``feature_names`` (in ``fit``; a placeholder until then, checked there)."""
        groups = self.feature_groups
        if groups is None or groups == "prefix":  # "prefix": a CLI run's, by its signals
            return groups
        if self.count_by not in COUNT_BY:
            raise JaxselError(
                f"count_by must be one of {', '.join(COUNT_BY)}, got {self.count_by!r}"
            )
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

    def fit(self, X, y, groups=None, sample_weight=None):
        """Train the agent on (X, y) and keep the selected subset. Returns self.
        ``sample_weight``: (n,) non-negative row weights for the reward's rows (the proxy's
        class statistics and held-out metrics), the judge's fits and scores, and the test
        split's metrics; a row of weight 0 counts as if it were not there."""
        from jaxsel.run import train_run

        self.run_spec()  # the parameters are checked before the data
        ds = self.make_dataset(X, y, groups, sample_weight)
        spec = self.run_spec(ds.feature_names)
        try:
            doc = train_run(ds, spec, out=None, progress=False)
        except JaxselError as exc:
            raise exc.renamed(_ESTIMATOR_NAMES) from None
        params = {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in self.get_params(deep=False).items()
        }
        params["judge"] = judge_label(self.judge)
        doc["config"]["estimator"] = {"class": type(self).__name__, "params": params}
        self.mask_document_ = doc
        self._set_from_document(self.mask_document_)
        return self

    def make_dataset(self, X, y, groups=None, sample_weight=None):
        """The ``Dataset`` that ``fit`` selects on: its held-out units as ``split`` says,
        labels coded 0..C−1 (``classes_``), the rows weighted by ``sample_weight``."""
        X, y = validate_data(self, X, y, dtype=np.float64, ensure_min_samples=2, y_numeric=False)
        task = self._task_of(y)
        if task == "regression":
            y_enc = np.asarray(y, np.float64)
        else:
            check_classification_targets(y)
            self.classes_, y_enc = np.unique(y, return_inverse=True)
            if len(self.classes_) < 2:
                raise JaxselError(f"need at least 2 classes, got {len(self.classes_)}")
        n = len(y_enc)
        split = self.split
        if split == "auto" and groups is None and self.block_rows is not None:
            split = "block"
        split = data.resolve_split(split, groups is not None)
        size = self.block_rows or max(1, min(50, n // 20))
        block = data.split_units(split, n, groups, size)
        names = tuple(
            str(c) for c in getattr(self, "feature_names_in_", [f"x{i}" for i in range(X.shape[1])])
        )
        ds = data.from_arrays(
            X,
            y_enc,
            block=block,
            feature_names=names,
            class_names=None if task == "regression" else [str(c) for c in self.classes_],
            test_size=self.test_size,
            seed=int(self.random_state),
            task=task,
            split=split,
        )
        if sample_weight is not None:
            ds = dataclasses.replace(ds, weight=_sample_weight(sample_weight, n))
        return data.validate(ds)

    def _task_of(self, y) -> str:
        """``task``, or for ``"auto"`` regression where scikit-learn's ``type_of_target`` calls
        ``y`` continuous, or where it is numeric with more than 20 distinct values (said in a
        warning, ``data.readers.infer_task``), else classification."""
        if self.task not in ("auto", "classification", "regression"):
            raise JaxselError(f"task must be auto, classification or regression, got {self.task!r}")
        if self.task == "auto" and type_of_target(y) == "continuous":
            return "regression"
        return infer_task(y, self.task, "y", hint="task='classification'")

    def _set_from_document(self, doc):
        self.support_ = np.asarray(doc["mask"], dtype=bool)
        if "front" in doc:
            self.front_ = doc["front"]
        if "stability" in doc:
            self.stability_ = doc["stability"]
        if "groups" in doc:
            self.selected_groups_ = list(doc["groups"]["selected"])
        self.feature_scores_ = np.array(
            [
                np.nan if doc["feature_scores"][n] is None else doc["feature_scores"][n]
                for n in doc["feature_names"]
            ]
        )
        self.n_features_in_ = len(doc["feature_names"])

    def _get_support_mask(self):
        check_is_fitted(self, "support_")
        return self.support_

    def to_json(self, path) -> None:
        """Write the mask JSON (same schema as ``python -m jaxsel.train``)."""
        check_is_fitted(self, "mask_document_")
        save_mask(path, self.mask_document_)

    @classmethod
    def from_json(cls, path) -> PPOSelector:
        """A fitted selector restored from a mask JSON. Every parameter comes back from a mask
        a ``PPOSelector`` wrote (``config.estimator``); from a CLI run's mask, those its
        resolved config records (training, PPO, reward, selection, judge, seed)."""
        doc = load_mask(path)
        sel = cls(**_params_from_config(doc["config"]))
        sel.mask_document_ = doc
        sel._set_from_document(doc)
        names = doc["feature_names"]
        if not all(n.startswith("x") and n[1:].isdigit() for n in names):
            sel.feature_names_in_ = np.asarray(names, dtype=object)
        return sel

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True
        tags.input_tags.allow_nan = False
        return tags


def _sample_weight(sample_weight, n: int) -> np.ndarray | None:
    """(n,) float64 weights, refused with one line unless finite, non-negative, one per row
    and not all zero; None where they are all equal (the unweighted run: scikit-learn's
    forest draws its bootstrap otherwise given weights, even equal ones)."""
    try:
        w = np.asarray(sample_weight, dtype=np.float64)
    except (TypeError, ValueError):
        raise JaxselError("sample_weight must be numbers, one per row") from None
    if w.shape != (n,):
        raise JaxselError(f"sample_weight must have one weight per row ({n}), got shape {w.shape}")
    if not np.isfinite(w).all() or (w < 0).any():
        raise JaxselError("sample_weight must be finite and non-negative")
    if not w.any():
        raise JaxselError("sample_weight is zero for every row")
    return None if (w == w[0]).all() else w


# A library parameter → this estimator's, for its one-line errors.
_ESTIMATOR_NAMES = {k: v for k, v in estimator_names().items() if k != v}

# A CLI run's resolved config, by section and key, for the parameters it records.
_CONFIG_KEYS = {
    "total_steps": ("train", "total_steps"),
    "num_envs": ("train", "num_envs"),
    "num_steps": ("train", "num_steps"),
    "hidden": ("train", "hidden"),
    "calibrate_every": ("train", "calibrate_every"),
    "patience": ("train", "patience"),
    "lr": ("ppo", "lr"),
    "clip": ("ppo", "clip_eps"),
    "ent_coef": ("ppo", "ent_coef"),
    "gamma": ("ppo", "gamma"),
    "count_penalty": ("reward", "count_penalty"),
    "corr_penalty": ("reward", "corr_penalty"),
    "regression_metric": ("reward_rows", "regression_metric"),
    "rf_trees": ("reward_rows", "rf_trees"),
    "teacher": ("reward_rows", "teacher"),
    "judge": ("reward_rows", "judge"),
    "random_state": ("reward_rows", "seed"),
} | {param: ("selection", field) for field, param in estimator_names().items()}


def _params_from_config(config: dict) -> dict:
    """``PPOSelector`` parameters from a mask document's ``config``."""
    own = config.get("estimator", {}).get("params")
    if own is not None:
        params = dict(own)
    else:
        params = {
            name: config[section][key]
            for name, (section, key) in _CONFIG_KEYS.items()
            if key in config.get(section, {})
        }
    if "hidden" in params:
        params["hidden"] = tuple(params["hidden"])
    if own is None and "count_penalty" in config.get("grid", {}):
        params["front_lambdas"] = tuple(config["grid"]["count_penalty"])
    for name in ("front_lambdas", "fixed_features"):
        if isinstance(params.get(name), list):
            params[name] = tuple(params[name])
    known = PPOSelector._get_param_names()
    return {k: v for k, v in params.items() if k in known}
