"""``Reward``, the host side of the reward: the reward's rows (an inner block split of the
training side), the fitted proxy's params with the current calibration map, the RF judge, and
the refit of the map on judged subsets."""

from __future__ import annotations

import copy
import dataclasses
import time

import jax.numpy as jnp
import numpy as np

from jaxsel import bitmask, distributed
from jaxsel.data import Dataset
from jaxsel.errors import JaxselError
from jaxsel.reward import calibration_fit, compact, fresh_judge, verdict_store
from jaxsel.reward.calibration import Calibration
from jaxsel.reward.checks import check_task, check_weighted, teacher_mode
from jaxsel.reward.composite import RewardParams, compose, correlation_term, evaluate_jit
from jaxsel.reward.config import RewardConfig
from jaxsel.reward.judge import ForestJudge, make_judge
from jaxsel.reward.judge_rows import verdict_folds, verdict_kind, verdict_rows
from jaxsel.reward.masked_net import MaskedNetConfig, fit_masked_net, score_masks
from jaxsel.reward.metrics import agreement
from jaxsel.reward.proxy_fit import fit_proxy, fit_regression_proxy
from jaxsel.reward.rows import reward_rows
from jaxsel.reward.weights import SCALAR_WEIGHTS, RewardWeights

# Host calls' batch. Power-of-two buckets compiled a program per size (~2 s each on the robot
# data) and rounded differently in the last bit (9 of 1,280 random subsets between 64 and
# 512); one size costs 1.4x per subset on a 512-subset call (2.7 ms per 64).
PROXY_CHUNK = 64
# Wide data's block path (``compact``) gains nothing per mask from a larger batch, so a small
# chunk wastes little on padding: 8 masks per call, and per neighbour call (d rewards each).
BLOCK_CHUNK = NEIGHBOUR_CHUNK = 8


def check_masks(masks, d):
    masks = np.asarray(masks)
    if masks.ndim == 1:
        masks = masks[None]
    if masks.ndim != 2 or masks.shape[1] != d:
        raise JaxselError(f"masks must have {d} entries (one per feature), got shape {masks.shape}")
    return masks.astype(bool)


def _cache_json(cache: dict) -> list:
    return [[k.hex(), [float(x) for x in v]] for k, v in cache.items()]


def _cache_load(rows: list) -> dict:
    return {bytes.fromhex(k): np.asarray(v, dtype=np.float64) for k, v in rows}


