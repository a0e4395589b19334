"""Composite reward: JAX metrics vs scikit-learn, the proxy vs a NumPy QDA, XOR interactions,
calibration, bad input."""

from __future__ import annotations

import copy
import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import special
from sklearn.metrics import accuracy_score, f1_score, precision_score, recall_score

from jaxsel import data
from jaxsel.errors import JaxselError, JaxselWarning
from jaxsel.reward import RewardConfig, RewardWeights, evaluate
from jaxsel.reward.host import PROXY_CHUNK, Reward
from jaxsel.reward.metrics import classification_metrics, classification_metrics_np
from jaxsel.reward.proxy import predict_masks
from jaxsel.reward.sweep import block_sweep, sweep_inverse
from jaxsel.search.polish import PolishConfig

from .conftest import xor_table


def table(X, y, block_rows=20, seed=0):
    return data.from_arrays(X, y, block_rows=block_rows, seed=seed)


_PAD_TO = 60
_metrics = jax.jit(classification_metrics, static_argnums=2)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(2, 5).flatmap(
        lambda c: st.tuples(
            st.just(c),
            st.lists(st.integers(0, c - 1), min_size=c, max_size=60),
            st.randoms(use_true_random=False),
        )
    )
)
def test_metrics_equal_sklearn(case):
    c, y_pred, rnd = case
    y_true = list(range(c)) + [
        rnd.randrange(c) for _ in range(len(y_pred) - c)
    ]  # every class present
    rnd.shuffle(y_true)
    # Padded to one length with rows of label −1, which count nowhere (the proxy's padding):
    # one compiled program per class count.
    pad = _PAD_TO - len(y_true)
    t_pad = jnp.asarray(y_true + [-1] * pad)
    p_pad = jnp.asarray(y_pred + [rnd.randrange(c) for _ in range(pad)])
    got = np.asarray(_metrics(t_pad, p_pad, c))
    kw = {"average": "macro", "zero_division": 0, "labels": list(range(c))}
    want = [
        accuracy_score(y_true, y_pred),
        precision_score(y_true, y_pred, **kw),
        recall_score(y_true, y_pred, **kw),
        f1_score(y_true, y_pred, **kw),
    ]
    np.testing.assert_allclose(got, want, atol=1e-6)
    # Row weights (``sample_weight``), some zero, in the jitted and the NumPy twin alike.
    w = np.array([rnd.choice([0.0, 0.5, 1.0, 3.0]) for _ in y_true])
    w[:c] = 1.0  # every class keeps some weight
    got_w = np.asarray(_metrics(t_pad, p_pad, c, jnp.asarray(np.concatenate([w, np.ones(pad)]))))
    want_w = [
        accuracy_score(y_true, y_pred, sample_weight=w),
        precision_score(y_true, y_pred, sample_weight=w, **kw),
        recall_score(y_true, y_pred, sample_weight=w, **kw),
        f1_score(y_true, y_pred, sample_weight=w, **kw),
    ]
    np.testing.assert_allclose(got_w, want_w, atol=1e-5)
    np.testing.assert_allclose(classification_metrics_np(y_true, y_pred, c, w), want_w, atol=1e-9)


def test_sweep_inverse_matches_numpy():
    rng = np.random.default_rng(0)
    for d in (1, 5, 23, 40):  # 23: the blocked sweep with a short last block; 40: one pivot a pass
        a = rng.standard_normal((6, d, d + 3))
        a = a @ a.transpose(0, 2, 1) / (d + 3) + 0.2 * np.eye(d)
        inv, logdet = jax.jit(sweep_inverse)(jnp.asarray(np.moveaxis(a, 0, -1), jnp.float32))
        np.testing.assert_allclose(np.moveaxis(np.asarray(inv), -1, 0), np.linalg.inv(a), atol=2e-4)
        np.testing.assert_allclose(np.asarray(logdet), np.linalg.slogdet(a)[1], atol=2e-4)
    a = rng.standard_normal((6, 11, 14))
    a = a @ a.transpose(0, 2, 1) / 14 + 0.2 * np.eye(11)
    # other block sizes (closed form below 3, a small sweep above), each pass unrolled and as
    # one loop
    for block, rolled in itertools.product((2, 3, 4, 5), (False, True)):
        neg, logdet = jax.jit(block_sweep, static_argnums=(1, 2))(
            jnp.asarray(np.moveaxis(a, 0, -1), jnp.float32), block, rolled
        )
        np.testing.assert_allclose(
            np.moveaxis(-np.asarray(neg), -1, 0), np.linalg.inv(a), atol=2e-4
        )
        np.testing.assert_allclose(np.asarray(logdet), np.linalg.slogdet(a)[1], atol=2e-4)


