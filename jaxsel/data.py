"""Dataset: the feature table with labels, groups and a leak-free train/test split.

Three ways in: the simulated robot (``robot_dataset``), a raw signal log (``load_signals`` →
``dataset_from_signals``) and a ready feature table (``load_table``). Splits are by runs or by
contiguous blocks of slices, stratified on the block's label, so no stretch of signal lands on
both sides; normalization and noise-feature statistics are fitted on the train side only.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
from pathlib import Path

import numpy as np
from scipy import signal as sps

from jaxsel import features as feat
from jaxsel.errors import JaxselError


@dataclasses.dataclass(frozen=True)
class Dataset:
    """Feature rows with labels, names, groups and the train/test split."""

    X: np.ndarray  # (n, d) float32
    y: np.ndarray  # (n,) int32, 0..n_classes-1
    feature_names: tuple
    class_names: tuple
    run: np.ndarray  # (n,) recording id
    block: np.ndarray  # (n,) id of the contiguous stretch a row belongs to (unique overall)
    condition: np.ndarray  # (n,) operating-condition id (0 when unknown)
    is_test: np.ndarray  # (n,) bool
    meta: dict = dataclasses.field(default_factory=dict)

    @property
    def n_features(self) -> int:
        return self.X.shape[1]

    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    def rows(self, mask) -> Dataset:
        mask = np.asarray(mask)
        return dataclasses.replace(
            self,
            X=self.X[mask],
            y=self.y[mask],
            run=self.run[mask],
            block=self.block[mask],
            condition=self.condition[mask],
            is_test=self.is_test[mask],
        )

    def train(self) -> Dataset:
        return self.rows(~self.is_test)

    def test(self) -> Dataset:
        return self.rows(self.is_test)

    def columns(self, names) -> Dataset:
        """Keep the named feature columns, in the given order."""
        index = {n: i for i, n in enumerate(self.feature_names)}
        missing = [n for n in names if n not in index]
        if missing:
            raise JaxselError(f"features not in the dataset: {', '.join(missing)}")
        cols = [index[n] for n in names]
        return dataclasses.replace(self, X=self.X[:, cols], feature_names=tuple(names))

    def fingerprint(self) -> dict:
        """sha256 over the table, labels, names and split: identifies the data a mask came from."""
        h = hashlib.sha256()
        for arr in (self.X, self.y, self.is_test):
            h.update(np.ascontiguousarray(arr).tobytes())
        h.update("\x1f".join(self.feature_names).encode())
        h.update("\x1f".join(self.class_names).encode())
        return {
            "sha256": h.hexdigest(),
            "shape": [int(s) for s in self.X.shape],
            "classes": list(self.class_names),
            "n_train": int((~self.is_test).sum()),
            "n_test": int(self.is_test.sum()),
        }


# --------------------------------------------------------------------------- validation


def validate(ds: Dataset) -> Dataset:
    """Raise a one-line JaxselError for data no selector can learn from."""
    if ds.X.ndim != 2:
        raise JaxselError(f"feature table must be 2-D (rows × features), got shape {ds.X.shape}")
    n, d = ds.X.shape
    if d == 0:
        raise JaxselError("feature table has no feature columns")
    if n == 0:
        raise JaxselError("feature table has no rows")
    if len(ds.feature_names) != d or len(set(ds.feature_names)) != d:
        raise JaxselError("feature names must be unique and one per column")
    bad = ~np.isfinite(ds.X)
    if bad.any():
        col = ds.feature_names[int(np.flatnonzero(bad.any(axis=0))[0])]
        raise JaxselError(
            f"feature column '{col}' holds NaN or inf values ({int(bad.sum())} cells)"
        )
    train_X = ds.X[~ds.is_test]
    if len(train_X):
        flat = np.flatnonzero(train_X.max(axis=0) == train_X.min(axis=0))
        if len(flat):
            names = ", ".join(f"'{ds.feature_names[i]}'" for i in flat[:3])
            raise JaxselError(f"feature column {names} is constant on the training rows; drop it")
    classes = np.unique(ds.y)
    if len(classes) < 2:
        raise JaxselError(f"need at least 2 classes, found {len(classes)}")
    for side, rows in (("train", ~ds.is_test), ("test", ds.is_test)):
        missing = sorted(set(range(ds.n_classes)) - set(np.unique(ds.y[rows]).tolist()))
        if missing:
            names = ", ".join(ds.class_names[m] for m in missing)
            raise JaxselError(
                f"the {side} split has no rows of class {names}; use more data or another split"
            )
    return ds


def from_arrays(
    X, y, block=None, feature_names=None, class_names=None, test_size=0.3, block_rows=20, seed=0
) -> Dataset:
    """A Dataset from in-memory arrays (y already coded 0..C−1). Without ``block`` ids, rows
    are taken in time order and cut into consecutive blocks of ``block_rows``."""
    X = np.asarray(X, np.float32)
    y = np.asarray(y, np.int32)
    n = len(y)
    block = (
        np.arange(n, dtype=np.int64) // max(1, block_rows)
        if block is None
        else np.asarray(block, np.int64)
    )
    return Dataset(
        X=X,
        y=y,
        feature_names=tuple(feature_names or (f"f{i}" for i in range(X.shape[1]))),
        class_names=tuple(class_names or (str(c) for c in range(int(y.max()) + 1))),
        run=np.zeros(n, np.int64),
        block=block,
        condition=np.zeros(n, np.int64),
        is_test=block_split(y, block, test_size, seed),
    )


# --------------------------------------------------------------------------- splitting


def block_split(y, blocks, test_size: float = 0.3, seed: int = 0) -> np.ndarray:
    """Boolean is_test: whole blocks go to test, stratified by each block's majority label.

    Every label's blocks are shuffled and taken into the test side until ``test_size`` of that
    label's rows are there, so each class lands on both sides whenever it has two blocks.
    """
    if not 0.0 < test_size < 1.0:
        raise JaxselError(f"test size must be between 0 and 1, got {test_size}")
    y = np.asarray(y)
    blocks = np.asarray(blocks)
    rng = np.random.default_rng([seed, 7])
    uniq, inverse, counts = np.unique(blocks, return_inverse=True, return_counts=True)
    majority = np.array([np.bincount(y[inverse == b]).argmax() for b in range(len(uniq))])
    test_blocks = np.zeros(len(uniq), dtype=bool)
    for label in np.unique(majority):
        members = rng.permutation(np.flatnonzero(majority == label))
        if len(members) < 2:
            continue
        target = test_size * counts[members].sum()
        taken = np.cumsum(counts[members])
        n_take = int(np.clip(np.searchsorted(taken, target) + 1, 1, len(members) - 1))
        test_blocks[members[:n_take]] = True
    return test_blocks[inverse]


def contiguous_blocks(run, block_rows: int) -> np.ndarray:
    """Block id per row: consecutive runs of ``block_rows`` rows inside each run."""
    run = np.asarray(run)
    out = np.empty(len(run), dtype=np.int64)
    next_id = 0
    for r in np.unique(run):
        rows = np.flatnonzero(run == r)
        out[rows] = next_id + np.arange(len(rows)) // block_rows
        next_id = out[rows].max() + 1
    return out


# --------------------------------------------------------------------------- raw signals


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

    def channel_groups(self) -> list[tuple[str, list[int]]]:
        """3-axis groups become one magnitude signal each; a lone channel stays itself.

        Channels are grouped by their name minus the trailing axis letter (ax, ay, az → a;
        gyro_x, gyro_y, gyro_z → gyro); a group of exactly three becomes its magnitude.
        """
        groups: dict[str, list[int]] = {}
        for i, name in enumerate(self.channels):
            stem = name[:-1].rstrip("_") if name[-1:].lower() in "xyz" and len(name) > 1 else name
            groups.setdefault(stem or name, []).append(i)
        out = []
        for stem, idx in groups.items():
            if len(idx) == 3:
                out.append((stem, idx))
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
) -> Dataset:
    """Magnitude → Butterworth low-pass → split → normalize (train) → slices → features.

    ``test_salt_pepper`` > 0 corrupts the raw test-side signal with that fraction of
    salt-and-pepper samples (robustness experiments): the split, the normalization and the
    noise-feature statistics stay those of the clean training signal.
    """
    if split not in ("block", "run"):
        raise JaxselError(f"split must be 'block' or 'run', got '{split}'")
    if not 0 <= test_salt_pepper < 1:
        raise JaxselError(f"salt-and-pepper fraction must lie in [0, 1), got {test_salt_pepper}")
    fs = log.sample_rate_hz
    if not fs > 0:
        raise JaxselError(f"sample rate must be positive, got {fs}")
    groups = log.channel_groups()
    sos = None
    if cutoff_hz is not None:
        if not 0 < cutoff_hz < fs / 2:
            raise JaxselError(f"low-pass cutoff {cutoff_hz} Hz must lie in (0, {fs / 2}) Hz")
        sos = sps.butter(filter_order, cutoff_hz, btype="low", fs=fs, output="sos")
    per_run = []  # (run, condition, [signal per group], slice starts, labels, [noisy signal])
    for sig, lab, run, cond in zip(
        log.signals, log.labels, log.run_ids, log.conditions, strict=True
    ):
        if len(sig) < slice_len:
            raise JaxselError(
                f"recording {run} has {len(sig)} samples, fewer than one slice of {slice_len}"
            )
        chans = _channel_signals(sig, groups)
        if test_salt_pepper > 0:
            rng = np.random.default_rng([seed, 977, int(run)])
            noisy = _channel_signals(salt_and_pepper(sig, test_salt_pepper, rng), groups)
        else:
            noisy = chans
        starts = feat.slice_starts(len(sig), slice_len, stride)
        win = make_label_windows(lab, starts, slice_len)
        keep = win >= 0  # slices that straddle a label change are dropped, as in §4.1
        per_run.append((run, cond, chans, starts[keep], win[keep], noisy))
    run_col = np.concatenate([np.full(len(p[3]), p[0]) for p in per_run])
    cond_col = np.concatenate([np.full(len(p[3]), p[1]) for p in per_run])
    y = np.concatenate([p[4] for p in per_run]).astype(np.int32)
    if split == "run":
        block = run_col.astype(np.int64)
    else:
        block = contiguous_blocks(run_col, block_slices)
    is_test = block_split(y, block, test_size, seed)
    # Slices per group, low-passed after the split; then normalization from the train slices.
    slices, noisy_slices, offset = [[] for _ in groups], [[] for _ in groups], 0
    for _, _, chans, starts, _, noisy in per_run:
        side = is_test[offset : offset + len(starts)]
        offset += len(starts)
        for g, sl in enumerate(_filtered_slices(chans, starts, side, slice_len, sos)):
            slices[g].append(sl)
        if test_salt_pepper > 0:
            for g, sl in enumerate(_filtered_slices(noisy, starts, side, slice_len, sos)):
                noisy_slices[g].append(sl)
    slices = [np.concatenate(s) for s in slices]
    blocks_of_features = []
    for g in range(len(groups)):
        train_samples = slices[g][~is_test]
        mu = train_samples.mean() if len(train_samples) else 0.0
        sd = (
            np.sqrt(max(float((train_samples**2).mean() - mu**2), 1e-24))
            if len(train_samples)
            else 1.0
        )
        clean = feat.slice_features((slices[g] - mu) / sd, fs)
        if test_salt_pepper > 0:
            noisy_features = feat.slice_features((np.concatenate(noisy_slices[g]) - mu) / sd, fs)
            clean = np.where(is_test[:, None], noisy_features, clean)
        blocks_of_features.append(clean)
    names: list[str] = []
    cols = []
    multi = len(groups) > 1
    for (gname, _), real in zip(groups, blocks_of_features, strict=True):
        prefix = f"{gname}_" if multi else ""
        names += [prefix + n for n in feat.REAL_FEATURES]
        cols.append(real)
        if noise:
            names += [prefix + n for n in feat.NOISE_FEATURES]
            cols.append(feat.noise_features(real, ~is_test, seed))
    X = np.concatenate(cols, axis=1).astype(np.float32)
    ds = Dataset(
        X=X,
        y=y,
        feature_names=tuple(names),
        class_names=tuple(log.class_names),
        run=run_col.astype(np.int64),
        block=block,
        condition=cond_col.astype(np.int64),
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


# --------------------------------------------------------------------------- file readers


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    """Columns of a headed CSV as string arrays; clear errors for empty or ragged files."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise JaxselError(f"file not found: {path}") from None
    except (UnicodeDecodeError, IsADirectoryError) as exc:
        raise JaxselError(f"cannot read {path} as text CSV: {exc.__class__.__name__}") from None
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if r]
    if not rows:
        raise JaxselError(f"{path} is empty")
    header = [h.strip() for h in rows[0]]
    if len(rows) < 2:
        raise JaxselError(f"{path} has a header but no data rows")
    if len(set(header)) != len(header):
        raise JaxselError(f"{path} has duplicate column names")
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise JaxselError(
                f"{path} line {i} has {len(r)} fields, the header has {len(header)} (truncated or ragged file?)"
            )
    body = np.array(rows[1:], dtype=object)
    return {h: body[:, j] for j, h in enumerate(header)}


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        # Our own handle: np.load leaves the file open when a broken archive fails to parse.
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise JaxselError(f"file not found: {path}") from None
    except Exception as exc:  # zipfile/pickle errors: a truncated or foreign file
        raise JaxselError(f"cannot read {path} as NPZ ({exc.__class__.__name__}: {exc})") from None


