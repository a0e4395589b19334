"""The proxy→RF map of the classification score, refitted between training chunks.

    cls ≈ f(raw) + g(n) + GP(m)

``f`` is isotonic in the proxy's metric score (or, given its soft accuracies — the mean
posterior probability of the true class, ``RewardConfig.soft_map`` — and ``MIN_SOFT_ROWS``
judged subsets, in those), ``g`` isotonic in the subset size (fitted jointly by backfitting),
and, from ``MIN_GP_ROWS`` RF-scored masks on, a Gaussian-process residual over them
(rational-quadratic kernel of the Hamming distance, hyperparameters by marginal likelihood)
corrects what neither sees: which features a forest can use that the Gaussian proxy
undervalues, and the reverse. Far from every scored mask the GP term decays to zero, so the
map extrapolates like the two additive curves.

Why the size curve: on random subsets the forest's score saturates with the subset size (robot
data: 0.60 at 6 features, 0.69 at 23) while the proxy's keeps rising, so a single map of the raw
score ranks large subsets wrongly once the count penalty is added. On 500 random robot subsets
with 150 calibration subsets, Spearman of the composite rewards: 0.57 with f alone, 0.74 with
f + g (both offline), 0.84 with the GP term (``benchmarks/bench_reward.py --only agreement``;
these with f of the metric score). Why soft accuracy: it ranks subsets like the forest more
than the argmax metrics do (Spearman with the RF's classification score 0.931 vs 0.887), and
the fitted map's agreement rises with it (``bench_reward.py --only agreement --calibration
150,500,1000``): 150 → 0.858 (0.824 with the metric score), 500 → 0.908 (0.871), 1,000 with
capacity 1,024 → 0.922 (0.898).

Everything lives in fixed-shape arrays (knots, and ``capacity`` GP rows padded with zero
weights), so a refitted map swaps into the jitted reward without recompiling.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxsel.reward.config import CAPACITY  # GP rows: RF-scored masks the residual remembers

N_KNOTS = 16  # knots of the raw-score curve
MAX_COUNT_KNOTS = 64  # knots of the size curve (every size when d < 64)


class Calibration(struct.PyTreeNode):
    """f(raw) + g(n) + GP(m) + bias; see the module docstring."""

    knots_x: jnp.ndarray  # (N_KNOTS,)
    knots_y: jnp.ndarray  # (N_KNOTS,)
    count_x: jnp.ndarray  # (K,) subset sizes 0..d
    count_y: jnp.ndarray  # (K,)
    gp_masks: jnp.ndarray  # (capacity, d) float 0/1
    gp_sq_norms: jnp.ndarray  # (capacity,) |m|²
    gp_weights: jnp.ndarray  # (capacity,) 0 on padding rows
    gp_kernel: jnp.ndarray  # (d + 1,) the kernel at Hamming distance 0..d (a table: exact,
    # and a gather is cheaper per env step than a power per GP row)
    bias: jnp.ndarray  # ()
    reads_soft: jnp.ndarray  # () 1.0 if f reads soft accuracy, 0.0 the metric score (identity)

    @classmethod
    def identity(cls, d: int, capacity: int = CAPACITY):
        k = np.linspace(0.0, 1.0, N_KNOTS)
        count_x = count_knots(d)
        return as_calibration(
            k,
            k,
            count_x,
            np.zeros_like(count_x),
            np.zeros((capacity, d)),
            np.zeros(capacity),
            kernel=np.zeros(d + 1),
            bias=0.0,
            reads_soft=0.0,
        )


def _map_input(cal: Calibration, raw_cls, soft):
    """What ``f`` reads: the metric score, or (a fitted map) the proxy's soft accuracy."""
    if soft is None:
        return raw_cls
    return jnp.where(cal.reads_soft > 0, soft, raw_cls)


