"""The random-forest judge: RandomForest(``trees``) fitted on the reward's fit rows with a
subset's columns, scored on its held-out rows. Verdicts are cached by bitmask; a second forest
(seed + 1) gives a second opinion; the first trees of the same forest, cut short, screen
subsets cheaply, and the best partial forests are grown on to a full verdict instead of refit.
``EstimatorJudge`` gives the same verdicts by any scikit-learn classifier.
"""

from __future__ import annotations

import time

import numpy as np

from jaxsel import bitmask, distributed
from jaxsel.reward import verdict_store
from jaxsel.reward.judge_spec import make_estimator, seeded_clone
from jaxsel.reward.metrics import metric_names, task_metrics_np

# Partial forests kept for a later full verdict (~1.4 MB each at 10 trees on the robot data).
KEEP_PARTIAL = 8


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
    penalties) share one judge. ``task="regression"``: a RandomForestRegressor."""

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
    ):
        self.X_fit, self.y_fit, self.X_val, self.y_val = X_fit, y_fit, X_val, y_val
        self.w_fit, self.w_val = w_fit, w_val  # row weights (``sample_weight``); None: ones
        self.n_classes, self.trees, self.seed = n_classes, trees, seed
        self.task, self.n_metrics = task, len(metric_names(task))
        # The empty subset's prediction: the fit rows' majority class, or their mean target.
        self.majority = majority
        self.cache: dict[bytes, np.ndarray] = {}  # packed subset → metrics (4,)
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
            rows = self._stored_or_fitted(
                [(forest, self.trees, key) for key, _ in todo],
                jobs,
                owners,
                lambda job: self._fit_verdict(*job, seed),
            )
            for (key, _), row in zip(todo, rows, strict=True):
                cache[key] = row
        return np.array([cache[_key(m)] for m in masks]).reshape(len(masks), self.n_metrics)

    def verdict(self, m, forest_seed: int) -> np.ndarray:
        """One uncached verdict by the forest with ``forest_seed``, on this process."""
        trees, fits = self._verdict_cost(m, forest_seed)
        self.trees_grown += trees
        self.forest_fits += fits
        partial = self._partial.pop(_key(m), None) if forest_seed == self.seed else None
        return self._fit_verdict(m, None if partial is None else partial[1], forest_seed)

    def _verdict_cost(self, m, forest_seed: int) -> tuple[int, int]:
        """(trees grown, fits) of the verdict on ``m``: a kept partial forest is grown on."""
        if not m.any():
            return 0, 0
        partial = self._partial.get(_key(m)) if forest_seed == self.seed else None
        return self.trees - (partial[2] if partial else 0), 1

    def _fit_verdict(self, m, partial_forest, forest_seed: int) -> np.ndarray:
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

            rows = self._stored_or_fitted(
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

    def _stored_or_fitted(self, store_keys, jobs, owners, fit) -> np.ndarray:
        """(len(jobs), k) verdicts: from the store where it has them, else ``fit(job)`` (shared
        out over the processes, ``distributed.spread_rows``; the store is single-process)."""
        rows = np.array([self.stored.get(k, np.full(self.n_metrics, np.nan)) for k in store_keys])
        rows = rows.reshape(len(jobs), self.n_metrics)
        need = [i for i, k in enumerate(store_keys) if k not in self.stored]
        if need:
            rows[need] = distributed.spread_rows(
                [jobs[i] for i in need], [owners[i] for i in need], self._timed(fit), self.n_metrics
            )
        return rows

    def use_store(self, folder) -> None:
        """Keep verdicts between runs in ``folder`` (``verdict_store``): load what an earlier
        run on these rows with this forest left there; ``save_store`` adds this run's."""
        arrays = (self.X_fit, self.y_fit, self.X_val, self.y_val, self.w_fit, self.w_val)
        settings = {
            "judge": type(self).__name__,
            "trees": self.trees,
            "seed": self.seed,
            "task": self.task,
            "n_classes": self.n_classes,
            "majority": float(self.majority),
        }
        self.store_path = folder / f"{verdict_store.judge_key(arrays, settings)}.npz"
        self.stored = verdict_store.load(self.store_path)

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
        if len(every) > len(self.stored):
            verdict_store.save(self.store_path, every)
            self.stored = every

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
        # Warm-started, so that a screen's trees are reused by the full verdict.
        return make_estimator(task=self.task, trees=trees, seed=forest_seed, warm_start=True)

    def _score(self, pred) -> np.ndarray:
        return task_metrics_np(self.task, self.y_val, pred, self.n_classes, self.w_val)

    def _grow(self, rf, m, trees: int) -> np.ndarray:
        """Grow ``rf`` to ``trees`` trees on the fit rows; its held-out metrics."""
        rf.set_params(n_estimators=trees)
        rf.fit(self.X_fit[:, m], self.y_fit, sample_weight=self.w_fit)
        self.fitted += 1
        return self._score(rf.predict(self.X_val[:, m]))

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
        est = seeded_clone(self.estimator, forest_seed)
        weight = {} if self.w_fit is None else {"sample_weight": self.w_fit}
        est.fit(self.X_fit[:, m], self.y_fit, **weight)
        return self._score(est.predict(self.X_val[:, m]))

    def screen(self, masks, trees: int) -> np.ndarray:
        return self.metrics(masks)


def make_judge(estimator, *args, **kwargs) -> ForestJudge:
    """The forest judge, or where ``estimator`` is given an ``EstimatorJudge`` of it."""
    if estimator is None:
        return ForestJudge(*args, **kwargs)
    return EstimatorJudge(estimator, *args, **kwargs)