def read_columns(path) -> dict[str, np.ndarray]:
    """Named columns of a CSV or NPZ table."""
    path = Path(path)
    if not path.exists():
        raise JaxselError(f"file not found: {path}")
    if path.suffix.lower() == ".npz":
        cols = _read_npz(path)
        if not cols:
            raise JaxselError(f"{path} holds no arrays")
        return cols
    return _read_csv(path)


def _numeric(name, values, path) -> np.ndarray:
    try:
        out = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        bad = next(v for v in values if not _is_float(v))
        raise JaxselError(f"column '{name}' in {path} holds a non-numeric value: {bad!r}") from None
    if out.ndim != 1:
        raise JaxselError(f"column '{name}' in {path} must be 1-D, got shape {out.shape}")
    return out


def _is_float(v) -> bool:
    try:
        float(v)
        return True
    except (TypeError, ValueError):
        return False


def _encode_labels(values) -> tuple[np.ndarray, tuple]:
    """Integer codes and class names; numeric labels sort numerically."""
    vals = np.asarray(values)
    if all(_is_float(v) for v in vals):
        nums = vals.astype(np.float64)
        uniq = np.unique(nums)
        names = tuple(str(int(u)) if float(u).is_integer() else str(u) for u in uniq)
        return np.searchsorted(uniq, nums).astype(np.int32), names
    strs = vals.astype(str)
    uniq = np.unique(strs)
    return np.searchsorted(uniq, strs).astype(np.int32), tuple(uniq.tolist())


