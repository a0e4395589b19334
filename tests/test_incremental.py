"""The env's rank-1 proxy cache against the batch proxy (``reward.evaluate``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsel import incremental as inc
from jaxsel import reward as R

from .conftest import xor_table
from .test_reward import table


@pytest.fixture(scope="module")
def params():
    X, y = xor_table(600)
    rng = np.random.default_rng(1)
    X = np.concatenate([X, rng.standard_normal((600, 20)).astype(np.float32)], axis=1)
    return R.Reward(table(X, y)).params


score_v = jax.jit(jax.vmap(inc.score, in_axes=(None, 0, 0)))
add_jit = jax.jit(inc.add_feature)


def test_cache_of_a_mask_scores_like_evaluate(params):
    d = params.n_features
    masks = np.random.default_rng(0).random((70, d)) < 0.3  # 70: a padded last chunk
    masks[0] = False
    cache = jax.jit(inc.caches_of_masks)(params, jnp.asarray(masks))
    np.testing.assert_allclose(
        np.asarray(score_v(params, cache, jnp.asarray(masks))),
        np.asarray(R.evaluate_jit(params, masks)["reward"]),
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
                R.predict_classes(params.proxy, R.component_scores(params.proxy, c.logdet, c.quad))
            )
            for c in (cache, want)
        ]
        flipped += int((pred[0] != pred[1]).sum())
    assert flipped <= 1  # a row whose class scores tie within rounding may flip; measured 0
