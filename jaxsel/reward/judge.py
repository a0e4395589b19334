"""The random-forest judge: RandomForest(``trees``) on a subset's columns of the judge's rows,
scored by one of three kinds of verdict (``KINDS``): ``"oob"``, the out-of-bag predictions of
one forest fitted on every judge row; ``"kfold"``, out-of-fold predictions of a forest per fold
(folds by blocks or groups, the trees divided among them, so a verdict still costs about one
forest); ``"holdout"``, a forest fitted on the fit rows, scored on the held-out rows. Verdicts
are cached by bitmask with their per-row predictions (``verdict_noise``: their standard
errors); a second forest (seed + 1) gives a second opinion; the first trees of the same forest,
cut short, screen subsets cheaply, and the best partial forests are grown on to a full verdict
instead of refit. ``EstimatorJudge`` gives the same verdicts by any scikit-learn classifier.
"""

from __future__ import annotations

import time

import numpy as np

from jaxsel import bitmask, distributed
from jaxsel.reward import verdict_store
from jaxsel.reward.judge_spec import make_estimator, seeded_clone
from jaxsel.reward.metrics import metric_names, task_metrics_np
from jaxsel.reward.verdict_noise import paired_standard_error, row_losses, standard_error

# Partial forests kept for a later full verdict (~1.4 MB each at 10 trees on the robot data).
KEEP_PARTIAL = 8
KINDS = ("oob", "kfold", "holdout")
# Fit rows from which a forest's trees are grown on every core (``n_jobs``): 100 trees on
# 300 rows took 0.150 s on one thread and 0.219 s on two, on 3,000 rows 0.615 s and 0.438 s.
PARALLEL_MIN_ROWS = 1000


def _key(mask) -> bytes:
    return bitmask.key_of(bitmask.pack_np(mask))


def _uncached(masks, cached) -> list[tuple[bytes, np.ndarray]]:
    """(key, mask) of each distinct subset of ``masks`` that ``cached(key)`` lacks, in order."""
    todo, seen = [], set()
    for m in masks:
        key = _key(m)
        if key not in seen and not cached(key):
            seen.add(key)
            todo.append((key, np.asarray(m, bool)))
    return todo