def test_rolled_sweep_gives_the_unrolled_bits_on_a_batch():
    """The rolled loop runs the unrolled passes' arithmetic: on a batch past a few matrices
    (the pool's 192) the same floats (a tiny batch may round in another order)."""
    rng = np.random.default_rng(1)
    x = rng.standard_normal((192, 28, 23)).astype(np.float32)
    a = jnp.asarray(
        np.einsum("nki,nkj->ijn", x, x) / 28 + 0.1 * np.eye(23, dtype=np.float32)[..., None]
    )
    sweep = jax.jit(block_sweep, static_argnums=(1, 2))
    for got, want in zip(sweep(a, 3, True), sweep(a, 3, False), strict=True):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))


@pytest.fixture(scope="module")
def cancer_reward():
    from sklearn.datasets import load_breast_cancer

    X, y = load_breast_cancer(return_X_y=True)
    return Reward(table(X, y))


def test_a_subsets_proxy_reward_does_not_depend_on_the_call(cancer_reward):
    """Host calls run in fixed chunks: one subset scores the same alone or in a long call."""
    rng = np.random.default_rng(3)
    masks = rng.random((2 * PROXY_CHUNK + 5, cancer_reward.n_features)) < 0.3
    together = cancer_reward.proxy(masks)
    assert together["reward"].shape == (len(masks),)
    # Each chunk's first and last subsets, and a few inside: where a call's rows would show.
    edges = {0, 1, len(masks) - 1} | {c * PROXY_CHUNK + o for c in (1, 2) for o in (-1, 0, 1)}
    for i in sorted(edges | set(rng.choice(len(masks), 8, replace=False).tolist())):
        alone = cancer_reward.proxy(masks[i : i + 1])
        for k, v in alone.items():
            np.testing.assert_array_equal(v[0], together[k][i])


def test_proxy_equals_numpy_qda(cancer_reward):
    rw = cancer_reward
    p = rw.params.proxy
    rng = np.random.default_rng(1)
    masks = rng.random((40, rw.n_features)) < 0.3
    masks[0] = False
    got = np.asarray(jax.jit(predict_masks)(p, jnp.asarray(masks, jnp.float32)))
    want_soft = np.empty(len(masks))
    covs, z, lp = (np.asarray(a, np.float64) for a in (p.covs, p.z_val, p.log_prior))
    for i, m in enumerate(masks):
        idx = np.flatnonzero(m)
        scores = []
        for c in range(len(lp)):
            s = covs[c][np.ix_(idx, idx)]
            zz = z[c][:, idx]
            quad = np.einsum("ni,ij,nj->n", zz, np.linalg.inv(s), zz) if len(idx) else 0.0
            scores.append(lp[c] - 0.5 * (np.linalg.slogdet(s)[1] if len(idx) else 0.0) - 0.5 * quad)
        want = np.broadcast_to(np.argmax(np.array(scores), axis=0), got[i].shape)
        valid = np.asarray(p.y_val) >= 0  # padding rows count nowhere
        np.testing.assert_array_equal(got[i][valid], want[valid])
        # soft accuracy: the mean posterior probability of the true class on real rows
        sc = np.array(scores).reshape(len(lp), -1)  # (C, 1) for the empty set
        post = special.softmax(np.broadcast_to(sc, (len(lp), len(valid))), axis=0)
        y = np.asarray(p.y_val)[valid]
        want_soft[i] = post[:, valid][y, np.arange(len(y))].mean()
    np.testing.assert_allclose(
        rw.proxy(masks, with_soft=True)["soft_accuracy"], want_soft, atol=1e-5
    )


