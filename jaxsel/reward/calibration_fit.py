"""Fitting the proxy→RF map (``jaxsel.reward.calibration``) on RF-judged subsets: isotonic
curves by backfitting, the size curve kept where cross-validation says it helps, and a
Gaussian-process residual from enough judged subsets on."""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, RationalQuadratic, WhiteKernel
from sklearn.isotonic import IsotonicRegression
from sklearn.model_selection import KFold

from jaxsel.reward.calibration import CAPACITY, N_KNOTS, Calibration, as_calibration, count_knots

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
    count_x = count_knots(d)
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
    cal = as_calibration(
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
