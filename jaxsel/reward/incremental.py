"""The proxy's state of one subset, grown one feature at a time: the env's per-step reward.

The environment only ever adds one feature, so instead of re-inverting every component
covariance (O(G·d³) per step, plus O(G·n·d²) for the validation rows' quadratic forms) it
carries, per component g, the precision of the chosen block ``prec`` (zero elsewhere), its
log-determinant and the validation rows' quadratic forms. Adding feature j is a rank-1
(Schur complement) update:

    u = P Σ_{·j},  s = Σ_jj − Σ_{j·} u,  v = u − e_j
    P ← P + v vᵀ / s,  logdet ← logdet + log s,  quad_n ← quad_n + (z_n · v)² / s

which is O(G·(d² + n·d)) per step. A cache built from a mask (``caches_of_masks``) uses the
batch proxy's own sweep inverses, so reset states agree with ``reward.evaluate`` exactly (on
wide data, the chosen block's inverse, ``jaxsel.reward.compact``, to float32 rounding); after
rank-1 steps they agree to float32 rounding (a validation row whose class scores tie within
rounding can flip its prediction: measured in ``tests/test_incremental.py``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxsel.reward import compact
from jaxsel.reward.composite import RewardParams, score_class_scores
from jaxsel.reward.proxy import chunk_size, class_scores, component_scores, proxy_parts


class ProxyCache(struct.PyTreeNode):
    prec: jnp.ndarray  # (G, d, d) inverse of the chosen block's covariance, zero elsewhere
    logdet: jnp.ndarray  # (G,)
    quad: jnp.ndarray  # (G, n_val) z_nᵀ P z_n of the centred validation rows


def empty_cache(params: RewardParams) -> ProxyCache:
    G, n, d = params.proxy.z_val.shape
    return ProxyCache(
        prec=jnp.zeros((G, d, d), jnp.float32),
        logdet=jnp.zeros(G, jnp.float32),
        quad=jnp.zeros((G, n), jnp.float32),
    )


def caches_of_masks(params: RewardParams, masks, max_features: int | None = None) -> ProxyCache:
    """Caches of (B, d) masks (leading B axis). Where the caller knows (static) that no mask
    holds more than ``max_features`` and that fits ``compact.block_size(d)`` (wide data), from
    the blocks' inverses; else from the batch proxy's sweep inverses, in cache-sized chunks."""
    K = compact.block_size(params.n_features)
    if K and max_features is not None and max_features <= K:
        return _block_caches(params, jnp.asarray(masks, bool), K)
    return _sweep_caches(params, masks)


def _block_caches(params: RewardParams, masks, K: int) -> ProxyCache:
    """Dense caches of masks of at most ``K`` features: each block's precision scattered
    into d × d."""
    d = params.n_features

    def one(mask):
        idx, valid = compact.block_index(mask, K)
        prec, logdet, _, quad = compact.block_parts(params.proxy, idx, valid)
        full = jnp.zeros((prec.shape[0], d, d), jnp.float32)
        full = full.at[:, idx[:, None], idx[None, :]].set(prec)
        return ProxyCache(prec=full, logdet=logdet, quad=quad)

    return jax.vmap(one)(masks)  # vmapped: see ``compact`` on factorizations in a loop


def _sweep_caches(params: RewardParams, masks) -> ProxyCache:
    m = jnp.asarray(masks, jnp.float32)
    B, d = m.shape
    chunk = min(B, chunk_size(d, params.proxy.covs.shape[0]))
    pad = (-B) % chunk
    mp = jnp.concatenate([m, jnp.zeros((pad, d), m.dtype)]) if pad else m

    def parts(x):
        prec, logdet, quad = proxy_parts(params.proxy, x)
        return ProxyCache(
            prec=jnp.transpose(prec, (3, 2, 0, 1)),
            logdet=logdet.T,
            quad=jnp.transpose(quad, (1, 0, 2)),
        )

    out = jax.lax.map(parts, mp.reshape(-1, chunk, d))
    return jax.tree_util.tree_map(lambda a: a.reshape(-1, *a.shape[2:])[:B], out)


def _schur_step(params: RewardParams, u, j, active):
    """Given u = P·Σ_·j, the new precision direction v, log s and 1/s (0 where inactive), and
    the validation rows' projections r = z·v: the part both cache layouts share."""
    p = params.proxy
    d = p.covs.shape[-1]
    s = p.covs[:, j, j] - jnp.einsum("ga,ga->g", p.covs[:, :, j], u)
    s = jnp.where(active, jnp.maximum(s, 1e-12), 1.0)  # a chosen j (a no-op) gives s = 0
    inv_s = jnp.where(active, 1.0 / s, 0.0)
    v = u - jax.nn.one_hot(j, d, dtype=u.dtype)[None]
    r = jnp.einsum("gd,gnd->gn", v, p.z_val)  # this operand order: 6× faster under vmap
    return v, jnp.log(s), inv_s, r