def test_empty_set_is_majority_predictor(cancer_reward):
    rw = cancer_reward
    empty = np.zeros((1, rw.n_features), bool)
    proxy = rw.proxy(empty)
    rf = rw.rf_reward(empty)
    label = np.bincount(rw.y_fit).argmax()
    want = classification_metrics_np(rw.y_val, np.full(len(rw.y_val), label), 2)
    np.testing.assert_allclose(proxy["metrics"][0], want, atol=1e-6)
    y_judged = rw.judge.y_val  # the rows the judge's verdicts score
    want_rf = classification_metrics_np(y_judged, np.full(len(y_judged), label), 2)
    np.testing.assert_allclose(rf["metrics"][0], want_rf, atol=1e-6)
    assert proxy["n_features"][0] == 0 and proxy["correlation"][0] == 0


def test_reward_composition_follows_the_papers_formula(cancer_reward):
    """reward = λ1·Σ wᵢ·metricᵢ − λ2·λ·k − λ3·α·mean |corr|, with every weight away from its
    default, for the proxy and for the judge; the judge's metrics are refitted with
    scikit-learn and the correlations recomputed with NumPy."""
    from jaxsel.reward.judge_spec import make_estimator

    weights = RewardWeights.default(
        metric_weights=(0.1, 0.2, 0.3, 0.4), lambda_cls=0.8, lambda_count=1.5,
        count_penalty=0.01, lambda_corr=2.0, corr_penalty=0.05,
    )  # fmt: skip
    rw = Reward(cancer_reward.dataset, weights, RewardConfig(verdict="holdout"))
    cols = [0, 3, 7]
    m = np.zeros((1, rw.n_features), bool)
    m[0, cols] = True
    corr = np.abs(np.corrcoef(rw.X_fit[:, cols].T))
    mean_corr = (corr.sum() - 3) / 6
    w = np.array([0.1, 0.2, 0.3, 0.4])

    def formula(metrics):
        return 0.8 * metrics @ w - 1.5 * 0.01 * 3 - 2.0 * 0.05 * mean_corr

    proxy = rw.proxy(m)
    np.testing.assert_allclose(proxy["correlation"][0], mean_corr, atol=1e-5)
    np.testing.assert_allclose(proxy["reward"][0], formula(proxy["metrics"][0]), atol=1e-5)
    forest = make_estimator(trees=rw.config.rf_trees, seed=rw.config.seed)
    pred = forest.fit(rw.X_rf_fit[:, cols], rw.y_rf_fit).predict(rw.X_rf_val[:, cols])
    want = np.array(
        [accuracy_score(rw.y_rf_val, pred)]
        + [f(rw.y_rf_val, pred, average="macro") for f in (precision_score, recall_score, f1_score)]
    )
    rf = rw.rf_reward(m)
    np.testing.assert_allclose(rf["metrics"][0], want, atol=1e-9)
    np.testing.assert_allclose(rf["reward"][0], formula(want), atol=1e-5)


def test_xor_pair_beats_either_alone():
    X, y = xor_table()
    rw = Reward(table(X, y))
    masks = np.array([[1, 1, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1]], bool)
    r = rw.proxy(masks)["classification"]
    assert r[0] > r[1] + 0.2 and r[0] > r[2] + 0.2 and r[0] > r[3] + 0.2


