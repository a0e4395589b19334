"""Raw recordings → the feature table: magnitude, low-pass, slices, split, normalization,
features (paper §4.1). The low-pass and the normalization see only their own side of the
split; noise-feature statistics come from the train side.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import signal as sps

from jaxsel.data import features as feat
from jaxsel.data.dataset import Dataset, block_split, contiguous_blocks, validate
from jaxsel.errors import JaxselError

AXES = ("magnitude", "separate", "both")


@dataclasses.dataclass(frozen=True)
class SignalLog:
    """Raw recordings: per run a (n_samples, n_channels) array and per-sample labels."""

    signals: list  # list of (n_i, c) float arrays
    labels: list  # list of (n_i,) int arrays
    run_ids: np.ndarray
    conditions: np.ndarray
    channels: tuple
    class_names: tuple
    sample_rate_hz: float

    def channel_groups(self, axes: str = "magnitude") -> list[tuple[str, list[int]]]:
        """3-axis groups become one magnitude signal each; a lone channel stays itself.

        Channels are grouped by their name minus the trailing axis letter (ax, ay, az → a;
        gyro_x, gyro_y, gyro_z → gyro); a group of exactly three becomes its magnitude.
        ``axes="separate"``: every channel is a signal of its own; ``"both"``: the magnitude
        and then each of its axes.
        """
        if axes not in AXES:
            raise JaxselError(f"axes must be one of {', '.join(AXES)}, got {axes!r}")
        if axes == "separate":
            return [(name, [i]) for i, name in enumerate(self.channels)]
        groups: dict[str, list[int]] = {}
        for i, name in enumerate(self.channels):
            stem = name[:-1].rstrip("_") if name[-1:].lower() in "xyz" and len(name) > 1 else name
            groups.setdefault(stem or name, []).append(i)
        out = []
        for stem, idx in groups.items():
            if len(idx) == 3:
                out.append((stem, idx))
                if axes == "both":
                    out.extend((self.channels[i], [i]) for i in idx)
            else:
                out.extend((self.channels[i], [i]) for i in idx)
        return out


def signal_log_from_simulation(sim: dict) -> SignalLog:
    n_runs = sim["signals"].shape[0]
    return SignalLog(
        signals=[sim["signals"][r] for r in range(n_runs)],
        labels=[sim["labels"][r].astype(np.int64) for r in range(n_runs)],
        run_ids=np.asarray(sim["run"]),
        conditions=np.asarray(sim["condition"]),
        channels=tuple(str(c) for c in sim["channels"]),
        class_names=tuple(str(c) for c in sim["class_names"]),
        sample_rate_hz=float(sim["sample_rate_hz"]),
    )


def dataset_from_signals(
    log: SignalLog,
    slice_len: int = 32,
    stride: int | None = None,
    cutoff_hz: float | None = 20.0,
    filter_order: int = 4,
    test_size: float = 0.3,
    split: str = "block",
    block_slices: int = 50,
    noise: bool = True,
    seed: int = 0,
    test_salt_pepper: float = 0.0,
    axes: str = "magnitude",
) -> Dataset:
    """Magnitude → slices → split → low-pass (each side on its own) → normalize (train) →
    features. ``axes="separate"``: each channel is its own signal, its columns named
    ``<channel>_<feature>`` (per-axis features, for feature groups by sensor axis); ``"both"``:
    the magnitude's columns and each axis's.

    ``test_salt_pepper`` > 0 corrupts the raw test-side signal with that fraction of
    salt-and-pepper samples (robustness experiments): the split, the normalization and the
    noise-feature statistics stay those of the clean training signal.
    """
    if split not in ("block", "run"):
        raise JaxselError(f"split must be 'block' or 'run', got '{split}'")
    if not 0 <= test_salt_pepper < 1:
        raise JaxselError(f"salt-and-pepper fraction must lie in [0, 1), got {test_salt_pepper}")
    fs = log.sample_rate_hz
    sos = _low_pass(fs, cutoff_hz, filter_order)
    groups = log.channel_groups(axes)
    runs = _sliced_runs(log, groups, slice_len, stride, seed, test_salt_pepper)
    run_col = np.concatenate([np.full(len(r.starts), r.run) for r in runs]).astype(np.int64)
    y = np.concatenate([r.labels for r in runs]).astype(np.int32)
    block = run_col if split == "run" else contiguous_blocks(run_col, block_slices)
    is_test = block_split(y, block, test_size, seed)
    slices = _group_slices(runs, is_test, slice_len, sos, noisy=False)
    noisy = _group_slices(runs, is_test, slice_len, sos, noisy=True) if test_salt_pepper else None
    names, cols = [], []
    for g, (gname, _) in enumerate(groups):
        real = _normalized_features(slices[g], None if noisy is None else noisy[g], is_test, fs)
        prefix = f"{gname}_" if len(groups) > 1 else ""
        names += [prefix + n for n in feat.REAL_FEATURES]
        cols.append(real)
        if noise:
            names += [prefix + n for n in feat.NOISE_FEATURES]
            cols.append(feat.noise_features(real, ~is_test, seed))
    ds = Dataset(
        X=np.concatenate(cols, axis=1).astype(np.float32),
        y=y,
        feature_names=tuple(names),
        class_names=tuple(log.class_names),
        run=run_col,
        block=block,
        condition=np.concatenate([np.full(len(r.starts), r.condition) for r in runs]),
        is_test=is_test,
        meta={
            "source": "signals",
            "sample_rate_hz": fs,
            "slice_len": slice_len,
            "stride": stride or slice_len,
            "cutoff_hz": cutoff_hz,
            "split": split,
            "signals": [g for g, _ in groups],
            "test_salt_pepper": test_salt_pepper,
        },
    )
    return validate(ds)


def _low_pass(fs: float, cutoff_hz: float | None, order: int):
    """The Butterworth low-pass's second-order sections, or None without a cutoff."""
    if not fs > 0:
        raise JaxselError(f"sample rate must be positive, got {fs}")
    if cutoff_hz is None:
        return None
    if not 0 < cutoff_hz < fs / 2:
        raise JaxselError(f"low-pass cutoff {cutoff_hz} Hz must lie in (0, {fs / 2}) Hz")
    return sps.butter(order, cutoff_hz, btype="low", fs=fs, output="sos")