def _require(cols, name, path, role):
    if name not in cols:
        raise JaxselError(
            f"{role} column '{name}' not in {path} (columns: {', '.join(list(cols)[:12])})"
        )
    return cols[name]


def load_table(
    path,
    target: str = "label",
    group: str | None = None,
    test_size: float = 0.3,
    block_rows: int = 50,
    seed: int = 0,
) -> Dataset:
    """A ready feature table (CSV/NPZ): every numeric column but target/group is a feature.

    With ``group`` (a run or recording id) the split keeps each group on one side; without it,
    consecutive blocks of ``block_rows`` rows (time order) are the units of the split.
    """
    path = Path(path)
    cols = read_columns(path)
    y_raw = _require(cols, target, path, "target")
    y, class_names = _encode_labels(y_raw)
    if group is not None:
        g_raw = _require(cols, group, path, "group")
        run, _ = _encode_labels(g_raw)
        block = run.astype(np.int64)
    else:
        run = np.zeros(len(y), dtype=np.int64)
        block = contiguous_blocks(run, block_rows)
    names = [c for c in cols if c not in (target, group)]
    if not names:
        raise JaxselError(f"{path} has no feature columns besides '{target}'")
    X = np.stack([_numeric(c, cols[c], path) for c in names], axis=1)
    if len(np.unique(y)) < 2:
        raise JaxselError(f"target column '{target}' has only one class; need at least 2")
    if len(y) < 2 * len(class_names):
        raise JaxselError(
            f"{len(y)} rows are too few for {len(class_names)} classes (need 2 per class)"
        )
    is_test = block_split(y, block, test_size, seed)
    ds = Dataset(
        X=X.astype(np.float32),
        y=y,
        feature_names=tuple(names),
        class_names=class_names,
        run=run.astype(np.int64),
        block=block,
        condition=np.zeros(len(y), dtype=np.int64),
        is_test=is_test,
        meta={"source": str(path), "target": target, "group": group},
    )
    return validate(ds)