def test_calibration_swaps_in_without_recompiling(cancer_reward):
    rw = cancer_reward
    rng = np.random.default_rng(2)
    masks = rng.random((24, rw.n_features)) < rng.uniform(0.05, 0.6, (24, 1))
    traces = []  # the body runs once per trace: a second entry would be a recompile

    def reward_of(p, m):
        traces.append(1)
        return evaluate(p, m)["reward"]

    f = jax.jit(reward_of)
    before = f(rw.params, jnp.asarray(masks))
    new_params, info = rw.fit_calibration(masks)
    after = f(new_params, jnp.asarray(masks))
    assert len(traces) == 1
    assert not np.allclose(before, after)
    assert info["after_mae"] <= info["before_mae"] + 1e-9
    assert info["after_spearman"] >= info["before_spearman"] - 0.05
    from jaxsel import bitmask

    assert all(bitmask.key_of(bitmask.pack_np(m)) in rw.judge.cache for m in masks)


def test_a_calibration_after_a_chunk_where_no_episode_ended_scores_the_best_subsets(
    cancer_reward,
):
    """Long episodes (wide data) may all still run at a calibration: no visited subset, so
    only the agents' best ones are judged, and an empty batch of words unpacks to no masks."""
    from jaxsel import bitmask
    from jaxsel.reward.calibrate import calibrate, visited_masks

    rw, params = copy.copy(cancer_reward), cancer_reward.params  # the refit map is the copy's
    d = rw.n_features
    w = bitmask.n_words(d)
    assert bitmask.unpack_np(np.zeros((0, w), np.uint32), d).shape == (0, d)
    assert bitmask.pack_np(np.zeros((0, d), bool)).shape == (0, w)
    visited = {"words": np.zeros((10, 16, 4, w), np.uint32), "done": np.zeros((10, 16, 4), bool)}
    best = bitmask.pack_np(np.arange(d) % 3 == 0)[None]
    best = bitmask.unpack_np(best, d)
    info = calibrate(rw, visited_masks(visited, d), best, 5, np.random.default_rng(0))
    assert info["new_subsets"] <= 1
    assert rw.rf_cached(np.arange(d) % 3 == 0)
    assert cancer_reward.params is params  # the module's reward keeps its identity map


def test_soft_map_swaps_in_without_recompiling_and_the_env_step_agrees(cancer_reward):
    from sklearn.datasets import load_breast_cancer

    from jaxsel.reward import incremental as inc

    X, y = load_breast_cancer(return_X_y=True)
    rw = Reward(table(X, y), config=RewardConfig(soft_map=True))
    rw.judge.cache = cancer_reward.judge.cache  # same rows, same judge
    rng = np.random.default_rng(2)
    masks = rng.random((24, rw.n_features)) < rng.uniform(0.05, 0.6, (24, 1))
    traces = []  # the body runs once per trace: a second entry would be a recompile

    def reward_of(p, m):
        traces.append(1)
        return evaluate(p, m)["reward"]

    f = jax.jit(reward_of)
    before = f(rw.params, jnp.asarray(masks))
    new_params, info = rw.fit_calibration(masks)
    assert info["map_input"] == "soft" and float(new_params.calibration.reads_soft) == 1.0
    after = f(new_params, jnp.asarray(masks))
    assert len(traces) == 1
    assert not np.allclose(before, after)
    # the identity map still reads the metric score: the same reward as without soft_map
    np.testing.assert_allclose(before, cancer_reward.proxy(masks)["reward"], atol=1e-6)
    # the env's rank-1 path scores a grown subset as the batch proxy does, soft map and all
    m = masks[3].copy()
    j = int(np.flatnonzero(~m)[0])
    cache = inc.caches_of_masks(new_params, jnp.asarray(m[None]))
    cache = jax.tree_util.tree_map(lambda a: a[0], cache)
    m[j] = True
    grown = jax.jit(inc.add_feature)(new_params, cache, j)  # jitted: no op-by-op compiles
    got = jax.jit(inc.score)(new_params, grown, jnp.asarray(m))
    np.testing.assert_allclose(float(got), rw.proxy(m[None], new_params)["reward"][0], atol=1e-5)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda X, y: (X[:, :0], y), "no features"),
        (lambda X, y: (X, np.zeros_like(y)), "one class"),
        (lambda X, y: (np.where(np.arange(X.shape[1]) == 2, np.nan, X), y), "NaN"),
    ],
)
def test_bad_data_is_refused_at_construction(mutate, message):
    X, y = xor_table(400)
    X2, y2 = mutate(X, y)
    ds = dataclasses.replace(
        table(X, y),
        X=np.asarray(X2, np.float32),
        y=np.asarray(y2, np.int32),
        feature_names=tuple(f"f{i}" for i in range(X2.shape[1])),
    )
    with pytest.raises(JaxselError, match=message):
        Reward(ds)


