"""The env's rank-1 proxy cache against the batch proxy (``reward.evaluate``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsel.reward import incremental as inc
from jaxsel.reward.composite import evaluate_jit
from jaxsel.reward.host import Reward
from jaxsel.reward.proxy import component_scores, predict_classes

from .conftest import xor_table
from .test_reward import table


@pytest.fixture(scope="module")
def params():
    X, y = xor_table(600)
    rng = np.random.default_rng(1)
    X = np.concatenate([X, rng.standard_normal((600, 20)).astype(np.float32)], axis=1)
    return Reward(table(X, y)).params


score_v = jax.jit(jax.vmap(inc.score, in_axes=(None, 0, 0)))
add_jit = jax.jit(inc.add_feature)


def test_cache_of_a_mask_scores_like_evaluate(params):
    d = params.n_features
    masks = np.random.default_rng(0).random((70, d)) < 0.3  # 70: a padded last chunk
    masks[0] = False
    cache = jax.jit(inc.caches_of_masks)(params, jnp.asarray(masks))
    np.testing.assert_allclose(
        np.asarray(score_v(params, cache, jnp.asarray(masks))),
        np.asarray(evaluate_jit(params, masks)["reward"]),
        rtol=1e-6,
        atol=1e-6,
    )
    empty = inc.empty_cache(params)
    for leaf, ref in zip(
        jax.tree_util.tree_leaves(empty), jax.tree_util.tree_leaves(cache), strict=True
    ):
        np.testing.assert_allclose(np.asarray(leaf), np.asarray(ref[0]), atol=1e-6)


def test_rank1_growth_matches_the_batch_cache(params):
    """Adding a subset's features one at a time, in any order, reaches the batch cache to
    float32 rounding, and the validation rows' predictions agree."""
    d = params.n_features
    rng = np.random.default_rng(3)
    masks = rng.random((12, d)) < 0.5
    ref = jax.jit(inc.caches_of_masks)(params, jnp.asarray(masks))
    flipped = 0
    for b, mask in enumerate(masks):
        cache = inc.empty_cache(params)
        for j in rng.permutation(np.flatnonzero(mask)):
            cache = add_jit(params, cache, jnp.int32(j))
        want = jax.tree_util.tree_map(lambda a, b=b: a[b], ref)
        for got, exp in zip(
            jax.tree_util.tree_leaves(cache), jax.tree_util.tree_leaves(want), strict=True
        ):
            np.testing.assert_allclose(np.asarray(got), np.asarray(exp), rtol=2e-4, atol=2e-4)
        pred = [
            np.asarray(
                predict_classes(params.proxy, component_scores(params.proxy, c.logdet, c.quad))
            )
            for c in (cache, want)
        ]
        flipped += int((pred[0] != pred[1]).sum())
    assert flipped <= 1  # a row whose class scores tie within rounding may flip; measured 0


def test_factored_cache_equals_the_dense_one(params):
    """The K-row factored precision reaches the dense cache's scores, no-ops included."""
    d = params.n_features
    rng = np.random.default_rng(4)
    order = rng.permutation(d)[:8]
    dense, fact = inc.empty_cache(params), inc.empty_factor_cache(params, 8)
    grow = jax.jit(inc.add_feature_factored)
    for t, j in enumerate(order):
        active = jnp.asarray(t % 3 != 2)  # every third add is a no-op
        dense = add_jit(params, dense, jnp.int32(j), active)
        fact = grow(params, fact, jnp.int32(j), active)
    assert int(fact.count) == sum(t % 3 != 2 for t in range(8))
    for name in ("logdet", "quad"):
        np.testing.assert_allclose(
            np.asarray(getattr(fact, name)), np.asarray(getattr(dense, name)), rtol=1e-4, atol=1e-4
        )
    prec = jnp.einsum("gkd,gk,gke->gde", fact.v, fact.inv_s, fact.v)
    np.testing.assert_allclose(np.asarray(prec), np.asarray(dense.prec), rtol=1e-4, atol=1e-4)


def test_env_with_a_short_budget_from_the_empty_set_uses_the_factored_cache(params):
    from jaxsel import bitmask
    from jaxsel import env as E

    p = E.EnvParams(reward=params, init_mode="empty", max_steps=6)
    assert p.cache_kind == "factor"
    assert E.EnvParams(reward=params, init_mode="bernoulli", max_steps=6).cache_kind == "dense"
    _, s = E.reset(jax.random.PRNGKey(0), p)
    step = jax.jit(E.step_env)
    for a in (3, 0, 0, 7, 11):  # one no-op (a repeated feature)
        s, _, done = step(jax.random.PRNGKey(0), s, jnp.int32(a), p)
    assert isinstance(s.cache, inc.FactorCache) and not bool(done)
    mask = bitmask.unpack_np(np.asarray(s.words), p.n_features)
    assert mask.sum() == 4
    want = float(evaluate_jit(params, mask[None])["reward"][0])
    assert float(s.score) == pytest.approx(want, abs=1e-5)
