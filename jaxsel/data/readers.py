"""Readers of a feature table and of a raw signal log (CSV or NPZ), with one-line errors for
files that are empty, ragged, non-numeric or missing a named column.
"""

from __future__ import annotations

import csv
import difflib
import io
import warnings
from pathlib import Path

import numpy as np

from jaxsel.data.dataset import (
    TASKS,
    Dataset,
    block_split,
    resolve_split,
    split_units,
    target_strata,
    validate,
)
from jaxsel.data.signals import SignalLog, signal_log_from_simulation
from jaxsel.errors import JaxselError, JaxselWarning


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
        row, bad = next((i, v) for i, v in enumerate(values) if not _is_float(v))
        what = "an empty cell" if str(bad).strip() == "" else f"a non-numeric value: {bad!r}"
        raise JaxselError(f"column '{name}' in {path} holds {what} (data row {row + 1})") from None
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


MAX_LISTED = 12  # columns a missing-column message lists before it counts the rest
TARGET_NAMES = {"label", "labels", "target", "class", "y", "outcome", "species"}


def _require(cols, name, path, role):
    """``cols[name]``, or one line naming the near matches (``difflib``) and the columns,
    every one of them or the first ``MAX_LISTED`` and how many more."""
    if name in cols:
        return cols[name]
    names = list(cols)
    near = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
    near += [c for c in names if c.lower() == name.lower() and c not in near]
    if role == "target":
        near += [c for c in names if c.lower() in TARGET_NAMES and c not in near]
    hint = f"; did you mean {' or '.join(repr(c) for c in near)}?" if near else ""
    listed = ", ".join(names[:MAX_LISTED])
    if len(names) > MAX_LISTED:
        listed += f", … and {len(names) - MAX_LISTED} more"
    raise JaxselError(f"{role} column '{name}' not in {path}{hint} (columns: {listed})")


# A numeric target with more distinct values than this is taken for a regression target
# (``task="auto"``), and the run says so.
MAX_AUTO_CLASSES = 20


def infer_task(
    values, task: str = "auto", name: str = "target", hint: str = "--task classification"
) -> str:
    """``task`` as given, or for ``"auto"``: regression for a numeric target with more than
    ``MAX_AUTO_CLASSES`` distinct values (a one-line warning says so), else classification."""
    if task not in ("auto", *TASKS):
        raise JaxselError(f"task must be auto, classification or regression, got {task!r}", "task")
    vals = np.asarray(values)
    numeric = all(_is_float(v) for v in vals)
    if task == "regression" and not numeric:
        bad = next(v for v in vals if not _is_float(v))
        raise JaxselError(f"a regression target must be numeric; '{name}' holds {bad!r}")
    if task != "auto":
        return task
    n = len(np.unique(vals.astype(np.float64) if numeric else vals.astype(str)))
    if numeric and n > MAX_AUTO_CLASSES:
        warnings.warn(
            f"target '{name}' is numeric with {n} distinct values: selecting for regression "
            f"({hint} treats its values as classes)",
            JaxselWarning,
            stacklevel=2,
        )
        return "regression"
    return "classification"


def load_table(
    path,
    target: str = "label",
    group: str | None = None,
    test_size: float = 0.3,
    block_rows: int = 50,
    seed: int = 0,
    task: str = "auto",
    split: str = "auto",
) -> Dataset:
    """A ready feature table (CSV/NPZ): every numeric column but target/group is a feature.

    ``split``: the units the train/test split keeps whole (``dataset.SPLITS``): single rows,
    stratified by class (the default without ``group``: a table of independent rows); each
    ``group`` (a run or recording id; the default with it); or consecutive blocks of
    ``block_rows`` rows in file order (``"block"``: a time series, within each group where
    given). ``task``: classification, regression, or auto (``infer_task``).
    """
    path = Path(path)
    cols = read_columns(path)
    y_raw = _require(cols, target, path, "target")
    task = infer_task(y_raw, task, target)
    if task == "regression":
        y, class_names = _numeric(target, y_raw, path), ()
    else:
        y, class_names = _encode_labels(y_raw)
    split = resolve_split(split, group is not None)
    if group is not None:
        run = _encode_labels(_require(cols, group, path, "group"))[0].astype(np.int64)
    else:
        run = np.zeros(len(y), dtype=np.int64)
    block = split_units(split, len(y), None if group is None else run, block_rows)
    names = [c for c in cols if c not in (target, group)]
    if not names:
        raise JaxselError(f"{path} has no feature columns besides '{target}'")
    X = np.stack([_numeric(c, cols[c], path) for c in names], axis=1)
    if task == "classification":
        if len(np.unique(y)) < 2:
            raise JaxselError(f"target column '{target}' has only one class; need at least 2")
    ds = Dataset(
        X=X.astype(np.float32),
        y=y,
        feature_names=tuple(names),
        class_names=class_names,
        run=run.astype(np.int64),
        block=block,
        condition=np.zeros(len(y), dtype=np.int64),
        is_test=block_split(target_strata(y, task), block, test_size, seed),
        meta={"source": str(path), "target": target, "group": group}
        | {"split": split, "test_size": test_size}
        | ({"task": task} if task == "regression" else {}),
        task=task,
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
        raise JaxselError(
            "sample_rate_hz: a raw signal log needs its sampling rate", "sample_rate_hz"
        )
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