def test_missing_class_in_reward_rows_is_refused():
    X, y = xor_table(400)
    y = y.copy()
    y[:] = 0
    y[:30] = 1  # class 1 only in the first block: the inner validation split cannot hold it
    with pytest.raises(JaxselError, match="class"):
        Reward(table(X, y, block_rows=30))


def test_columns_flat_on_the_rows_they_are_fitted_on_are_screened_out():
    """A column constant on the training rows, and one that varies on the training rows but is
    constant on the reward's fit rows (load_digits' px56), are both found and left out with one
    warning; ``error`` refuses the first; the rest of the table is untouched."""
    from jaxsel.reward.rows import reward_rows, screen_columns

    X, y = xor_table(400)
    ds = table(np.concatenate([X, np.zeros((400, 2), np.float32)], axis=1), y)
    train = np.flatnonzero(~ds.is_test)
    rows = reward_rows(ds, RewardConfig())
    off_fit = np.setdiff1d(np.arange(len(train)), rows.fit)
    ds.X[train[off_fit[:5]], 5] = 1.0  # varies on the training rows, flat on the fit rows
    with pytest.warns(JaxselWarning, match=r"left out 2 constant .* 'f4', 'f5'"):
        kept, dropped = screen_columns(ds, RewardConfig())
    assert kept.feature_names == ds.feature_names[:4]
    np.testing.assert_array_equal(kept.X, ds.X[:, :4])
    assert [d["constant_on"].split(" (")[0] for d in dropped] == [
        "the training rows",
        "the reward's fit rows",
    ]
    with pytest.raises(JaxselError, match="'f4' is constant on the training rows"):
        screen_columns(ds, RewardConfig(), "error")


def test_wrong_mask_length_is_refused(cancer_reward):
    with pytest.raises(JaxselError, match="30 entries"):
        cancer_reward.proxy(np.ones((2, 5), bool))
    with pytest.raises(JaxselError, match="30 entries"):
        cancer_reward.rf_reward(np.ones(31, bool))


def test_numpy_metrics_twin_equals_jax():
    rng = np.random.default_rng(5)
    y_true = np.concatenate([np.arange(4), rng.integers(0, 4, 96)])
    y_pred = rng.integers(0, 4, 100)
    np.testing.assert_allclose(
        classification_metrics_np(y_true, y_pred, 4),
        np.asarray(classification_metrics(jnp.asarray(y_true), jnp.asarray(y_pred), 4)),
        atol=1e-6,
    )


def test_rf_polish_drops_a_noise_column_within_its_budget():
    from jaxsel.search.polish import rf_polish

    X, y = xor_table(600)
    rw = Reward(table(X, y), config=RewardConfig(rf_trees=10))
    start = np.array([True, True, True, False])  # the XOR pair plus a noise column
    before = rw.rf_reward(start[None])["reward"][0]
    mask, fits = rf_polish(rw, start, PolishConfig(max_fits=4))
    assert fits <= 4
    assert rw.rf_reward(mask[None])["reward"][0] >= before
    assert mask.tolist() == [True, True, False, False]


