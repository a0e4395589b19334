"""The block path of the proxy on wide data (``jaxsel.reward.compact``) against the batch proxy,
and the hill-climb that uses it."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.datasets import make_classification

from jaxsel.reward import compact
from jaxsel.reward import incremental as inc
from jaxsel.reward.composite import evaluate_jit
from jaxsel.reward.host import Reward
from jaxsel.search.candidates import hill_climb

from .test_reward import table

D = 80  # wide enough for the block path (d > compact.MIN_D), small enough for the batch one


@pytest.fixture(scope="module")
def reward():
    X, y = make_classification(
        900, D, n_informative=5, n_redundant=3, n_classes=3, random_state=0, shuffle=False
    )
    return Reward(table(X.astype(np.float32), y))


@pytest.fixture(scope="module")
def masks():
    m = np.random.default_rng(0).random((12, D)) < 0.12
    m[0] = False
    m[1, :5] = True  # the informative columns
    return m


def test_block_size():
    assert compact.block_size(compact.MIN_D) == 0
    assert compact.block_size(80) == 64
    assert compact.block_size(500) == 128
    assert compact.block_size(1000) == 256


def test_block_rewards_equal_the_batch_proxy(reward, masks):
    K = compact.block_size(D)
    ref = evaluate_jit(reward.params, masks, with_soft=True)
    got = compact.evaluate_jit(reward.params, jnp.asarray(masks), K=K, with_soft=True)
    for key in ("reward", "metrics", "soft_accuracy", "correlation"):
        np.testing.assert_allclose(np.asarray(got[key]), np.asarray(ref[key]), atol=2e-6)


def test_neighbour_rewards_equal_each_flip_scored_alone(reward, masks):
    K = compact.block_size(D)
    got, own = compact.neighbours_jit(reward.params, jnp.asarray(masks[:8]), K)
    for i in (0, 1, 5):  # the empty set, the informative columns, a random subset
        flips = masks[i][None] ^ np.eye(D, dtype=bool)
        ref = np.asarray(evaluate_jit(reward.params, flips, with_soft=True)["reward"])
        np.testing.assert_allclose(np.asarray(got[i]), ref, atol=2e-6)
    own_ref = np.asarray(evaluate_jit(reward.params, masks, with_soft=True)["reward"])
    np.testing.assert_allclose(np.asarray(own), own_ref[:8], atol=2e-6)


def test_caches_from_blocks_equal_the_sweep_caches(reward, masks):
    got = jax.jit(inc.caches_of_masks)(reward.params, jnp.asarray(masks))
    ref = inc._sweep_caches(reward.params, jnp.asarray(masks))
    for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(ref), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-4)
    # a mask too large for the block path takes the sweep, inside the same program
    big = masks.copy()
    big[2] = True
    got = jax.jit(inc.caches_of_masks)(reward.params, jnp.asarray(big))
    ref = inc._sweep_caches(reward.params, jnp.asarray(big))
    np.testing.assert_allclose(np.asarray(got.logdet), np.asarray(ref.logdet), atol=1e-5)


def test_host_proxy_keeps_the_order_when_paths_mix(reward, masks):
    mixed = masks.copy()
    mixed[3] = True  # D > block_size(D) features: the batch path
    got = reward.proxy(mixed)["reward"]
    ref = np.asarray(evaluate_jit(reward.params, mixed, with_soft=True)["reward"])
    np.testing.assert_allclose(got, ref, atol=2e-6)


def test_hill_climb_ends_at_a_local_optimum_of_the_proxy(reward, masks):
    start = masks[:3]
    out = hill_climb(reward, start)
    own = reward.proxy(out)["reward"]
    assert (own >= reward.proxy(start)["reward"] - 1e-6).all()
    for i, m in enumerate(out):
        flips = m[None] ^ np.eye(D, dtype=bool)
        assert reward.proxy(flips)["reward"].max() <= own[i] + 1e-6


def test_cap_features_keeps_a_random_k_of_a_larger_subset():
    mask = jnp.asarray(np.arange(40) % 2 == 0)  # 20 features
    kept = [np.asarray(compact.cap_features(jax.random.PRNGKey(s), mask, 8)) for s in range(3)]
    for k in kept:
        assert k.sum() == 8 and not (k & ~np.asarray(mask)).any()
    assert len({k.tobytes() for k in kept}) > 1
    small = jnp.asarray(np.arange(40) < 5)
    np.testing.assert_array_equal(compact.cap_features(jax.random.PRNGKey(0), small, 8), small)


def test_env_pool_on_wide_data_is_capped_and_scored_like_the_batch_proxy(reward):
    from jaxsel import bitmask
    from jaxsel import env as E

    params = E.EnvParams(reward=reward.params, init_p=0.95)  # starts far above the cap
    assert params.start_cap == compact.block_size(D) < D
    pool = jax.jit(E.with_initial_pool, static_argnums=2)(jax.random.PRNGKey(0), params, 12)
    masks = np.asarray(jax.vmap(bitmask.unpack, in_axes=(0, None))(pool.pool_words, D))
    assert (masks.sum(1) == params.start_cap).all()
    ref = np.asarray(evaluate_jit(reward.params, masks, with_soft=True)["reward"])
    np.testing.assert_allclose(np.asarray(pool.pool_scores), ref, atol=2e-5)