@dataclasses.dataclass(frozen=True)
class _SlicedRun:
    run: int
    condition: int
    signals: list  # per channel group, the whole recording
    noisy: list  # the same with test-time salt-and-pepper (``signals`` when there is none)
    starts: np.ndarray  # kept slices' first samples
    labels: np.ndarray  # kept slices' labels


def _sliced_runs(log: SignalLog, groups, slice_len, stride, seed, salt_pepper) -> list:
    """Per recording: its group signals and the slices whose samples share one label."""
    runs = []
    for sig, lab, run, cond in zip(
        log.signals, log.labels, log.run_ids, log.conditions, strict=True
    ):
        if len(sig) < slice_len:
            raise JaxselError(
                f"recording {run} has {len(sig)} samples, fewer than one slice of {slice_len}"
            )
        chans = _channel_signals(sig, groups)
        noisy = chans
        if salt_pepper > 0:
            rng = np.random.default_rng([seed, 977, int(run)])
            noisy = _channel_signals(salt_and_pepper(sig, salt_pepper, rng), groups)
        starts = feat.slice_starts(len(sig), slice_len, stride)
        win = make_label_windows(lab, starts, slice_len)
        keep = win >= 0  # slices that straddle a label change are dropped, as in §4.1
        runs.append(_SlicedRun(int(run), int(cond), chans, noisy, starts[keep], win[keep]))
    return runs


def _group_slices(runs, is_test, slice_len: int, sos, noisy: bool) -> list:
    """Per channel group, every kept slice (n, slice_len), low-passed after the split."""
    per_run, offset = [], 0
    for r in runs:
        side = is_test[offset : offset + len(r.starts)]
        offset += len(r.starts)
        per_run.append(
            _filtered_slices(r.noisy if noisy else r.signals, r.starts, side, slice_len, sos)
        )
    return [np.concatenate([parts[g] for parts in per_run]) for g in range(len(per_run[0]))]


def _normalized_features(slices, noisy_slices, is_test, fs: float) -> np.ndarray:
    """The 17 features of z-normalized slices, the normalization fitted on the train slices;
    test rows from ``noisy_slices`` when given."""
    train = slices[~is_test]
    mu = train.mean() if len(train) else 0.0
    sd = np.sqrt(max(float((train**2).mean() - mu**2), 1e-24)) if len(train) else 1.0
    features = feat.slice_features((slices - mu) / sd, fs)
    if noisy_slices is not None:
        noisy = feat.slice_features((noisy_slices - mu) / sd, fs)
        features = np.where(is_test[:, None], noisy, features)
    return features


def _channel_signals(sig, groups) -> list:
    """Per channel group: its 3-axis magnitude, or the lone channel (pointwise, so it may run
    over the whole recording)."""
    return [
        np.linalg.norm(sig[:, idx], axis=1) if len(idx) == 3 else sig[:, idx[0]].astype(float)
        for _, idx in groups
    ]


def _filtered_slices(chans, starts, is_test, slice_len: int, sos) -> list:
    """Per channel group, the (n, slice_len) slices at ``starts``, each low-passed within its
    stretch of consecutive slices on one side of the split. A zero-phase filter reads samples
    on both sides of every point, so filtering whole recordings would let test samples shape
    the train slices next to them."""
    out = [np.empty((len(starts), slice_len)) for _ in chans]
    edges = np.flatnonzero(np.diff(is_test.astype(np.int8))) + 1
    for seg in np.split(np.arange(len(starts)), edges):
        if not len(seg):
            continue
        a, b = starts[seg[0]], starts[seg[-1]] + slice_len
        for g, s in enumerate(chans):
            x = s[a:b]
            if sos is not None:
                x = sps.sosfiltfilt(sos, x, padlen=min(3 * (2 * len(sos) + 1), len(x) - 1))
            out[g][seg] = feat.make_slices(x, starts[seg] - a, slice_len)
    return out


def salt_and_pepper(signal, fraction: float, rng) -> np.ndarray:
    """Replace ``fraction`` of each channel's samples, half by its maximum (salt), half by its
    minimum (pepper): the impulsive dropouts and spikes of the paper's §5.3 noise test."""
    sig = np.array(signal, dtype=np.float64, copy=True)
    n = len(sig)
    for c in range(sig.shape[1]):
        u = rng.random(n)
        sig[u < fraction / 2, c] = sig[:, c].max()
        sig[(u >= fraction / 2) & (u < fraction), c] = sig[:, c].min()
    return sig


def make_label_windows(labels, starts, length):
    """Label of each slice, or −1 where the slice straddles a label change."""
    win = labels[starts[:, None] + np.arange(length)[None, :]]
    same = (win == win[:, :1]).all(axis=1)
    return np.where(same, win[:, 0], -1)
