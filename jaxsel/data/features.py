"""The 17 slice features of Table 3, vectorized over slices, and the 6 noise features."""

from __future__ import annotations

import numpy as np
from scipy import signal as sps

REAL_FEATURES = (
    "mean",
    "std",
    "max",
    "min",
    "l2_norm",
    "energy",
    "kurtosis",
    "skewness",
    "mean_abs",
    "autocorr_lag1",
    "autocorr_lag2",
    "autocorr_lag3",
    "mean_power_freq",
    "median_freq",
    "total_power",
    "max_psd",
    "zero_crossing_rate",
)

NOISE_FEATURES = (
    "noise_random_gaussian",
    "noise_random_uniform",
    "noise_perturbed_std",
    "noise_perturbed_total_power",
    "noise_time_shuffled_max",
    "noise_time_shuffled_mean_power_freq",
)

# Which real feature each perturbation / shift noise column is built from.
_PERTURBED = {"noise_perturbed_std": "std", "noise_perturbed_total_power": "total_power"}
_SHUFFLED = {
    "noise_time_shuffled_max": "max",
    "noise_time_shuffled_mean_power_freq": "mean_power_freq",
}


def slice_starts(n_samples: int, length: int = 32, stride: int | None = None) -> np.ndarray:
    """Start indices of the slices that fit in ``n_samples`` (non-overlapping by default)."""
    stride = length if stride is None else stride
    if length < 4:
        raise ValueError(f"slice length must be at least 4 samples, got {length}")
    if stride < 1:
        raise ValueError(f"slice stride must be positive, got {stride}")
    if n_samples < length:
        return np.zeros(0, dtype=np.int64)
    return np.arange(0, n_samples - length + 1, stride, dtype=np.int64)


def make_slices(x: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """(n_slices, length) view-copy of a 1-D signal at the given starts."""
    return x[starts[:, None] + np.arange(length)[None, :]]


def slice_features(slices: np.ndarray, fs: float) -> np.ndarray:
    """(n, L) slices → (n, 17) features in REAL_FEATURES order, float64.

    Degenerate (constant) slices get 0 for the shape statistics, the autocorrelations and the
    spectral frequencies, where the textbook formulas divide by zero.
    """
    x = np.asarray(slices, dtype=np.float64)
    n, length = x.shape
    mean = x.mean(axis=1)
    centred = x - mean[:, None]
    var = (centred**2).mean(axis=1)
    std = np.sqrt(var)
    flat = var <= 1e-24 * np.maximum(1.0, mean**2)
    safe_var = np.where(flat, 1.0, var)
    skew = np.where(flat, 0.0, (centred**3).mean(axis=1) / safe_var**1.5)
    kurt = np.where(flat, 0.0, (centred**4).mean(axis=1) / safe_var**2 - 3.0)
    energy = (x**2).sum(axis=1)
    denom = np.where(flat, 1.0, (centred**2).sum(axis=1))
    acs = [
        np.where(flat, 0.0, (centred[:, :-lag] * centred[:, lag:]).sum(axis=1) / denom)
        for lag in (1, 2, 3)
    ]
    freqs, psd = sps.periodogram(x, fs=fs, window="boxcar", detrend="constant", axis=1)
    total = psd.sum(axis=1)
    no_power = total <= 0
    safe_total = np.where(no_power, 1.0, total)
    mpf = np.where(no_power, 0.0, (psd * freqs[None, :]).sum(axis=1) / safe_total)
    cum = np.cumsum(psd, axis=1)
    median_idx = np.argmax(cum >= 0.5 * total[:, None], axis=1)
    mdf = np.where(no_power, 0.0, freqs[median_idx])
    df = freqs[1] - freqs[0]
    signs = np.signbit(centred)
    zcr = (signs[:, 1:] != signs[:, :-1]).sum(axis=1) / (length - 1)
    zcr = np.where(flat, 0.0, zcr)
    cols = [
        mean,
        std,
        x.max(axis=1),
        x.min(axis=1),
        np.sqrt(energy),
        energy,
        kurt,
        skew,
        np.abs(x).mean(axis=1),
        *acs,
        mpf,
        mdf,
        total * df,
        psd.max(axis=1),
        zcr,
    ]
    return np.stack(cols, axis=1)


def noise_features(
    real: np.ndarray,
    train_rows: np.ndarray,
    seed: int,
    perturb_scale: float = 3.0,
) -> np.ndarray:
    """(n, 6) noise columns in NOISE_FEATURES order, from the (n, 17) real feature matrix.

    - random: pure noise, independent of everything;
    - perturbed: a real feature plus Gaussian noise of ``perturb_scale`` × its train-split std
      (correlated with the signal, but worse than the original);
    - shuffled in time: a real feature with its rows permuted across all recordings, within
      each side of the split (the marginal distribution, no alignment with labels or runs).
      Shuffling only within a run would not do: the run's marginal still identifies its
      operating condition (load), which helps a classifier jointly with the real features;
      a fixed circular shift stays informative too, as the states follow a fixed order.
    """
    rng = np.random.default_rng([seed, 17])
    n = real.shape[0]
    idx = {name: i for i, name in enumerate(REAL_FEATURES)}
    out = np.empty((n, len(NOISE_FEATURES)))
    out[:, 0] = rng.standard_normal(n)
    out[:, 1] = rng.uniform(-np.sqrt(3.0), np.sqrt(3.0), n)
    for j, name in enumerate(NOISE_FEATURES[2:4], start=2):
        col = real[:, idx[_PERTURBED[name]]]
        scale = perturb_scale * (col[train_rows].std() if np.any(train_rows) else col.std())
        out[:, j] = col + rng.normal(0.0, max(scale, 1e-12), n)
    for j, name in enumerate(NOISE_FEATURES[4:6], start=4):
        col = real[:, idx[_SHUFFLED[name]]]
        shuffled = np.empty(n)
        for side in (train_rows, ~train_rows):
            rows = np.flatnonzero(side)
            shuffled[rows] = col[rows][rng.permutation(len(rows))]
        out[:, j] = shuffled
    return out
