"""The random-forest judge: RandomForest(``trees``) fitted on the reward's fit rows with a
subset's columns, scored on its held-out rows. Verdicts are cached by bitmask; a second forest
(seed + 1) gives a second opinion; the first trees of the same forest, cut short, screen
subsets cheaply, and the best partial forests are grown on to a full verdict instead of refit.
``EstimatorJudge`` gives the same verdicts by any scikit-learn classifier.
"""

from __future__ import annotations

import time

import numpy as np
from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor

from jaxsel import bitmask
from jaxsel.reward.judge_spec import seeded_clone
from jaxsel.reward.metrics import metric_names, task_metrics_np

# Partial forests kept for a later full verdict (~1.4 MB each at 10 trees on the robot data).
KEEP_PARTIAL = 8


def _key(mask) -> bytes:
    return bitmask.key_of(bitmask.pack_np(mask))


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
        self._partial: dict[bytes, tuple[float, RandomForestClassifier]] = {}
        self.seconds = 0.0
        self.trees_grown = 0  # every tree fitted, and in how many fit calls: the cost counters
        self.forest_fits = 0

    def cached(self, mask) -> bool:
        return _key(mask) in self.cache

    def scored_masks(self, d: int) -> np.ndarray:
        """(S, d) bool: every subset judged so far, in judging order."""
        rows = [bitmask.unpack_np(np.frombuffer(k, np.uint32), d) for k in self.cache]
        return np.array(rows, dtype=bool).reshape(len(rows), d)

    def metrics(self, masks, second_forest: bool = False) -> np.ndarray:
        """(S, k) verdicts, cached; ``second_forest``: by the forest with seed + 1."""
        cache = self.second_cache if second_forest else self.cache
        out = np.empty((len(masks), self.n_metrics))
        for i, m in enumerate(masks):
            key = _key(m)
            if key not in cache:
                t0 = time.perf_counter()
                cache[key] = self.verdict(m, self.seed + int(second_forest))
                self.seconds += time.perf_counter() - t0
            out[i] = cache[key]
        return out

    def verdict(self, m, forest_seed: int) -> np.ndarray:
        """One uncached verdict by the forest with ``forest_seed``."""
        if not m.any():
            pred = np.full(len(self.y_val), self.majority)
            return self._score(pred)
        partial = self._partial.pop(_key(m), None) if forest_seed == self.seed else None
        rf = partial[1] if partial else self._forest(self.trees, forest_seed)
        return self._grow(rf, m, self.trees)

    def screen(self, masks, trees: int) -> np.ndarray:
        """(S, k) metrics by the forest's first ``trees`` trees: a cheap and noisier ranking for
        the full judge to decide among (robot data, the 113 flips and swaps of a 5-feature
        subset: Spearman with the full judge 0.87 at 10 of 100 trees, 0.94 at 20, at 0.15× and
        0.24× of its time; the calibrated proxy: 0.68). Cached; the best ``KEEP_PARTIAL``
        forests are kept and grown by a later full verdict."""
        if trees >= self.trees:
            return self.metrics(masks)
        out = np.empty((len(masks), self.n_metrics))
        for i, m in enumerate(masks):
            key = _key(m)
            if (trees, key) not in self.screen_cache:
                t0 = time.perf_counter()
                rf = self._forest(trees, self.seed) if m.any() else None
                metrics = self._grow(rf, m, trees) if rf is not None else self.verdict(m, self.seed)
                self.seconds += time.perf_counter() - t0
                self.screen_cache[trees, key] = metrics
                if rf is not None:
                    self._keep_partial(key, float(metrics.mean()), rf)
            out[i] = self.screen_cache[trees, key]
        return out

    def _forest(self, trees: int, forest_seed: int):
        # warm_start: a forest grown to more trees later equals one fitted with them at once
        # (sklearn draws the tree seeds in the same order), so a screen's trees are reused.
        cls = RandomForestRegressor if self.task == "regression" else RandomForestClassifier
        return cls(n_estimators=trees, random_state=forest_seed, n_jobs=-1, warm_start=True)

    def _score(self, pred) -> np.ndarray:
        return task_metrics_np(self.task, self.y_val, pred, self.n_classes, self.w_val)

    def _grow(self, rf, m, trees: int) -> np.ndarray:
        """Grow ``rf`` to ``trees`` trees on the fit rows; its held-out metrics."""
        done = len(getattr(rf, "estimators_", ()))
        rf.set_params(n_estimators=trees)
        rf.fit(self.X_fit[:, m], self.y_fit, sample_weight=self.w_fit)
        self.trees_grown += trees - done
        self.forest_fits += 1
        return self._score(rf.predict(self.X_val[:, m]))

    def _keep_partial(self, key: bytes, screen: float, rf) -> None:
        self._partial[key] = (screen, rf)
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

    def verdict(self, m, forest_seed: int) -> np.ndarray:
        if not m.any():
            return super().verdict(m, forest_seed)
        est = seeded_clone(self.estimator, forest_seed)
        weight = {} if self.w_fit is None else {"sample_weight": self.w_fit}
        est.fit(self.X_fit[:, m], self.y_fit, **weight)
        self.trees_grown += self.trees  # one full fit in the polish's unit
        self.forest_fits += 1
        return self._score(est.predict(self.X_val[:, m]))

    def screen(self, masks, trees: int) -> np.ndarray:
        return self.metrics(masks)


def make_judge(estimator, *args, **kwargs) -> ForestJudge:
    """The forest judge, or where ``estimator`` is given an ``EstimatorJudge`` of it."""
    if estimator is None:
        return ForestJudge(*args, **kwargs)
    return EstimatorJudge(estimator, *args, **kwargs)