def load_signals(
    path,
    label: str = "label",
    run: str = "run",
    sample_rate_hz: float | None = None,
    condition: str | None = None,
    channels: list | None = None,
) -> SignalLog:
    """A raw log: CSV/NPZ long table (one row a sample) or a ``jaxsel.simulate`` NPZ."""
    path = Path(path)
    cols = read_columns(path)
    if "signals" in cols and np.ndim(cols["signals"]) == 3:
        sim = dict(cols)
        if sample_rate_hz is not None:
            sim["sample_rate_hz"] = sample_rate_hz
        return signal_log_from_simulation(sim)
    if sample_rate_hz is None:
        raise JaxselError("a raw signal log needs its sampling rate (--sample-rate)")
    lab_raw = _require(cols, label, path, "label")
    run_raw = _require(cols, run, path, "run")
    skip = {label, run, condition}
    chan_names = channels or [c for c in cols if c not in skip]
    if not chan_names:
        raise JaxselError(f"{path} has no signal channel columns")
    for c in chan_names:
        _require(cols, c, path, "channel")
    sig = np.stack([_numeric(c, cols[c], path) for c in chan_names], axis=1)
    if not np.isfinite(sig).all():
        raise JaxselError(f"signal columns in {path} hold NaN or inf values")
    y, class_names = _encode_labels(lab_raw)
    if len(class_names) < 2:
        raise JaxselError(f"label column '{label}' has only one class; need at least 2")
    run_codes, _ = _encode_labels(run_raw)
    cond_codes = (
        _encode_labels(cols[condition])[0] if condition else np.zeros(len(y), dtype=np.int32)
    )
    signals, labels, run_ids, conds = [], [], [], []
    for r in np.unique(run_codes):
        rows = np.flatnonzero(run_codes == r)  # sample order within a run is file order
        signals.append(sig[rows])
        labels.append(y[rows].astype(np.int64))
        run_ids.append(int(r))
        conds.append(int(cond_codes[rows[0]]))
    return SignalLog(
        signals=signals,
        labels=labels,
        run_ids=np.array(run_ids),
        conditions=np.array(conds),
        channels=tuple(chan_names),
        class_names=class_names,
        sample_rate_hz=float(sample_rate_hz),
    )