def test_other_forests_rejudge_on_the_same_rows():
    X, y = xor_table(600)
    rw = Reward(table(X, y), config=RewardConfig(rf_trees=10))
    masks = np.array([[True, True, False, False], [False, False, True, False]])
    others = rw.rf_reward_other_forests(masks, 3)
    assert others.shape == (3, 2)
    np.testing.assert_array_equal(others[0], rw.rf_reward(masks, second_forest=True)["reward"])
    np.testing.assert_array_equal(others, rw.rf_reward_other_forests(masks, 3))  # seeded
    assert (others[:, 0] > others[:, 1] + 0.2).all()  # every forest sees the XOR pair


class _TableJudge:
    """A stand-in judge for ``rf_polish``: a fixed reward per subset for each of the two
    forests (the second defaults to the first) and for the screen (defaults to the first),
    scored and cached on request; a verdict costs 100 trees, a screen its own tree count."""

    config = RewardConfig(rf_trees=100)
    weights = RewardWeights.default()

    def __init__(
        self,
        rewards: dict,
        second: dict | None = None,
        screen: dict | None = None,
        proxy: dict | None = None,
    ):
        self.tables = (rewards, rewards if second is None else second)
        self.screen_table = rewards if screen is None else screen
        self.proxy_table = proxy or {}
        self.rf_cache, self.rf_second_cache, self.screened = {}, {}, {}
        self.rf_trees_grown = self.rf_forest_fits = 0
        self.forced = np.zeros(len(next(iter(rewards))), bool)  # as ``Reward``: none forced

    def rf_reward(self, masks, second_forest=False):
        table = self.tables[int(second_forest)]
        cache = self.rf_second_cache if second_forest else self.rf_cache
        keys = [tuple(np.asarray(m, bool).tolist()) for m in np.atleast_2d(masks)]
        for k in set(keys) - set(cache):
            cache[k] = table.get(k, 0.0)
            self.rf_trees_grown += 100
            self.rf_forest_fits += 1
        return {"reward": np.array([cache[k] for k in keys])}

    def rf_screen(self, masks, trees):
        keys = [tuple(np.asarray(m, bool).tolist()) for m in np.atleast_2d(masks)]
        for k in set(keys) - set(self.screened):
            self.screened[k] = self.screen_table.get(k, 0.0)
            self.rf_trees_grown += trees
            self.rf_forest_fits += 1
        return np.array([self.screened[k] for k in keys])

    def rf_cached(self, mask):
        return tuple(np.asarray(mask, bool).tolist()) in self.rf_cache

    def rf_paired_standard_errors(self, base, masks):
        return np.zeros(len(np.atleast_2d(masks)))  # a table's verdicts carry no noise

    def rf_work(self):
        return self.rf_trees_grown, self.rf_forest_fits

    def rf_scored_masks(self):
        return np.array(list(self.rf_cache), dtype=bool).reshape(len(self.rf_cache), -1)

    def proxy(self, masks):
        keys = [tuple(np.asarray(m, bool).tolist()) for m in np.atleast_2d(masks)]
        return {"reward": np.array([self.proxy_table.get(k, 0.0) for k in keys])}


def test_rf_polish_takes_an_add_only_beyond_the_judges_noise():
    from jaxsel.search.polish import rf_polish

    start, add, drop = (True, True, False), (True, True, True), (True, False, False)
    judge = _TableJudge({start: 0.5, add: 0.501, drop: 0.5005})
    mask, _ = rf_polish(judge, np.array(start), PolishConfig(max_fits=6, add_margin=0.002))
    assert mask.tolist() == list(drop)  # the drop's small gain counts, the add's does not
    judge = _TableJudge({start: 0.5, add: 0.503})
    mask, fits = rf_polish(judge, np.array(start), PolishConfig(max_fits=6, add_margin=0.002))
    assert mask.tolist() == list(add)
    # The 3 flips and the subset screened (10 trees: 15/105 of a fit each with a forest's
    # fixed cost); only the add is within the screen's tolerance: judged (1 fit). From the add,
    # its 2 new drops are screened and set aside, and with every feature chosen there is no
    # swap: it stops within budget.
    assert fits == pytest.approx(1 + 6 * 15 / 105)
    # Asked for (``confirm``), a second forest that does not see the add's gain vetoes it;
    # backing it costs 2 more fits (the subset and the add).
    confirm = PolishConfig(max_fits=6, add_margin=0.002, confirm=True)
    judge = _TableJudge({start: 0.5, add: 0.503})
    assert rf_polish(judge, np.array(start), confirm)[1] == pytest.approx(3 + 6 * 15 / 105)
    judge = _TableJudge({start: 0.5, add: 0.503}, second={start: 0.5, add: 0.499})
    mask, _ = rf_polish(judge, np.array(start), confirm)
    assert mask.tolist() == list(start)


