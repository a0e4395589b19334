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

import warnings

import jax.numpy as jnp
import numpy as np
from flax import struct
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, RationalQuadratic, WhiteKernel
from sklearn.isotonic import IsotonicRegression
from sklearn.model_selection import KFold

N_KNOTS = 16  # knots of the raw-score curve
MAX_COUNT_KNOTS = 64  # knots of the size curve (every size when d < 64)
CAPACITY = 512  # GP rows: RF-scored masks the residual remembers
BACKFIT_ROUNDS = 10
MIN_SIZE_CURVE_ROWS = 20
# Fewer judged masks than this and the GP residual is left out: on the 12 of a default run its
# length scale went to its 0.1 bound (it interpolated single masks, a bump the policy can chase);
# agent seeds 0-3 of the default run with it off there: mean RF reward 0.6625 vs 0.6616.
MIN_GP_ROWS = 20
# Fewer judged masks than this and f keeps reading the metric score the reward is defined on:
# on a default run's 6-12 visited subsets, f of soft accuracy gave agent seeds 0-3 RF rewards
# 0.6539/0.6663/0.6664/0.6663 (the default seed 0 worst of all runs measured) against
# 0.6626/0.6588/0.6663/0.6626 with the metric score; from 150 random subsets on it agrees better.
MIN_SOFT_ROWS = 20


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
        count_x = _count_knots(d)
        return _as_calibration(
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
        jnp.interp(raw_cls, cal.knots_x, cal.knots_y)
        + jnp.interp(n, cal.count_x, cal.count_y)
        + gp
        + cal.bias
    )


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


def fit(
    raw, masks, target, capacity: int = CAPACITY, seed: int = 0, soft=None
) -> tuple[Calibration, dict]:
    """Fit the map from the proxy's metric scores ``raw`` (S,) of bool ``masks`` (S, d) to the
    RF's classification scores ``target`` (S,). Given the proxy's soft accuracies ``soft``
    (S,) and at least ``MIN_SOFT_ROWS`` subsets, ``f`` is fitted on those instead (and the map
    reads them when applied). Returns the map and a few facts about the fit."""
    soft_input = soft is not None and len(np.asarray(soft)) >= MIN_SOFT_ROWS
    raw = np.asarray(soft if soft_input else raw, np.float64)
    target = np.asarray(target, np.float64)
    masks = np.asarray(masks, bool)
    d = masks.shape[1]
    n = masks.sum(1).astype(np.float64)
    with_size = _size_curve_helps(raw, n, target, seed)
    iso_raw, iso_n = backfit(raw, n, target, with_size)
    f_raw = iso_raw.predict(raw)
    f_n = iso_n.predict(n) if with_size else np.zeros_like(raw)
    knots_x, knots_y = _raw_curve_knots(iso_raw, raw)
    count_x = _count_knots(d)
    residual = target - f_raw - f_n
    rows = _gp_rows(target, capacity, seed)
    gp_masks, weights = np.zeros((capacity, d)), np.zeros(capacity)
    kernel_table, bias = np.zeros(d + 1), 0.0
    info = {"size_curve": with_size, "gp_rows": 0, "map_input": "soft" if soft_input else "metric"}
    if len(rows) >= MIN_GP_ROWS and residual[rows].std() > 1e-9:
        kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RationalQuadratic(
            2.0, 1.0, (0.1, 1e3), (1e-3, 1e3)
        ) + WhiteKernel(0.1, (1e-6, 1e1))
        # y standardized here rather than by ``normalize_y``, so the map reads only the fitted
        # GP's public attributes (``alpha_``, ``kernel_``'s parameters).
        y = residual[rows]
        bias, y_std = float(y.mean()), float(y.std())
        gp = GaussianProcessRegressor(kernel)
        with warnings.catch_warnings():  # a bound reached is an answer here, not a failure
            warnings.simplefilter("ignore", ConvergenceWarning)
            gp.fit(masks[rows].astype(np.float64), (y - bias) / y_std)
        fitted = gp.kernel_.get_params()
        scale = float(fitted["k1__k1__constant_value"])
        length = float(fitted["k1__k2__length_scale"])
        power = float(fitted["k1__k2__alpha"])
        gp_masks[: len(rows)] = masks[rows]
        weights[: len(rows)] = gp.alpha_ * y_std * scale
        hamming = np.arange(d + 1, dtype=np.float64)
        kernel_table = (1.0 + hamming / (2.0 * power * length**2)) ** -power  # |a - b|² = Hamming
        info |= {
            "gp_rows": int(len(rows)),
            "gp_amplitude": float(scale),
            "gp_length_scale": length,
            "gp_power": power,
            "gp_noise": float(fitted["k2__noise_level"]),
        }
    cal = _as_calibration(
        knots_x,
        knots_y,
        count_x,
        iso_n.predict(count_x) if with_size else np.zeros_like(count_x),
        gp_masks,
        weights,
        kernel=kernel_table,
        bias=bias,
        reads_soft=1.0 if soft_input else 0.0,
    )
    return cal, info


