"""Each of the 17 features against a scipy/numpy reference, to 1e-5."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps
from scipy import stats

from jaxsel.data import features as F

FS = 100.0


def _slices(seed=0, n=64, length=32):
    rng = np.random.default_rng(seed)
    t = np.arange(length) / FS
    freq = rng.uniform(1, 40, (n, 1))
    return (
        np.sin(2 * np.pi * freq * t) * rng.uniform(0.5, 2, (n, 1))
        + 0.3 * rng.standard_normal((n, length))
        + rng.normal(0, 1, (n, 1))
    )


def _reference(x):
    """One slice's features, computed the textbook way."""
    centred = x - x.mean()
    full = np.correlate(centred, centred, mode="full")
    ac = [full[len(x) - 1 + k] / full[len(x) - 1] for k in (1, 2, 3)]
    f, p = sps.periodogram(x, fs=FS, window="boxcar", detrend="constant")
    cum = np.cumsum(p)
    mdf = f[np.searchsorted(cum, 0.5 * cum[-1])]
    zc = np.count_nonzero(np.diff(np.signbit(centred).astype(int))) / (len(x) - 1)
    return {
        "mean": np.mean(x),
        "std": np.std(x),
        "max": np.max(x),
        "min": np.min(x),
        "l2_norm": np.linalg.norm(x),
        "energy": np.sum(x**2),
        "kurtosis": stats.kurtosis(x, fisher=True, bias=True),
        "skewness": stats.skew(x, bias=True),
        "mean_abs": np.mean(np.abs(x)),
        "autocorr_lag1": ac[0],
        "autocorr_lag2": ac[1],
        "autocorr_lag3": ac[2],
        "mean_power_freq": np.sum(f * p) / np.sum(p),
        "median_freq": mdf,
        "total_power": np.sum(p) * (f[1] - f[0]),
        "max_psd": np.max(p),
        "zero_crossing_rate": zc,
    }


@pytest.mark.parametrize("name", F.REAL_FEATURES)
def test_feature_matches_reference(name):
    x = _slices()
    got = F.slice_features(x, FS)[:, F.REAL_FEATURES.index(name)]
    want = np.array([_reference(row)[name] for row in x])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_total_power_is_variance():
    """Parseval: the periodogram of the de-meaned slice integrates to its variance."""
    x = _slices(1)
    got = F.slice_features(x, FS)
    np.testing.assert_allclose(
        got[:, F.REAL_FEATURES.index("total_power")], np.var(x, axis=1), rtol=1e-6
    )


def test_spectral_features_of_a_pure_tone():
    """A tone on a frequency bin puts all its power there: mean power frequency, median
    frequency and the PSD's peak sit at it, whatever its amplitude and phase."""
    length = 32
    f0 = 5 * FS / length  # bin 5 of a 32-sample slice
    t = np.arange(length) / FS
    x = np.array([a * np.sin(2 * np.pi * f0 * t + ph) for a, ph in ((1.0, 0.0), (3.0, 1.0))])
    got = F.slice_features(x, FS)
    for name in ("mean_power_freq", "median_freq"):
        np.testing.assert_allclose(got[:, F.REAL_FEATURES.index(name)], f0, rtol=1e-6)
    # Parseval for a tone: all of the variance a²/2 in the one bin.
    np.testing.assert_allclose(got[:, F.REAL_FEATURES.index("total_power")], [0.5, 4.5], rtol=1e-6)


def test_constant_slice_is_finite():
    x = np.full((3, 32), 2.5)
    out = F.slice_features(x, FS)
    assert np.isfinite(out).all()
    assert out[0, F.REAL_FEATURES.index("mean")] == pytest.approx(2.5)
    assert out[0, F.REAL_FEATURES.index("kurtosis")] == 0.0


def test_slice_starts():
    np.testing.assert_array_equal(F.slice_starts(100, 32), [0, 32, 64])
    np.testing.assert_array_equal(F.slice_starts(100, 32, 16), [0, 16, 32, 48, 64])
    assert len(F.slice_starts(10, 32)) == 0
    with pytest.raises(ValueError, match="length"):
        F.slice_starts(100, 2)


def test_noise_features_named_and_uninformative():
    rng = np.random.default_rng(0)
    real = rng.standard_normal((400, 17))
    train = np.arange(400) < 280
    out = F.noise_features(real, train, seed=0)
    assert out.shape == (400, 6)
    assert all(n.startswith("noise_") for n in F.NOISE_FEATURES)
    # The time-shuffled columns keep each split side's values, in another order.
    col = real[:, F.REAL_FEATURES.index("max")]
    for side in (train, ~train):
        np.testing.assert_allclose(np.sort(out[side, 4]), np.sort(col[side]))
    assert abs(np.corrcoef(out[:, 4], col)[0, 1]) < 0.2
    # Perturbed columns correlate with their source, but only loosely.
    std = real[:, F.REAL_FEATURES.index("std")]
    assert 0.1 < np.corrcoef(out[:, 2], std)[0, 1] < 0.6
    np.testing.assert_array_equal(out, F.noise_features(real, train, seed=0))