def test_rf_polish_swaps_once_no_flip_gains():
    from jaxsel.search.polish import rf_polish

    start, swap = (True, False, False), (False, True, False)
    judge = _TableJudge(
        {start: 0.5, (True, True, False): 0.45, (True, False, True): 0.45, swap: 0.6}
    )
    mask, fits = rf_polish(judge, np.array(start), PolishConfig(max_fits=20, add_margin=0.002))
    assert mask.tolist() == list(swap)
    assert fits <= 20
    # a swap, like an add, brings a feature in: a second forest asked to must back it
    judge = _TableJudge({start: 0.5, swap: 0.6}, second={start: 0.5, swap: 0.4})
    cfg = PolishConfig(max_fits=20, add_margin=0.002, confirm=True)
    mask, _ = rf_polish(judge, np.array(start), cfg)
    assert mask.tolist() == list(start)


def test_rf_polish_screens_swaps_the_proxy_ranks_as_well_as_the_flips_sum():
    """A substitute swap (drop one feature, add a correlated one) scores low by the sum of its
    two flips' screens; the proxy's ranking brings it among the swaps screened."""
    from jaxsel.search import polish as S

    start, substitute = (True, False, False, False), (False, False, False, True)
    flips = {(False,) * 4: 0.3, (True, True, False, False): 0.49}
    flips |= {(True, False, True, False): 0.48, (True, False, False, True): 0.40}
    rewards = flips | {start: 0.5, substitute: 0.6}
    judge = _TableJudge(rewards, proxy={substitute: 1.0})
    one = PolishConfig(max_fits=20, add_margin=0.002, swaps=1)  # the sum's best swap only:
    mask, _ = S.rf_polish(judge, np.array(start), one)  # adds feature 1
    assert mask.tolist() == list(start)
    two = PolishConfig(max_fits=20, add_margin=0.002, swaps=2)  # the sum's and the proxy's best
    judge = _TableJudge(rewards, proxy={substitute: 1.0})
    mask, _ = S.rf_polish(judge, np.array(start), two)
    assert mask.tolist() == list(substitute)


def test_rf_polish_drops_an_earlier_add_that_a_later_one_made_redundant():
    """A chance add (f1) taken first, then a real one (f2): f1's drop screens badly and would
    stay unjudged, so without the recheck of its adds the search ends holding f1."""
    from jaxsel.search.polish import rf_polish

    T, F = True, False
    rewards = {(T, F, F): 0.5, (T, T, F): 0.51, (T, T, T): 0.52, (T, F, T): 0.53}
    screen = {**rewards, (T, F, T): 0.40}  # outside the screen's tolerance from either side
    for recheck, end in ((False, (T, T, T)), (True, (T, F, T))):
        judge = _TableJudge(rewards, screen=screen)
        mask, _ = rf_polish(
            judge,
            np.array((T, F, F)),
            PolishConfig(max_fits=20, add_margin=0.002, recheck_adds=recheck),
        )
        assert tuple(mask.tolist()) == end
        assert judge.rf_cached(np.array((T, F, T))) == recheck