def backfit(raw, n, target, with_size: bool = True):
    """The additive isotonic curves f(raw) + g(n) ≈ target, by backfitting; ``(f, None)``
    without the size curve. Both increase: a map fitted on a few visited subsets must not
    teach the policy that a better proxy score or one more feature is worse in itself."""
    f_n = np.zeros_like(target)
    iso_raw = iso_n = None
    for _ in range(BACKFIT_ROUNDS if with_size else 1):
        iso_raw = IsotonicRegression(out_of_bounds="clip").fit(raw, target - f_n)
        if with_size:
            iso_n = IsotonicRegression(out_of_bounds="clip").fit(n, target - iso_raw.predict(raw))
            f_n = iso_n.predict(n)
    return iso_raw, iso_n


def _size_curve_helps(raw, n, target, seed: int) -> bool:
    """Whether adding the size curve lowers the 5-fold cross-validated squared error (it
    needs a spread of sizes; subsets visited late in training are often all one size)."""
    if len(raw) < MIN_SIZE_CURVE_ROWS or len(np.unique(n)) < 3:
        return False
    folds = KFold(5, shuffle=True, random_state=seed).split(raw)
    err = np.zeros(2)
    for tr, te in folds:
        for k, with_size in enumerate((False, True)):
            f, g = backfit(raw[tr], n[tr], target[tr], with_size)
            pred = f.predict(raw[te]) + (g.predict(n[te]) if with_size else 0.0)
            err[k] += ((pred - target[te]) ** 2).sum()
    return bool(err[1] < err[0])


def _raw_curve_knots(iso_raw, raw):
    """Knots of f: the isotonic curve on the scores seen, continued with slope 1 past both ends
    of the score's range [0, 1]. Clamping there instead made every subset scored below the ones
    visited so far equal, and the policy, seeing no gain in features, collapsed to 2–3."""
    lo, hi = float(raw.min()), float(raw.max())
    hi = hi if hi > lo else lo + 1e-6
    inner = np.linspace(lo, hi, N_KNOTS - 2)
    y = iso_raw.predict(inner)
    x = np.concatenate([[min(0.0, lo - 1.0)], inner, [max(1.0, hi + 1.0)]])
    y = np.concatenate([[y[0] - (lo - x[0])], y, [y[-1] + (x[-1] - hi)]])
    return x, y


def _count_knots(d: int) -> np.ndarray:
    return np.linspace(0.0, float(d), min(d + 1, MAX_COUNT_KNOTS))


def _gp_rows(target, capacity: int, seed: int) -> np.ndarray:
    """All rows if they fit; else the best half by RF score (where selection looks) and a
    seeded random half of the rest."""
    s = len(target)
    if s <= capacity:
        return np.arange(s)
    order = np.argsort(-target, kind="stable")
    top, rest = order[: capacity // 2], order[capacity // 2 :]
    rng = np.random.default_rng([seed, 29])
    return np.sort(np.concatenate([top, rng.choice(rest, capacity - len(top), replace=False)]))


def _as_calibration(
    knots_x, knots_y, count_x, count_y, gp_masks, weights, kernel, bias, reads_soft
):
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