def add_feature(params: RewardParams, cache: ProxyCache, j, active=True) -> ProxyCache:
    """The cache after adding feature ``j`` (not chosen yet); unchanged where ``active`` is
    False (a scaled update rather than a select, so XLA fuses it into one pass over ``prec``)."""
    u = jnp.einsum("gab,gb->ga", cache.prec, params.proxy.covs[:, :, j])  # zero off the block
    v, log_s, inv_s, r = _schur_step(params, u, j, active)
    return ProxyCache(
        prec=cache.prec + v[:, :, None] * (v * inv_s[:, None])[:, None, :],
        logdet=cache.logdet + log_s,
        quad=cache.quad + r * r * inv_s[:, None],
    )


class FactorCache(struct.PyTreeNode):
    """The same state with the precision kept as its rank-1 terms, P = Σ_t v_t v_tᵀ / s_t:
    K·d floats per component instead of d², for episodes that add at most K features to the
    empty set (``EnvParams.cache_kind``). Unused rows are zero and count nowhere."""

    v: jnp.ndarray  # (G, K, d)
    inv_s: jnp.ndarray  # (G, K) 1/s_t, zero for unused rows
    count: jnp.ndarray  # () int32, rows in use
    logdet: jnp.ndarray  # (G,)
    quad: jnp.ndarray  # (G, n_val)


def empty_factor_cache(params: RewardParams, capacity: int) -> FactorCache:
    G, n, d = params.proxy.z_val.shape
    return FactorCache(
        v=jnp.zeros((G, capacity, d), jnp.float32),
        inv_s=jnp.zeros((G, capacity), jnp.float32),
        count=jnp.zeros((), jnp.int32),
        logdet=jnp.zeros(G, jnp.float32),
        quad=jnp.zeros((G, n), jnp.float32),
    )


def add_feature_factored(params: RewardParams, cache: FactorCache, j, active=True):
    """``add_feature`` on a ``FactorCache``: u = Σ_t v_t (v_t·Σ_·j) / s_t, then a new row."""
    col = params.proxy.covs[:, :, j]  # (G, d)
    w = jnp.einsum("gkd,gd->gk", cache.v, col) * cache.inv_s
    u = jnp.einsum("gk,gkd->gd", w, cache.v)
    active = active & (cache.count < cache.v.shape[1])  # full: a defined no-op
    v, log_s, inv_s, r = _schur_step(params, u, j, active)
    k = jnp.minimum(cache.count, cache.v.shape[1] - 1)
    row = jnp.where(active, v, cache.v[:, k])
    return FactorCache(
        v=jax.lax.dynamic_update_slice_in_dim(cache.v, row[:, None], k, axis=1),
        inv_s=jax.lax.dynamic_update_slice_in_dim(
            cache.inv_s, jnp.where(active, inv_s, cache.inv_s[:, k])[:, None], k, axis=1
        ),
        count=cache.count + active.astype(jnp.int32),
        logdet=cache.logdet + log_s,
        quad=cache.quad + r * r * inv_s[:, None],
    )


def score(params: RewardParams, cache: ProxyCache | FactorCache, mask):
    """Calibrated composite reward of the (d,) bool ``mask`` whose cache this is."""
    g = component_scores(params.proxy, cache.logdet, cache.quad)  # (G, n)
    s = class_scores(params.proxy, g)[:, None]  # (C, 1, n)
    return score_class_scores(params, s, mask.astype(jnp.float32)[None])["reward"][0]