def test_polish_starts_again_from_a_better_subset_the_judge_already_scored():
    """The better known subset is two swaps from the start, out of the start's search."""
    from jaxsel.search.polish import polish

    start, known = (True, True, False, False), (False, False, True, True)
    better = (True, False, True, True)  # one add from the known subset
    rewards = {start: 0.5, known: 0.55, better: 0.7}
    judge = _TableJudge(rewards)
    judge.rf_reward(np.array([start, known]))  # scored in training
    mask, fits, starts = polish(judge, np.array(start), PolishConfig(max_fits=20))
    assert (starts, mask.tolist()) == (2, list(better))
    assert 0 < fits <= 40
    judge = _TableJudge(rewards)  # nothing else scored: one search, which stays put
    mask, _, starts = polish(judge, np.array(start), PolishConfig(max_fits=20))
    assert (starts, mask.tolist()) == (1, list(start))
    judge = _TableJudge(rewards | {known: 0.4})  # a worse known subset is no second start
    judge.rf_reward(np.array([start, known]))
    assert polish(judge, np.array(start), PolishConfig(max_fits=20))[2] == 1
    assert polish(_TableJudge(rewards), np.array(start), PolishConfig(max_fits=0))[1:] == (0.0, 1)


def test_rf_polish_judges_moves_in_the_screens_order():
    from jaxsel.search.polish import rf_polish

    start, good, bad = (
        (True, False, False, False),
        (True, True, False, False),
        (True, False, True, False),
    )
    rewards = {start: 0.5, good: 0.6, bad: 0.4, (True, False, False, True): 0.45}
    # 5 screens (0.7 fit), then one judged move (1 fit) and, if it is the good add, its
    # confirmation: within a budget of 2.5 only the move the screen ranks first is judged.
    judge = _TableJudge(rewards, screen={good: 0.55, bad: 0.35})
    mask, _ = rf_polish(judge, np.array(start), PolishConfig(max_fits=2.5, per_round=1))
    assert mask.tolist() == list(good)
    # A screen that prefers the bad add spends the budget on it; the good add, judged next,
    # finds no budget left for its confirmation.
    judge = _TableJudge(rewards, screen={good: 0.35, bad: 0.55})
    mask, _ = rf_polish(judge, np.array(start), PolishConfig(max_fits=2.5, per_round=1))
    assert mask.tolist() == list(start)


def test_rf_screen_is_the_judges_forest_cut_short():
    """A screen's forest is the judge's first trees: grown to the full count, it gives the
    judge's verdict exactly, and its cost counts only the trees it grows."""
    from sklearn.ensemble import RandomForestClassifier

    X, y = xor_table(600)
    masks = np.array([[True, True, False, False], [True, False, True, True], [True] * 4])
    cfg = RewardConfig(rf_trees=30, verdict="holdout")
    screened, direct = Reward(table(X, y), config=cfg), Reward(table(X, y), config=cfg)
    s = screened.rf_screen(masks, 10)
    assert screened.judge.trees_grown == 3 * 10
    rf = RandomForestClassifier(n_estimators=10, random_state=cfg.seed, n_jobs=1)
    m = masks[1]
    rf.fit(screened.X_fit[screened.rf_rows][:, m], screened.y_fit[screened.rf_rows])
    metrics = classification_metrics_np(
        screened.y_rf_val, rf.predict(screened.X_rf_val[:, m]), screened.n_classes
    )
    assert s[1] == pytest.approx(screened.compose_metrics(metrics[None], m[None])["reward"][0])
    np.testing.assert_array_equal(screened.rf_screen(masks, 10), s)  # cached: no refit
    assert screened.judge.trees_grown == 30
    np.testing.assert_array_equal(
        screened.rf_reward(masks)["reward"], direct.rf_reward(masks)["reward"]
    )
    assert screened.judge.trees_grown == 30 + 3 * 20  # the kept partial forests grown, not refit
    assert direct.judge.trees_grown == 3 * 30
    assert (screened.judge.forest_fits, direct.judge.forest_fits) == (6, 3)