# --------------------------------------------------------------------------- the robot


_ROBOT_CACHE: dict = {}


def parse_loads(spec: str | None) -> tuple | None:
    """'1+2+3' or '1,2,3' → (1.0, 2.0, 3.0); None → all loads."""
    if spec is None or spec == "all":
        return None
    try:
        return tuple(float(p) for p in spec.replace("+", ",").split(",") if p.strip())
    except ValueError:
        raise JaxselError(f"conditions must be loads in kg like '1+2+3', got '{spec}'") from None


def robot_dataset(loads=None, seed: int = 0, params=None, **kwargs) -> Dataset:
    """The simulated robot's 23-feature dataset, for the given loads (kg; None = all)."""
    from jaxsel import sim

    params = params or sim.RobotParams()
    key = (seed, params)
    if key not in _ROBOT_CACHE:
        _ROBOT_CACHE[key] = sim.simulate(seed, params)
    raw = _ROBOT_CACHE[key]
    keep = np.ones(len(raw["run"]), dtype=bool)
    if loads is not None:
        unknown = sorted(set(loads) - set(params.loads_kg))
        if unknown:
            raise JaxselError(
                f"no simulated load of {unknown} kg; loads are {list(params.loads_kg)}"
            )
        keep = np.isin(raw["load_kg"], np.asarray(loads, dtype=np.float32))
    per_run = ("signals", "labels", "run", "condition", "load_kg", "wall_angle_deg")
    sub = {k: (v[keep] if k in per_run else v) for k, v in raw.items()}
    ds = dataset_from_signals(signal_log_from_simulation(sub), seed=seed, **kwargs)
    meta = dict(ds.meta, source="robot", loads_kg=list(loads or params.loads_kg), sim_seed=seed)
    return dataclasses.replace(ds, meta=meta)