class Reward:
    """Host-side owner of the reward: rows, the proxy's params, the RF judge and its cache."""

    def __init__(
        self,
        dataset: Dataset,
        weights: RewardWeights | None = None,
        config: RewardConfig | None = None,
        forced=None,
        count_weights=None,
    ):
        """``forced``: (d,) bool, features every searched subset holds (``--keep-features``):
        the host searches never drop them (``neighbour_rewards``, the polish's moves).
        ``count_weights``: (d,) each feature's share of the size the count penalty counts
        (``FeatureGroups.count_weights``); None: each counts 1."""
        ds = dataset
        check_task(ds.task, config or RewardConfig())
        self.config = dataclasses.replace(config or RewardConfig(), task=ds.task).validate()
        cfg = self.config
        self.task = ds.task
        if ds.n_features == 0:
            raise JaxselError("the dataset has no features (d = 0)")
        if not np.isfinite(ds.X).all():
            raise JaxselError("the feature table holds NaN or inf values")
        if len(np.unique(ds.y)) < 2:
            raise JaxselError("the labels have only one class; a reward needs at least 2")
        self.dataset = ds
        self.n_features = ds.n_features
        self.forced = np.zeros(ds.n_features, bool) if forced is None else np.asarray(forced, bool)
        if self.forced.shape != (ds.n_features,):
            raise JaxselError(f"forced must be a ({ds.n_features},) mask, got {self.forced.shape}")
        self.n_classes = C = ds.n_classes
        self._take_rows(ds, cfg)
        self.weights = (weights or RewardWeights.default()).for_task(ds.task, cfg.regression_metric)
        if ds.is_regression:
            proxy = fit_regression_proxy(
                self.X_fit, self.y_fit, self.X_val, self.y_val, cfg, self.w_fit, self.w_val
            )
        else:
            proxy = fit_proxy(
                self.X_fit, self.y_fit, self.X_val, self.y_val, C, cfg, self.w_fit, self.w_val
            )
        self.params = RewardParams(
            weights=self.weights,
            proxy=proxy,
            calibration=Calibration.identity(self.n_features, cfg.calibration_capacity),
            soft_map=cfg.soft_map,
            count_weights=None
            if count_weights is None
            else jnp.asarray(count_weights, jnp.float32),
        )
        self.judge = self._make_judge(cfg)
        self._crossed_judge = None  # ``rf_reward_crossed``'s, built on first use
        # The masked network (``masked_network``), trained where first asked for, the map's
        # target once adopted: at once for "masked_net", for "auto" where its trial wins
        # (``adopt_teacher``). Shared with every view of this reward (``with_count_penalty``).
        self.teacher_mode = teacher_mode(cfg, ds.task, ds.weight is not None)
        self._teacher = {
            "available": self.teacher_mode != "rf",
            "adopted": self.teacher_mode == "masked_net",
            "net": None,
            "seconds": 0.0,
        }
        self.teacher_cache = {}

    def masked_network(self):
        """The masked-input network (``reward.masked_net``), trained on first use; None where
        the config has none (``teacher="rf"``) or it was dropped (``drop_teacher``)."""
        state = self._teacher
        if state["available"] and state["net"] is None:
            t0 = time.perf_counter()
            state["net"], _ = fit_masked_net(
                self.X_fit, self.y_fit, self.X_rf_val, self.y_rf_val, self.n_classes,
                MaskedNetConfig(steps=self.config.teacher_steps, seed=self.config.seed),
            )  # fmt: skip
            state["seconds"] = time.perf_counter() - t0
        return state["net"]

    @property
    def teacher(self):
        """The masked network where it is the map's target (adopted), else None."""
        return self.masked_network() if self._teacher["adopted"] else None

    def adopt_teacher(self) -> None:
        """Fit the map to the masked network from now on (a teacher that won its trial)."""
        self._teacher["adopted"] = self._teacher["available"]

    @property
    def teacher_seconds(self) -> float:
        """Seconds the masked network took to train (0 where it never trained)."""
        return self._teacher["seconds"]

    def _take_rows(self, ds, cfg: RewardConfig) -> None:
        """The reward's rows of the training split (``rows.reward_rows``): the proxy's fit and
        held-out rows, the judge's, and their row weights; weights refused where they leave a
        class without weight or meet a judge that cannot take them."""
        train = ds.train()
        rows = reward_rows(ds, cfg)
        self.X_fit, self.y_fit = train.X[rows.fit], train.y[rows.fit]
        self.X_val, self.y_val = train.X[rows.val], train.y[rows.val]
        self.X_rf_val, self.y_rf_val = train.X[rows.rf_val], train.y[rows.rf_val]
        self.b_rf_fit, self.b_rf_val = train.block[rows.fit][rows.rf_fit], train.block[rows.rf_val]
        self.rf_rows = rows.rf_fit
        self.X_rf_fit, self.y_rf_fit = self.X_fit[self.rf_rows], self.y_fit[self.rf_rows]
        w = None if ds.weight is None else train.weight
        self.w_fit = None if w is None else w[rows.fit]  # row weights (``sample_weight``)
        self.w_val = None if w is None else w[rows.val]
        self.w_rf_fit = None if w is None else self.w_fit[self.rf_rows]
        self.w_rf_val = None if w is None else w[rows.rf_val]
        if w is not None:
            check_weighted(self, cfg)

    def _make_judge(self, cfg: RewardConfig):
        """The judge on the judge's rows (``verdict_rows``); the empty subset predicts the fit
        rows' majority class (their mean target, for regression)."""
        majority = self._majority(self.y_fit, self.w_fit)
        estimator = cfg.judge_estimator()
        kind = verdict_kind(cfg, estimator, np.concatenate([self.b_rf_fit, self.b_rf_val]))
        if kind == "holdout":
            rows = (self.X_rf_fit, self.y_rf_fit, self.X_rf_val, self.y_rf_val)
            w_fit, w_val, folds, clusters = self.w_rf_fit, self.w_rf_val, None, self.b_rf_val
        else:
            X, y, w, clusters = verdict_rows(self)
            rows, w_fit, w_val = (X, y, X, y), w, w
            folds = None
            if kind == "kfold":
                folds = verdict_folds(y, clusters, cfg.verdict_folds, cfg.seed, self.task)
        judge = make_judge(
            estimator,
            *rows,
            self.n_classes,
            trees=cfg.rf_trees,
            seed=cfg.seed,
            majority=majority,
            w_fit=w_fit,
            w_val=w_val,
            task=self.task,
            kind=kind,
            folds=folds,
            n_jobs=cfg.n_jobs,
            clusters=clusters,
        )
        store = verdict_store.folder()
        # The forest's verdicts only: another estimator need not be deterministic; and one
        # process, since every process must ask the same verdicts of ``spread_rows``.
        if store is not None and type(judge) is ForestJudge and not distributed.multi_process():
            judge.use_store(store)
        return judge

    def _majority(self, y, w):
        """What a judge predicts for the empty subset: the majority class of (y, w), or the
        mean target for regression."""
        if self.task == "regression":
            return np.average(y, weights=w)
        return np.bincount(y, weights=w, minlength=self.n_classes).argmax()

    def with_count_penalty(self, count_penalty: float) -> Reward:
        """This reward with another count penalty λ (a point of a front): the same rows,
        proxy, map, judge and caches, shared (they hold metrics, which λ does not change)."""
        if float(count_penalty) == float(self.weights.count_penalty):
            return self
        view = copy.copy(self)
        view.weights = self.weights.replace(count_penalty=float(count_penalty))
        view.params = self.params.replace(weights=view.weights)
        return view

    # ------------------------------------------------------------------ scoring

    def proxy(self, masks, params: RewardParams | None = None, with_soft: bool = False) -> dict:
        """Score (B, d) masks on host, in chunks of ``PROXY_CHUNK`` (the last one padded): one
        compiled program serves calls of every size, and a subset's reward does not depend on
        the call it came in. ``with_soft``: compute the soft accuracy even where the map does
        not read it. On wide data (``compact``) a subset is scored by its block alone, padded
        to a size from its own (``compact.bucket``): the same reward to float32 rounding."""
        masks = check_masks(masks, self.n_features)
        params = params or self.params
        buckets = compact.bucket(masks.sum(1), self.n_features)
        groups = [np.flatnonzero(buckets == K) for K in np.unique(buckets)]
        if not groups:  # no masks: the empty result of the right shapes
            return self._proxy_chunks(masks, params, with_soft, 0)
        parts = [
            self._proxy_chunks(masks[g], params, with_soft, int(buckets[g[0]])) for g in groups
        ]
        if len(parts) == 1:
            return parts[0]
        order = np.argsort(np.concatenate(groups))
        return {k: np.concatenate([p[k] for p in parts])[order] for k in parts[0]}

    def _proxy_chunks(self, masks, params, with_soft: bool, K: int) -> dict:
        """``proxy`` by one path: the blocks' (``K``, subsets of at most K features of wide
        data) or the batch proxy's (``K = 0``)."""
        n = len(masks)
        size = BLOCK_CHUNK if K else PROXY_CHUNK
        padded = np.zeros((-(-max(n, 1) // size) * size, self.n_features), bool)
        padded[:n] = masks
        parts = [
            compact.evaluate_jit(params, jnp.asarray(chunk), K=K, with_soft=with_soft)
            if K
            else evaluate_jit(params, jnp.asarray(chunk), with_soft=with_soft)
            for chunk in np.split(padded, len(padded) // size)
        ]
        return {k: np.concatenate([np.asarray(p[k]) for p in parts])[:n] for k in parts[0]}

    def neighbour_rewards(self, masks) -> np.ndarray:
        """(B, d): the calibrated proxy's reward of every subset one flip (an add or a drop)
        from each of the (B, d) masks; −inf for a flip of a forced feature, which is no move.
        On wide data all d from the mask's block at the price of about one evaluation
        (``compact.neighbour_rewards``); else the d flips by ``proxy``."""
        masks = check_masks(masks, self.n_features)
        n, d = masks.shape
        out = np.empty((n, d), np.float32)
        buckets = compact.bucket(masks.sum(1), d)
        for K in np.unique(buckets):
            rows = np.flatnonzero(buckets == K)
            if not K:
                flips = masks[rows][:, None, :] ^ np.eye(d, dtype=bool)[None]
                out[rows] = self.proxy(flips.reshape(-1, d))["reward"].reshape(len(rows), d)
                continue
            padded = np.zeros((-(-len(rows) // NEIGHBOUR_CHUNK) * NEIGHBOUR_CHUNK, d), bool)
            padded[: len(rows)] = masks[rows]
            got = [
                np.asarray(compact.neighbours_jit(self.params, jnp.asarray(chunk), int(K))[0])
                for chunk in np.split(padded, len(padded) // NEIGHBOUR_CHUNK)
            ]
            out[rows] = np.concatenate(got)[: len(rows)]
        out[:, self.forced] = -np.inf
        return out

    def teacher_metrics(self, masks) -> np.ndarray:
        """(S, 4) the masked network's metrics on the judge's rows, cached by bitmask."""
        net = self.masked_network()
        if net is None:
            raise JaxselError("this reward has no teacher (RewardConfig.teacher is 'rf')")
        masks = check_masks(masks, self.n_features)
        keys = [bitmask.key_of(bitmask.pack_np(m)) for m in masks]
        todo = [i for i, k in enumerate(keys) if k not in self.teacher_cache]
        if todo:
            got = score_masks(net, masks[todo])
            for i, row in zip(todo, got, strict=True):
                self.teacher_cache[keys[i]] = row.astype(np.float64)
        return np.stack([self.teacher_cache[k] for k in keys])

    def forget_teacher_scores(self) -> None:
        """Empty the network's cache: scores of a search that must not feed the map."""
        self.teacher_cache = {}

    def drop_teacher(self) -> None:
        """Fit the map to the judge from now on (a teacher that lost ``teacher_trial``)."""
        self._teacher.update(available=False, adopted=False, net=None)
        self.teacher_cache = {}

    def teacher_reward(self, masks) -> dict:
        """The masked network's composite reward, same weights and penalties as the judge's."""
        masks = check_masks(masks, self.n_features)
        return self.compose_metrics(self.teacher_metrics(masks), masks)

    def teacher_scored_masks(self) -> np.ndarray:
        """(S, d) bool: every subset the masked network has scored, in scoring order."""
        keys = list(self.teacher_cache)
        if not keys:
            return np.zeros((0, self.n_features), bool)
        return bitmask.unpack_np(
            np.stack([np.frombuffer(k, np.uint32) for k in keys]), self.n_features
        )

    # ------------------------------------------------------------------ the map's target

    @property
    def target(self) -> str:
        """What the calibration map is fitted to: "rf" (the judge) or "teacher"."""
        return "rf" if self.teacher is None else "teacher"

    def target_reward(self, masks) -> dict:
        """The composite reward of the map's target (``target``) on (S, d) masks, cached."""
        return self.teacher_reward(masks) if self.teacher is not None else self.rf_reward(masks)

    def target_scored(self, mask) -> bool:
        """Whether the map's target has already scored this (d,) bool subset."""
        key = bitmask.key_of(bitmask.pack_np(np.asarray(mask, bool)))
        return key in self.teacher_cache if self.teacher is not None else self.judge.cached(mask)

    def target_scored_masks(self) -> np.ndarray:
        """(S, d) bool: every subset the map's target has scored, in scoring order."""
        return self.teacher_scored_masks() if self.teacher is not None else self.rf_scored_masks()

    def cache_state(self) -> dict:
        """The judge's and the teacher's verdicts as JSON (a checkpoint's), by packed subset."""
        return {
            "rf_cache": _cache_json(self.judge.cache),
            "teacher_cache": _cache_json(self.teacher_cache),
        }

    def restore_cache_state(self, state: dict) -> None:
        """The verdicts of ``cache_state``, restored (a resumed run asks for none again)."""
        self.judge.cache = _cache_load(state["rf_cache"])
        self.teacher_cache = _cache_load(state.get("teacher_cache", []))

    def rf_standard_errors(self, masks) -> np.ndarray:
        """(S,) the standard error of each subset's verdict (``verdict_noise``)."""
        return self.judge.standard_errors(check_masks(masks, self.n_features))

    def rf_paired_standard_errors(self, base, masks, balanced: bool = False) -> np.ndarray:
        """(S,) the standard error of each subset's verdict less ``base``'s, on the same rows
        (``balanced``: of the balanced accuracy)."""
        return self.judge.paired_standard_errors(
            np.asarray(base, bool), check_masks(masks, self.n_features), balanced
        )

    def fresh_metrics(self, masks) -> np.ndarray:
        """(S, k) metrics by the fresh judge (``fresh_judge``: other folds and forest seed on
        the judge's rows, verdicts no search step chose on), cached."""
        return fresh_judge.fresh_metrics(self, check_masks(masks, self.n_features))

    def fresh_paired_standard_errors(self, base, masks) -> np.ndarray:
        """(S,) the standard error of each fresh verdict less ``base``'s, on the same rows."""
        return fresh_judge.fresh_paired_standard_errors(
            self, base, check_masks(masks, self.n_features)
        )

    def rf_subsets_tried(self) -> int:
        """Distinct subsets the judge has judged or screened: what the best was chosen among."""
        return len(set(self.judge.cache) | {key for _, key in self.judge.screen_cache})

    def rf_cached(self, mask) -> bool:
        """Whether the RF judge has already scored this (d,) bool subset."""
        return self.judge.cached(np.asarray(mask, bool))

    def rf_scored_masks(self) -> np.ndarray:
        """(S, d) bool: every subset the RF judge has scored so far, in scoring order."""
        return self.judge.scored_masks(self.n_features)

    def rf_metrics(self, masks, second_forest: bool = False) -> np.ndarray:
        """(S, 4) RandomForest metrics on the held-out reward rows, cached by bitmask;
        ``second_forest``: by the same forest with seed + 1 (its own cache)."""
        return self.judge.metrics(check_masks(masks, self.n_features), second_forest)

    def rf_screen(self, masks, trees: int) -> np.ndarray:
        """(S,) rewards by the judge's first ``trees`` trees (``ForestJudge.screen``)."""
        masks = check_masks(masks, self.n_features)
        return self.compose_metrics(self.judge.screen(masks, trees), masks)["reward"]

    def rf_work(self) -> tuple[int, int]:
        """(trees grown, forest fits) by the judge so far, crossed verdicts included: what
        its verdicts have cost."""
        crossed = self._crossed_judge
        if crossed is None:
            return self.judge.trees_grown, self.judge.forest_fits
        return (
            self.judge.trees_grown + crossed.trees_grown,
            self.judge.forest_fits + crossed.forest_fits,
        )

    def rf_reward(self, masks, second_forest: bool = False) -> dict:
        """The RF judge's composite reward, same weights and penalties as the proxy's."""
        masks = check_masks(masks, self.n_features)
        return self.compose_metrics(self.rf_metrics(masks, second_forest), masks)

    def rf_reward_crossed(self, masks) -> dict:
        """The judge's composite reward with the rows' roles swapped: the forest fitted on the
        judge's held-out rows and scored on a sample of the fit rows, uncached. No search
        scores a subset on those rows, so a subset chosen for its luck on the held-out rows
        gets no credit for it: the verdict to pick between two searches by."""
        masks = check_masks(masks, self.n_features)
        if self._crossed_judge is None:
            self._crossed_judge = self._make_crossed_judge(self.config)
        metrics = np.stack([self._crossed_judge.verdict(m, self.config.seed) for m in masks])
        return self.compose_metrics(metrics, masks)

    def _make_crossed_judge(self, cfg: RewardConfig):
        """``rf_reward_crossed``'s judge: fitted on the judge's held-out rows, scored on the
        fit rows (each sampled to the judge's own row limits)."""
        rng = np.random.default_rng([cfg.seed, 13])
        fit = np.arange(len(self.y_rf_val))
        if len(fit) > cfg.rf_max_fit_rows:
            fit = np.sort(rng.choice(fit, cfg.rf_max_fit_rows, replace=False))
        val = np.arange(len(self.y_fit))
        if len(val) > cfg.rf_max_val_rows:
            val = np.sort(rng.choice(val, cfg.rf_max_val_rows, replace=False))
        w_fit = None if self.w_rf_val is None else self.w_rf_val[fit]
        y_fit = self.y_rf_val[fit]
        return make_judge(
            cfg.judge_estimator(),
            self.X_rf_val[fit],
            y_fit,
            self.X_fit[val],
            self.y_fit[val],
            self.n_classes,
            trees=cfg.rf_trees,
            seed=cfg.seed,
            majority=self._majority(y_fit, w_fit),
            w_fit=w_fit,
            w_val=None if self.w_fit is None else self.w_fit[val],
            task=self.task,
            n_jobs=cfg.n_jobs,
        )

    def rf_reward_other_forests(self, masks, forests: int) -> np.ndarray:
        """(forests, S) RF rewards by the judge with forest seeds + 1 … + ``forests`` on the
        same rows (uncached, beyond the second forest's): how much of a gap between two
        subsets is one forest's chance, for reports."""
        masks = check_masks(masks, self.n_features)
        out = []
        for k in range(1, forests + 1):
            if k == 1:
                metrics = self.rf_metrics(masks, second_forest=True)
            else:
                metrics = np.stack([self.judge.verdict(m, self.config.seed + k) for m in masks])
            out.append(self.compose_metrics(metrics, masks)["reward"])
        return np.stack(out)

    def compose_metrics(self, metrics, masks) -> dict:
        """The composite reward of (S, 4) classifier metrics for the (S, d) bool ``masks``:
        the judge's, or a forest's measured on other rows (the test split, in reports), with
        the same weights and the same correlation penalty (fit rows' correlations)."""
        cls = metrics @ np.asarray(self.weights.metric_weights)
        m = masks.astype(np.float64)
        n = m.sum(-1)
        cw = self.params.count_weights
        counted = n if cw is None else m @ np.asarray(cw, np.float64)
        abs_corr = np.asarray(self.params.proxy.abs_corr, np.float64)
        corr = correlation_term(abs_corr, m, np)
        w = self.weights
        reward = compose(
            w.replace(**{k: float(getattr(w, k)) for k in SCALAR_WEIGHTS}), cls, counted, corr
        )
        return {
            "reward": reward,
            "classification": cls,
            "metrics": metrics,
            "n_features": n,
            "correlation": corr,
        }

    # ------------------------------------------------------------------ calibration

    def fit_calibration(
        self,
        masks,
        params: RewardParams | None = None,
        capacity: int | None = None,
        target: str = "rf",
    ) -> tuple[RewardParams, dict]:
        """Fit the proxy→RF map on ``masks`` (RF-scored, cached; ``target="teacher"``: scored
        by the masked network instead); return new params and agreement.

        ``before`` is the current map on these masks (out of sample for it); ``after`` is the
        refitted map on the same masks (in sample). ``capacity``: GP rows of the new map
        (default the config's; another value changes the map's shapes, so programs that take
        it compile once more).
        """
        params = params or self.params
        masks = check_masks(masks, self.n_features)
        rf = self.teacher_reward(masks) if target == "teacher" else self.rf_reward(masks)
        before = self.proxy(masks, params)
        cal, fit_info = calibration_fit.fit(
            before["raw_classification"],
            masks,
            rf["classification"],
            capacity=capacity or self.config.calibration_capacity,
            seed=self.config.seed,
            soft=before["soft_accuracy"] if params.soft_map else None,
        )
        new_params = params.replace(calibration=cal)
        after = self.proxy(masks, new_params)
        stats_ = {
            "n_subsets": int(len(masks)),
            **fit_info,
            **{f"before_{k}": v for k, v in agreement(before["reward"], rf["reward"]).items()},
            **{f"after_{k}": v for k, v in agreement(after["reward"], rf["reward"]).items()},
        }
        return new_params, stats_
