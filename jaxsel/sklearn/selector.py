"""The scikit-learn estimator ``PPOSelector``: its parameters, the dataset it builds from
(X, y, groups, sample_weight), its fitted attributes and its mask JSON."""

from __future__ import annotations

import dataclasses

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.feature_selection import SelectorMixin
from sklearn.utils.multiclass import check_classification_targets, type_of_target
from sklearn.utils.validation import check_is_fitted, validate_data

from jaxsel import data
from jaxsel.data.readers import infer_task
from jaxsel.errors import JaxselError
from jaxsel.io.export import load_mask, save_mask
from jaxsel.reward.judge_spec import judge_label
from jaxsel.run.options import estimator_default as D
from jaxsel.sklearn.constraints import PARAMETER_CONSTRAINTS
from jaxsel.sklearn.params import (
    DEPRECATED,
    ESTIMATOR_NAMES,
    params_from_config,
    resolved_options,
    run_spec_of,
    seed_of,
)


class PPOSelector(SelectorMixin, BaseEstimator):
    """Select features with a PPO agent over the bitmask environment.

    ``split``: what the held-out splits (the test split and the reward's inner one) keep
    whole: ``"stratified"`` single rows, stratified by class (a table of independent rows);
    ``"group"`` the ``groups`` passed to ``fit`` (runs, recordings, subjects); ``"block"``
    consecutive blocks of ``block_rows`` rows in the order given (a time series). ``"auto"``:
    group where ``groups`` are given, block where ``block_rows`` is, else stratified.
    ``rf_trees`` sizes the random-forest judge (calibration, verification, held-out scores);
    ``estimator``, an unfitted scikit-learn classifier (or ``"module:Class"``), replaces it
    with clones of that one. ``n_jobs``: the forests' parallel jobs, in scikit-learn's
    meaning (None: one, unless a joblib context says otherwise; -1: every core).
    ``teacher="masked_net"`` fits the calibration map to a masked-input network's scores of
    many visited subsets instead of the judge's of a few (``RewardConfig.teacher``);
    ``teacher="auto"`` keeps the network only where it wins a trial against the proxy
    (``search.teacher_trial``: a parity of three columns), and otherwise goes on as "rf".
    A column with no variance on the rows it is fitted on is left out with a warning
    (``constant_columns="drop"``, listed in ``mask_document_["dropped"]``) or refused
    (``"error"``). ``screen``: on a table of 200 columns or more (``"auto"``; ``"shadow"``
    always, ``"off"`` never) the columns whose forest importance does not beat permuted
    copies' are left out before the search (``mask_document_["dropped"]``).
    ``n_features_to_select``: ``"auto"``, the size the evidence supports: the smallest size of
    the size curve (``mask_document_["size_curve"]``: the best subset at each size re-scored by
    verdicts no search step chose on) within min(``size_tolerance`` paired standard errors,
    ``max_loss``) of the best size's score; an integer, exactly that many; a
    fraction in (0, 1), that share of X's columns (at least one). The size selected is
    ``n_features_to_select_``. ``front=True``: agents for a grid of
    count penalties (``front_lambdas``, default multiples 0…16 of ``count_penalty``) trained
    as one program; ``front_`` lists a subset per penalty (k, names, RF-verified and test
    macro-F1) and the support stays ``count_penalty``'s, the only point polished unless
    ``front_polish_fits`` gives the others a budget too. ``keep_features`` (column names, or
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
    ``random_state``: an int, None or a ``RandomState`` (an int is drawn from it at ``fit``,
    recorded in ``mask_document_["config"]["estimator"]["params"]``). ``cache_dir``: a folder
    where compiled programs and the judge's verdicts are kept for later fits (``caches``);
    None, the default, writes nothing. ``verbose``: 0 quiet, as scikit-learn's estimators
    are; 1 each stage's line on stderr (compile seconds); 2 the training and selection bars
    too, as the CLI shows them. ``k``, ``judge`` and ``fixed_features`` are the former names of
    ``n_features_to_select``, ``estimator`` and ``keep_features`` (a ``FutureWarning``).
    """

    # Each default is its option's (``jaxsel.options``; the CLI's where they do not differ).
    def __init__(
        self,
        total_steps: int = D("total_steps"),
        num_envs: int = D("num_envs"),
        num_steps: int = D("num_steps"),
        hidden: tuple = D("hidden"),
        lr: float = D("lr"),
        clip: float = D("clip"),
        ent_coef: float = D("ent_coef"),
        gamma: float = D("gamma"),
        count_penalty: float = D("count_penalty"),
        corr_penalty: float = D("corr_penalty"),
        calibrate_every: int = D("calibrate_every"),
        patience: int = D("patience"),
        test_size: float = 0.3,
        split: str = "auto",
        block_rows: int | None = None,
        selection_starts: int = D("selection_starts"),
        verify_top: int = D("verify_top"),
        polish_fits: int = D("polish_fits"),
        rf_trees: int = D("rf_trees"),
        teacher: str = D("teacher"),
        estimator=D("estimator"),
        constant_columns: str = D("constant_columns"),
        screen: str = D("screen"),
        n_features_to_select=D("n_features_to_select"),
        size_tolerance: float = D("size_tolerance"),
        max_loss: float = D("max_loss"),
        front: bool = False,
        front_lambdas: tuple | None = None,
        front_polish_fits: int = D("front_polish_fits"),
        keep_features: tuple | None = D("keep_features"),
        stability: int = D("stability"),
        feature_groups=D("feature_groups"),
        count_by: str = D("count_by"),
        task: str = "auto",
        regression_metric: str = D("regression_metric"),
        n_jobs: int | None = D("n_jobs"),
        random_state=D("random_state"),
        cache_dir=None,
        verbose: int = 0,
        k: int | None = None,
        judge=None,
        fixed_features: tuple | None = None,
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
        self.estimator = estimator
        self.constant_columns = constant_columns
        self.screen = screen
        self.n_features_to_select = n_features_to_select
        self.size_tolerance = size_tolerance
        self.max_loss = max_loss
        self.front = front
        self.front_lambdas = front_lambdas
        self.front_polish_fits = front_polish_fits
        self.keep_features = keep_features
        self.stability = stability
        self.feature_groups = feature_groups
        self.count_by = count_by
        self.task = task
        self.regression_metric = regression_metric
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.cache_dir = cache_dir
        self.verbose = verbose
        self.k = k
        self.judge = judge
        self.fixed_features = fixed_features

    _parameter_constraints: dict = PARAMETER_CONSTRAINTS

    def run_spec(self, feature_names=None, n_features=None, seed=None):
        """The ``RunSpec`` that ``fit`` trains with (``feature_names``: the columns of X, for
        ``keep_features`` and ``feature_groups`` given by position; ``n_features``: X's
        columns, for a fractional ``n_features_to_select``; ``seed``: the one ``fit`` drew
        from ``random_state``). A refusal names this estimator's parameter."""
        self._validate_params()
        options = resolved_options(self, n_features)
        if seed is None:
            seed = seed_of(self.random_state, draw=False)
        try:
            return run_spec_of(self, options, seed, feature_names).validate()
        except JaxselError as exc:
            raise exc.renamed(ESTIMATOR_NAMES) from None

    def fit(self, X, y, groups=None, sample_weight=None):
        """Train the agent on (X, y) and keep the selected subset. Returns self.
        ``sample_weight``: (n,) non-negative row weights for the reward's rows (the proxy's
        class statistics and held-out metrics), the judge's fits and scores, and the test
        split's metrics; a row of weight 0 counts as if it were not there."""
        from jaxsel.run import train_run

        self.run_spec()  # the parameters are checked before the data
        resolved_options(self, warn=True)
        seed = seed_of(self.random_state)
        ds = self.make_dataset(X, y, groups, sample_weight, seed=seed)
        spec = self.run_spec(ds.feature_names, ds.n_features, seed)
        try:
            doc = train_run(
                ds, spec, out=None, progress=int(self.verbose), cache_dir=self.cache_dir
            )
        except JaxselError as exc:
            raise exc.renamed(ESTIMATOR_NAMES) from None
        params = {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in self.get_params(deep=False).items()
        }
        options = resolved_options(self, ds.n_features)
        params |= {
            "estimator": judge_label(options["estimator"]),
            "random_state": seed,
            "cache_dir": None if self.cache_dir is None else str(self.cache_dir),
            "keep_features": list(options["keep_features"] or ()) or None,
            "n_features_to_select": self.n_features_to_select
            if options["k"] is None
            else options["k"],
        }
        for old in DEPRECATED:
            params.pop(old, None)
        doc["config"]["estimator"] = {"class": type(self).__name__, "params": params}
        self.mask_document_ = doc
        self._set_from_document(self.mask_document_)
        return self

    def make_dataset(self, X, y, groups=None, sample_weight=None, seed=None):
        """The ``Dataset`` that ``fit`` selects on: its held-out units as ``split`` says,
        labels coded 0..C−1 (``classes_``), the rows weighted by ``sample_weight``, the test
        split drawn with ``seed`` (default: ``random_state``'s)."""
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
            seed=seed_of(self.random_state, draw=False) if seed is None else seed,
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
        self.n_features_to_select_ = int(self.support_.sum())
        if "summary" in doc:
            self.summary_ = doc["summary"]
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
        sel = cls(**params_from_config(doc["config"], cls._get_param_names()))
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