def apply(cal: Calibration, raw_cls, m, soft=None):
    """Calibrated classification score of raw metric scores (...,) and soft accuracies
    (...,) for float masks (..., d). Without ``soft`` only a map fitted on metric scores
    applies (the identity, or one fitted on fewer than ``MIN_SOFT_ROWS`` subsets)."""
    n = m.sum(-1)
    raw_cls = _map_input(cal, raw_cls, soft)
    dot = jnp.einsum("...d,sd->...s", m, cal.gp_masks)
    hamming = jnp.round(n[..., None] + cal.gp_sq_norms - 2.0 * dot).astype(jnp.int32)
    gp = cal.gp_kernel[jnp.clip(hamming, 0, cal.gp_kernel.shape[0] - 1)] @ cal.gp_weights
    return (
        knot_interp(raw_cls, cal.knots_x, cal.knots_y)
        + knot_interp(n, cal.count_x, cal.count_y)
        + gp
        + cal.bias
    )


def knot_interp(x, xp, fp):
    """``jnp.interp(x, xp, fp)`` (the same formula, so the same floats) with the knot found by
    comparing against every knot, not by ``searchsorted``'s default binary search: a handful of
    knots, and the search's unrolled steps were a tenth of the training program's kernels."""
    i = jnp.clip(jnp.searchsorted(xp, x, side="right", method="compare_all"), 1, len(xp) - 1)
    df = fp[i] - fp[i - 1]
    dx = xp[i] - xp[i - 1]
    delta = x - xp[i - 1]
    dx0 = jnp.abs(dx) <= np.spacing(np.finfo(xp.dtype).eps)
    f = jnp.where(dx0, fp[i - 1], fp[i - 1] + (delta / jnp.where(dx0, 1, dx)) * df)
    f = jnp.where(x < xp[0], fp[0], f)
    return jnp.where(x > xp[-1], fp[-1], f)


def apply_np(cal: Calibration, raw_cls, masks, soft=None) -> np.ndarray:
    """Host (float64) twin of :func:`apply`, for numpy reward implementations."""
    if soft is None and float(cal.reads_soft) != 0.0:
        raise ValueError("this map reads soft accuracy: pass soft=")
    raw_cls = soft if float(cal.reads_soft) > 0 else raw_cls
    m = np.asarray(masks, np.float64)
    n = m.sum(-1)
    gm = np.asarray(cal.gp_masks, np.float64)
    hamming = np.rint(n[..., None] + np.asarray(cal.gp_sq_norms, np.float64) - 2.0 * m @ gm.T)
    table = np.asarray(cal.gp_kernel, np.float64)
    gp = table[np.clip(hamming.astype(int), 0, len(table) - 1)] @ np.asarray(
        cal.gp_weights, np.float64
    )
    return (
        np.interp(raw_cls, np.asarray(cal.knots_x), np.asarray(cal.knots_y))
        + np.interp(n, np.asarray(cal.count_x), np.asarray(cal.count_y))
        + gp
        + float(cal.bias)
    )


def count_knots(d: int) -> np.ndarray:
    """Sizes at which the size curve is tabulated."""
    return np.linspace(0.0, float(d), min(d + 1, MAX_COUNT_KNOTS))


def as_calibration(knots_x, knots_y, count_x, count_y, gp_masks, weights, kernel, bias, reads_soft):
    """A ``Calibration`` of float32 arrays from the fitted pieces."""
    f32 = lambda a: jnp.asarray(a, dtype=jnp.float32)  # noqa: E731
    gp_masks = np.asarray(gp_masks, np.float64)
    return Calibration(
        knots_x=f32(knots_x),
        knots_y=f32(knots_y),
        count_x=f32(count_x),
        count_y=f32(count_y),
        gp_masks=f32(gp_masks),
        gp_sq_norms=f32(gp_masks.sum(1)),
        gp_weights=f32(weights),
        gp_kernel=f32(kernel),
        bias=f32(bias),
        reads_soft=f32(reads_soft),
    )
