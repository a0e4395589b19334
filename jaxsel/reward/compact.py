"""The proxy on small subsets of wide data: gather the chosen block, invert only K × K.

The batch proxy (``jaxsel.reward.proxy``) restricts each d × d component covariance to the
chosen block and inverts all of it: O(G·d³) per subset whatever the subset's size, about 8
subsets/s at d = 512. A subset of k ≤ K features needs only its block, padded to K with the
identity (which adds nothing to a log-determinant or a quadratic form): O(G·(K³ + n·K²)).
The d subsets one flip away share that block's inverse P: dropping chosen feature j is the
rank-1 downdate

    logdet ← logdet + log P_jj,  quad_n ← quad_n − (z_n·P_·j)² / P_jj

and adding unchosen feature j the Schur complement of ``jaxsel.reward.incremental``
(u = P Σ_Sj, s = Σ_jj − Σ_jSᵀ u, quad_n ← quad_n + (z_n·u − z_nj)² / s), all d of them in
O(G·n·K·d) together, where d batch evaluations would cost O(G·d⁴).

Used wherever d > ``MIN_D``: on the host every subset is scored with a K from its size
(``bucket``), up to K = d (one Cholesky, still far cheaper than the sweep); in the env, random
starts are capped to ``block_size(d)`` features (``cap_features``) so their caches come from
blocks of that size. The results agree with the batch proxy to float32 rounding. Batches
are vmapped (one batched factorization), not looped: Cholesky factors and triangular solves
inside a ``lax.map`` loop twice left XLA's CPU thread pool waiting forever.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import cho_solve, solve_triangular

from jaxsel.reward.composite import RewardParams, score_metrics
from jaxsel.reward.proxy import ProxyModel, class_scores, component_scores, metrics_of_scores

MIN_D = 64  # at or below, the batch proxy's unrolled sweeps are as fast


def block_size(d: int) -> int:
    """K for d features: the power of two ≥ d/4 (64 at least), or 0 where d ≤ ``MIN_D``."""
    if d <= MIN_D:
        return 0
    return min(d, max(64, 1 << (max(d // 4, 1) - 1).bit_length()))


def bucket(counts, d: int) -> np.ndarray:
    """Host side: the K each subset of ``counts`` features is scored with, the power of two
    ≥ its count (64 at least, d at most); 0 (the batch proxy) where d ≤ ``MIN_D``. A subset
    always lands in the same bucket, so its reward does not depend on the call it came in."""
    counts = np.asarray(counts)
    if d <= MIN_D:
        return np.zeros(counts.shape, int)
    k = np.maximum(counts, 64)
    return np.minimum(d, 1 << np.ceil(np.log2(k)).astype(int))


def cap_features(key, mask, K: int):
    """The (d,) bool ``mask`` with at most ``K`` of its features: a uniformly random K of them
    where it holds more."""
    score = jnp.where(mask, jax.random.uniform(key, mask.shape), 2.0)
    return mask & (score <= jnp.sort(score)[K - 1])


def block_index(mask, K: int):
    """(d,) bool → (K,) indices, the chosen features first in order (then unchosen ones as
    padding), and (K,) bool, which of them are chosen."""
    idx = jnp.argsort(~mask, stable=True)[:K]
    return idx, jnp.arange(K) < mask.sum()


def block_parts(proxy: ProxyModel, idx, valid, with_prec: bool = True):
    """One subset's block: per component the precision P (G, K, K), zero on padding (None
    unless ``with_prec``), the log-determinant (G,), the centred validation rows on the block
    z (G, n, K), zero on padding, and their quadratic forms (G, n)."""
    vv = valid[:, None] & valid[None, :]
    K = idx.shape[0]
    cov = jnp.where(vv, proxy.covs[:, idx[:, None], idx[None, :]], jnp.eye(K, dtype=jnp.float32))
    chol = jnp.linalg.cholesky(cov)
    logdet = 2.0 * jnp.log(jnp.diagonal(chol, axis1=-2, axis2=-1)).sum(-1)
    z = proxy.z_val[:, :, idx] * valid  # (G, n, K)
    w = solve_triangular(chol, jnp.swapaxes(z, 1, 2), lower=True)  # (G, K, n)
    quad = (w * w).sum(1)
    if not with_prec:
        return None, logdet, z, quad
    eye = jnp.broadcast_to(jnp.eye(K, dtype=jnp.float32), cov.shape)
    prec = cho_solve((chol, True), eye) * vv
    return prec, logdet, z, quad


def _reward(params: RewardParams, logdet, quad, masks, with_soft: bool = False):
    """Composite rewards of (B, d) masks from per-mask log-determinants (G, B) and quadratic
    forms (G, B, n)."""
    p = params.proxy
    s = class_scores(p, component_scores(p, logdet, quad))
    metrics, soft = metrics_of_scores(p, s, with_soft or params.soft_map)
    return score_metrics(params, metrics, soft, masks.astype(jnp.float32))


def evaluate(params: RewardParams, masks, K: int, with_soft: bool = False):
    """``composite.evaluate`` of (B, d) masks of at most ``K`` features each, by their blocks."""
    masks = jnp.asarray(masks, bool)

    def one(mask):
        _, logdet, _, quad = block_parts(params.proxy, *block_index(mask, K), with_prec=False)
        return logdet, quad

    logdet, quad = jax.vmap(one)(masks)  # (B, G), (B, G, n)
    return _reward(params, logdet.T, jnp.swapaxes(quad, 0, 1), masks, with_soft)


evaluate_jit = jax.jit(evaluate, static_argnames=("K", "with_soft"))


def neighbour_rewards(params: RewardParams, mask, K: int):
    """(d,) calibrated rewards of the subsets one flip from the (d,) bool ``mask`` (feature j
    dropped where chosen, added where not), and ``mask``'s own reward; ``mask`` holds at most
    ``K`` features."""
    p = params.proxy
    d = mask.shape[0]
    idx, valid = block_index(mask, K)
    prec, logdet, z, quad = block_parts(p, idx, valid)
    # drops, in block positions
    zp = jnp.einsum("gnk,gkl->gnl", z, prec)
    p_kk = jnp.where(valid, jnp.diagonal(prec, axis1=-2, axis2=-1), 1.0)
    drop_logdet = logdet[:, None] + jnp.log(p_kk)  # (G, K)
    drop_quad = quad[:, :, None] - zp * zp / p_kk[:, None, :]  # (G, n, K)
    # adds, in feature positions
    cov_sd = p.covs[:, idx, :] * valid[None, :, None]  # (G, K, d)
    u = jnp.einsum("gkl,gld->gkd", prec, cov_sd)
    s = jnp.diagonal(p.covs, axis1=-2, axis2=-1) - (cov_sd * u).sum(1)  # (G, d)
    s = jnp.where(mask[None], 1.0, jnp.maximum(s, 1e-12))
    r = jnp.einsum("gnk,gkd->gnd", z, u) - p.z_val
    add_logdet = logdet[:, None] + jnp.log(s)
    add_quad = quad[:, :, None] + r * r / s[:, None, :]
    # each flip from its branch; padding positions point at unchosen features, which the add
    # branch overwrites
    logdet_n = jnp.where(mask[None], add_logdet.at[:, idx].set(drop_logdet), add_logdet)
    quad_n = jnp.where(mask[None, None], add_quad.at[:, :, idx].set(drop_quad), add_quad)
    flips = mask[None] ^ jnp.eye(d, dtype=bool)
    out = _reward(params, logdet_n, jnp.swapaxes(quad_n, 1, 2), flips)["reward"]
    own = _reward(params, logdet[:, None], quad[:, None], mask[None])["reward"][0]
    return out, own


neighbours_jit = jax.jit(
    lambda params, masks, K: jax.vmap(neighbour_rewards, in_axes=(None, 0, None))(params, masks, K),
    static_argnames="K",
)