class ForestJudge:
    """Verdicts (the task's metrics, ``metric_names``) of the forest on (d,) bool subsets.
    Every cache holds metrics, not rewards, so that rewards of any weights (a front's count
    penalties) share one judge. ``task="regression"``: a RandomForestRegressor.

    ``kind`` (``KINDS``): for ``"oob"`` and ``"kfold"`` the fit and held-out rows are the same
    rows (every judge row), and ``folds`` gives each row's fold. ``clusters``: each held-out
    row's block, for the verdicts' standard errors (None: every row its own)."""

    def __init__(
        self,
        X_fit,
        y_fit,
        X_val,
        y_val,
        n_classes,
        trees,
        seed,
        majority,
        w_fit=None,
        w_val=None,
        task="classification",
        kind="holdout",
        folds=None,
        clusters=None,
        n_jobs=-1,
    ):
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
        if kind == "kfold" and folds is None:
            raise ValueError("a 'kfold' judge needs folds")
        self.kind, self.folds = kind, None if folds is None else np.asarray(folds)
        self.n_folds = 0 if folds is None else int(self.folds.max()) + 1
        self.clusters = np.arange(len(y_val)) if clusters is None else np.asarray(clusters)
        self.X_fit, self.y_fit, self.X_val, self.y_val = X_fit, y_fit, X_val, y_val
        self.w_fit, self.w_val = w_fit, w_val  # row weights (``sample_weight``); None: ones
        self.n_classes, self.trees, self.seed = n_classes, trees, seed
        self.n_jobs = n_jobs  # the forests' (scikit-learn's meaning); not in the verdict
        self.task, self.n_metrics = task, len(metric_names(task))
        # The empty subset's prediction: the fit rows' majority class, or their mean target.
        self.majority = majority
        self.cache: dict[bytes, np.ndarray] = {}  # packed subset → metrics (4,)
        # packed subset → the first forest's (n_val,) predictions, for standard errors
        self.predictions: dict[bytes, np.ndarray] = {}
        # The second opinion, asked only to confirm a selection step; recomputed, not
        # checkpointed (deterministic).
        self.second_cache: dict[bytes, np.ndarray] = {}
        self.screen_cache: dict[tuple[int, bytes], np.ndarray] = {}  # (trees, subset) → metrics
        # subset → (screen score, partial forest or None, its trees, the process holding it)
        self._partial: dict[bytes, tuple] = {}
        self._turn = 0  # the next process to fit a subset no process holds
        self.seconds = 0.0
        # Every tree the verdicts cost, and in how many fit calls: the counters the polish's
        # budget reads, the same whether a verdict was fitted or found in the store.
        self.trees_grown = 0
        self.forest_fits = 0
        self.fitted = 0  # forests fitted in this process (the store's verdicts are not)
        self.store_path = None  # ``use_store``: verdicts kept between runs
        self.stored: dict[tuple[int, int, bytes], np.ndarray] = {}
        self.stored_predictions: dict[bytes, np.ndarray] = {}

    def cached(self, mask) -> bool:
        return _key(mask) in self.cache

    def scored_masks(self, d: int) -> np.ndarray:
        """(S, d) bool: every subset judged so far, in judging order."""
        rows = [bitmask.unpack_np(np.frombuffer(k, np.uint32), d) for k in self.cache]
        return np.array(rows, dtype=bool).reshape(len(rows), d)

    def metrics(self, masks, second_forest: bool = False) -> np.ndarray:
        """(S, k) verdicts, cached; ``second_forest``: by the forest with seed + 1. Where the
        run spans processes the uncached ones are shared out (``distributed.spread_rows``) and
        every process gets every verdict."""
        cache = self.second_cache if second_forest else self.cache
        seed = self.seed + int(second_forest)
        forest = verdict_store.SECOND if second_forest else verdict_store.FIRST
        todo = _uncached(masks, cache.__contains__)
        if todo:
            owners = self._owners([k for k, _ in todo], seed)
            jobs = []
            for key, m in todo:  # the bookkeeping every process keeps alike
                trees, fits = self._verdict_cost(m, seed)
                self.trees_grown += trees
                self.forest_fits += fits
                partial = self._partial.pop(key, None) if seed == self.seed else None
                jobs.append((m, None if partial is None else partial[1]))
            rows, preds = self._stored_or_fitted(
                [(forest, self.trees, key) for key, _ in todo],
                jobs,
                owners,
                lambda job: self._fit_verdict(*job, seed),
            )
            for (key, _), row, pred in zip(todo, rows, preds, strict=True):
                cache[key] = row
                if not second_forest and np.isfinite(pred).all():
                    self.predictions[key] = self._as_labels(pred)
        return np.array([cache[_key(m)] for m in masks]).reshape(len(masks), self.n_metrics)

    def verdict(self, m, forest_seed: int) -> np.ndarray:
        """One uncached verdict by the forest with ``forest_seed``, on this process."""
        trees, fits = self._verdict_cost(m, forest_seed)
        self.trees_grown += trees
        self.forest_fits += fits
        partial = self._partial.pop(_key(m), None) if forest_seed == self.seed else None
        row = self._fit_verdict(m, None if partial is None else partial[1], forest_seed)
        return row[: self.n_metrics]

    # ------------------------------------------------------------------ noise

    def prediction(self, m) -> np.ndarray:
        """(n_val,) the first forest's predictions behind the verdict on ``m`` (judged first
        where it is not; refitted, deterministically, where only its metrics were kept: a
        checkpoint's verdicts). A refit is not charged to ``trees_grown``, so that a resumed
        run's polish spends its budget as the uninterrupted run's did."""
        m = np.asarray(m, bool)
        key = _key(m)
        if key not in self.cache:
            self.metrics(m[None])
        if key not in self.predictions:
            partial = self._partial.pop(key, None)
            row = self._fit_verdict(m, None if partial is None else partial[1], self.seed)
            self.predictions[key] = self._as_labels(row[self.n_metrics :])
        return self.predictions[key]

    def _as_labels(self, pred) -> np.ndarray:
        return pred if self.task == "regression" else np.asarray(pred).astype(np.int64)

    def _losses(self, m) -> np.ndarray:
        return row_losses(self.task, self.y_val, self.prediction(m), self.w_val)

    def standard_errors(self, masks) -> np.ndarray:
        """(S,) each verdict's standard error (its first metric's, clustered by block)."""
        return np.array([standard_error(self._losses(m), self.clusters, self.w_val) for m in masks])

    def paired_standard_errors(self, base, masks, balanced: bool = False) -> np.ndarray:
        """(S,) the standard error of each of ``masks``' verdict less ``base``'s (same rows);
        ``balanced``: of the balanced accuracy (every class's rows weigh alike)."""
        b = self._losses(base)
        w = self._balanced_weight() if balanced else self.w_val
        return np.array(
            [paired_standard_error(self._losses(m), b, self.clusters, w) for m in masks]
        )

    def _balanced_weight(self) -> np.ndarray:
        w = np.ones(len(self.y_val)) if self.w_val is None else np.asarray(self.w_val, float)
        if self.task == "regression":
            return w
        per_class = np.bincount(self.y_val, weights=w, minlength=self.n_classes)
        return w / np.maximum(per_class[self.y_val], 1e-300)

    def _verdict_cost(self, m, forest_seed: int) -> tuple[int, int]:
        """(trees grown, fits) of the verdict on ``m``: a kept partial forest is grown on."""
        if not m.any():
            return 0, 0
        partial = self._partial.get(_key(m)) if forest_seed == self.seed else None
        return self.trees - (partial[2] if partial else 0), 1

    def _fit_verdict(self, m, partial_forest, forest_seed: int) -> np.ndarray:
        """(k + n_val,) the verdict's metrics, then its per-row predictions."""
        if not m.any():
            return self._score(np.full(len(self.y_val), self.majority))
        rf = partial_forest if partial_forest is not None else self._forest(self.trees, forest_seed)
        return self._grow(rf, m, self.trees)

    def screen(self, masks, trees: int) -> np.ndarray:
        """(S, k) metrics by the forest's first ``trees`` trees: a cheap and noisier ranking for
        the full judge to decide among (robot data, the 113 flips and swaps of a 5-feature
        subset: Spearman with the full judge 0.87 at 10 of 100 trees, 0.94 at 20, at 0.15× and
        0.24× of its time; the calibrated proxy: 0.68). Cached; the best ``KEEP_PARTIAL``
        forests are kept (by the process that grew them) and grown by a later full verdict."""
        if trees >= self.trees:
            return self.metrics(masks)
        todo = _uncached(masks, lambda key: (trees, key) in self.screen_cache)
        if todo:
            owners = self._owners([k for k, _ in todo], None)
            grown: dict[bytes, object] = {}

            def partial_forest(m):
                if not m.any():
                    return self._fit_verdict(m, None, self.seed)
                rf = self._forest(trees, self.seed)
                grown[_key(m)] = rf
                return self._grow(rf, m, trees)

            rows, _ = self._stored_or_fitted(
                [(verdict_store.SCREEN, trees, key) for key, _ in todo],
                [m for _, m in todo],
                owners,
                partial_forest,
            )
            for (key, m), row, owner in zip(todo, rows, owners, strict=True):
                self.screen_cache[trees, key] = row
                if m.any():
                    self.trees_grown += trees
                    self.forest_fits += 1
                    self._keep_partial(key, float(row.mean()), grown.pop(key, None), trees, owner)
        return np.array([self.screen_cache[trees, _key(m)] for m in masks]).reshape(
            len(masks), self.n_metrics
        )

    def _stored_or_fitted(self, store_keys, jobs, owners, fit) -> tuple[np.ndarray, np.ndarray]:
        """(len(jobs), k) verdicts and (len(jobs), n_val) their predictions (NaN where the
        store kept none): from the store where it has them, else ``fit(job)`` (shared out over
        the processes, ``distributed.spread_rows``; the store is single-process)."""
        k, n = self.n_metrics, len(self.y_val)
        out = np.full((len(jobs), k + n), np.nan)
        for i, key in enumerate(store_keys):
            if key in self.stored:
                out[i, :k] = self.stored[key]
                if key[0] == verdict_store.FIRST and key[2] in self.stored_predictions:
                    out[i, k:] = self.stored_predictions[key[2]]
        need = [i for i, key in enumerate(store_keys) if key not in self.stored]
        if need:
            out[need] = distributed.spread_rows(
                [jobs[i] for i in need], [owners[i] for i in need], self._timed(fit), k + n
            )
        return out[:, :k], out[:, k:]

    def use_store(self, folder) -> None:
        """Keep verdicts between runs in ``folder`` (``verdict_store``): load what an earlier
        run on these rows with this forest left there; ``save_store`` adds this run's."""
        arrays = (self.X_fit, self.y_fit, self.X_val, self.y_val, self.w_fit, self.w_val)
        settings = {
            "judge": type(self).__name__,
            "verdict": self.kind,
            "folds": None if self.folds is None else self.folds.tolist(),
            "trees": self.trees,
            "seed": self.seed,
            "task": self.task,
            "n_classes": self.n_classes,
            "majority": float(self.majority),
        }
        self.store_path = folder / f"{verdict_store.judge_key(arrays, settings)}.npz"
        self.stored = verdict_store.load(self.store_path)
        self.stored_predictions = verdict_store.load_predictions(self.store_path)

    def save_store(self) -> None:
        """Write the store's verdicts with every verdict of this run (see ``use_store``)."""
        if self.store_path is None:
            return
        every = dict(self.stored)
        every.update({(verdict_store.FIRST, self.trees, k): v for k, v in self.cache.items()})
        every.update(
            {(verdict_store.SECOND, self.trees, k): v for k, v in self.second_cache.items()}
        )
        every.update({(verdict_store.SCREEN, t, k): v for (t, k), v in self.screen_cache.items()})
        predictions = self.stored_predictions | self.predictions
        if len(every) > len(self.stored) or len(predictions) > len(self.stored_predictions):
            verdict_store.save(self.store_path, every, predictions)
            self.stored, self.stored_predictions = every, predictions

    def _owners(self, keys, forest_seed) -> list[int]:
        """The process that fits each of ``keys``: the one holding its partial forest (for a
        full verdict), else the processes in turn (the same on every process: every process
        makes the same calls)."""
        n = distributed.process_count()
        owners = []
        for key in keys:
            partial = self._partial.get(key) if forest_seed == self.seed else None
            if partial is not None:
                owners.append(partial[3])
            else:  # the turn carries over calls, so that the polish's single fits alternate
                owners.append(self._turn % n)
                self._turn += 1
        return owners

    def _timed(self, fn):
        def timed(item):
            t0 = time.perf_counter()
            try:
                return fn(item)
            finally:
                self.seconds += time.perf_counter() - t0

        return timed

    def _forest(self, trees: int, forest_seed: int):
        """The unfitted forest of a verdict (a list of one per fold for ``"kfold"``), warm
        started, so that a screen's trees are reused by the full verdict."""
        n_jobs = self._fit_jobs()
        if self.kind == "kfold":
            return [
                make_estimator(
                    task=self.task,
                    trees=self._fold_trees(trees),
                    seed=forest_seed,
                    n_jobs=n_jobs,
                    warm_start=True,
                )
                for _ in range(self.n_folds)
            ]
        return make_estimator(
            task=self.task, trees=trees, seed=forest_seed, n_jobs=n_jobs, warm_start=True
        )

    def _fit_jobs(self):
        """The forests' ``n_jobs``: one thread below ``PARALLEL_MIN_ROWS`` fit rows, where
        joblib's start-up and polling cost more than a second core saves (a forest's trees and
        verdict are the same on any number of threads)."""
        rows = len(self.y_fit)
        return 1 if rows < PARALLEL_MIN_ROWS else self.n_jobs

    def _fold_trees(self, trees: int) -> int:
        """A fold's share of ``trees``: the folds together grow about one forest."""
        return max(1, -(-trees // self.n_folds))

    def _score(self, pred) -> np.ndarray:
        """(k + n_val,) the metrics of (n_val,) predictions, then the predictions."""
        pred = np.asarray(pred)
        metrics = task_metrics_np(self.task, self.y_val, pred, self.n_classes, self.w_val)
        return np.concatenate([metrics, pred.astype(np.float64)])

    def _grow(self, rf, m, trees: int) -> np.ndarray:
        """Grow ``rf`` to ``trees`` trees; the verdict (``_score``) of its predictions."""
        self.fitted += 1
        X, y, w = self.X_val[:, m], self.y_val, self.w_val
        if self.kind == "holdout":
            rf.set_params(n_estimators=trees)
            rf.fit(self.X_fit[:, m], self.y_fit, sample_weight=self.w_fit)
            return self._score(rf.predict(X))
        if self.kind == "oob":
            rf.set_params(n_estimators=trees)
            rf.fit(X, y, sample_weight=w)
            return self._score(self._out_of_bag(rf, X))
        pred = np.zeros(len(y), np.float64 if self.task == "regression" else np.int64)
        for f, forest in enumerate(rf):
            held = self.folds == f
            forest.set_params(n_estimators=self._fold_trees(trees))
            forest.fit(X[~held], y[~held], sample_weight=None if w is None else w[~held])
            pred[held] = forest.predict(X[held])
        return self._score(pred)

    def _out_of_bag(self, rf, X) -> np.ndarray:
        """Each row's out-of-bag prediction: the mean over the trees whose bootstrap left it
        out (``estimators_samples_``), as scikit-learn's ``oob_decision_function_`` and
        ``oob_prediction_`` are summed; a row every tree drew (a screen's few trees) predicts
        the majority, and no warning is raised for it."""
        n = len(X)
        regression = self.task == "regression"
        total = np.zeros(n if regression else (n, len(rf.classes_)))
        count = np.zeros(n, np.int64)
        for tree, drawn in zip(rf.estimators_, rf.estimators_samples_, strict=True):
            out = np.flatnonzero(np.bincount(drawn, minlength=n) == 0)
            if not len(out):  # a tree whose bootstrap drew every row (a handful of rows)
                continue
            total[out] += tree.predict(X[out]) if regression else tree.predict_proba(X[out])
            count[out] += 1
        seen = count > 0
        if regression:
            return np.where(seen, total / np.maximum(count, 1), self.majority)
        pred = rf.classes_[np.argmax(total, axis=1)]
        return np.where(seen, pred, self.majority)

    def _keep_partial(self, key: bytes, screen: float, rf, trees: int, holder: int) -> None:
        """Every process keeps the same table (screen score, trees, holder); only the holder
        has the forest itself (``rf``; None elsewhere)."""
        self._partial[key] = (screen, rf, trees, holder)
        if len(self._partial) > KEEP_PARTIAL:
            worst = min(self._partial, key=lambda k: self._partial[k][0])
            del self._partial[worst]


class EstimatorJudge(ForestJudge):
    """The same verdicts and caches by any scikit-learn classifier (``--judge``), a clone
    fitted per subset, its ``random_state`` parameters (nested ones too) set to the verdict's
    seed, so that the second opinion is a second fit where the judge is random. It has no
    cheap screen: a screened move is a full fit, cached as the verdict, and the polish's
    budget counts it as one."""

    def __init__(self, estimator, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.estimator = estimator

    def _verdict_cost(self, m, forest_seed: int) -> tuple[int, int]:
        return (self.trees, 1) if m.any() else (0, 0)  # one full fit in the polish's unit

    def _fit_verdict(self, m, partial_forest, forest_seed: int) -> np.ndarray:
        if not m.any():
            return super()._fit_verdict(m, None, forest_seed)
        if self.kind == "holdout":
            est = seeded_clone(self.estimator, forest_seed)
            weight = {} if self.w_fit is None else {"sample_weight": self.w_fit}
            est.fit(self.X_fit[:, m], self.y_fit, **weight)
            return self._score(est.predict(self.X_val[:, m]))
        X, y, w = self.X_val[:, m], self.y_val, self.w_val
        pred = np.zeros(len(y), np.float64 if self.task == "regression" else np.int64)
        for f in range(self.n_folds):
            held = self.folds == f
            est = seeded_clone(self.estimator, forest_seed)
            weight = {} if w is None else {"sample_weight": w[~held]}
            est.fit(X[~held], y[~held], **weight)
            pred[held] = est.predict(X[held])
        return self._score(pred)

    def screen(self, masks, trees: int) -> np.ndarray:
        return self.metrics(masks)


def make_judge(estimator, *args, **kwargs) -> ForestJudge:
    """The forest judge, or where ``estimator`` is given an ``EstimatorJudge`` of it."""
    if estimator is None:
        return ForestJudge(*args, **kwargs)
    return EstimatorJudge(estimator, *args, **kwargs)
