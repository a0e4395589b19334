"""Tables in and out of the CLIs: a mask's columns of a feature table, a table written as CSV,
the simulated robot's raw signals as NPZ or CSV. Every file is written to a temp file and
renamed."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from jaxsel.errors import JaxselError
from jaxsel.io.atomic import atomic_path


def known_columns(doc: dict) -> list[str]:
    """The training table's non-feature columns that mask.json records: target and group."""
    meta = doc.get("config", {}).get("dataset_meta") or {}
    return [meta[k] for k in ("target", "group") if isinstance(meta.get(k), str)]


def select_columns(doc: dict, columns: dict, keep=()) -> dict:
    """The ``keep`` columns, the training table's target and group where the table has them,
    then the selected feature columns in mask order."""
    names = doc["feature_names"]
    missing = [n for n in names if n not in columns]
    if missing:
        shown = ", ".join(missing[:5]) + (" …" if len(missing) > 5 else "")
        raise JaxselError(f"the table lacks {len(missing)} of the mask's features: {shown}")
    unknown_keep = [k for k in keep if k not in columns]
    if unknown_keep:
        raise JaxselError(
            f"keep names column(s) not in the table: {', '.join(unknown_keep)}", "keep"
        )
    known = set(known_columns(doc))
    carried = [c for c in columns if c in known and c not in keep and c not in names]
    extra = [c for c in columns if c not in names and c not in keep and c not in known]
    if extra:
        raise JaxselError(
            f"the table has columns the mask does not know: {', '.join(extra[:5])} (name "
            "the non-feature columns to keep)"
        )
    return {k: columns[k] for k in (*keep, *carried)} | {n: columns[n] for n in doc["selected"]}


def write_columns_csv(path, columns: dict) -> int:
    """``columns`` (name → equal-length arrays) as a CSV with a header; returns the row count."""
    n = len(next(iter(columns.values())))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(columns))
    values = [np.asarray(v).astype(str) for v in columns.values()]
    for i in range(n):
        w.writerow([v[i] for v in values])
    with atomic_path(Path(path), suffix=".csv") as tmp:
        tmp.write_text(buf.getvalue())
    return n


def write_simulation_npz(path, data):
    """``jaxsel.data.sim.simulate``'s arrays as a compressed NPZ, written atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:  # a file object: savez adds no suffix
        np.savez_compressed(f, **data)


def write_simulation_csv(path, data):
    """``jaxsel.data.sim.simulate``'s signals as a long CSV (one row a sample, in time order
    within each run), the signal-log format ``--signals`` reads; written atomically."""
    n_runs, n, _ = data["signals"].shape
    per_run = {k: np.repeat(data[k], n) for k in ("run", "condition", "load_kg", "wall_angle_deg")}
    labels = np.asarray(data["class_names"])[data["labels"].reshape(-1)]
    sig = data["signals"].reshape(-1, 3)
    with atomic_path(path, suffix=".csv") as tmp, open(tmp, "w") as f:
        f.write("run,condition,load_kg,wall_angle_deg,label,ax,ay,az\n")
        for i in range(0, len(sig), 100_000):
            sl = slice(i, i + 100_000)
            rows = zip(
                per_run["run"][sl],
                per_run["condition"][sl],
                per_run["load_kg"][sl],
                per_run["wall_angle_deg"][sl],
                labels[sl],
                sig[sl, 0],
                sig[sl, 1],
                sig[sl, 2],
                strict=True,
            )
            f.writelines(
                f"{r},{c},{lo:g},{a:g},{lab},{x:.4f},{y:.4f},{z:.4f}\n"
                for r, c, lo, a, lab, x, y, z in rows
            )
