"""``python -m jaxsel.apply --mask mask.json --data X.csv --out Y.csv``: keep the selected columns.

Columns are matched by name. The table must hold every candidate feature the mask was trained
on. The training table's target and group columns, as mask.json records them, are carried over
when the table has them; other non-feature columns (a run id, a timestamp) are carried with
``--keep``. A table with columns the mask does not know, or missing one of its features, is
refused rather than silently misaligned.
"""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path

import numpy as np

from jaxsel.data import read_columns
from jaxsel.errors import JaxselError, cli_main
from jaxsel.io.atomic import atomic_path
from jaxsel.io.export import load_mask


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
        raise JaxselError(f"--keep column(s) not in the table: {', '.join(unknown_keep)}")
    known = set(known_columns(doc))
    carried = [c for c in columns if c in known and c not in keep and c not in names]
    extra = [c for c in columns if c not in names and c not in keep and c not in known]
    if extra:
        raise JaxselError(
            f"the table has columns the mask does not know: {', '.join(extra[:5])} (list non-feature columns with --keep)"
        )
    return {k: columns[k] for k in (*keep, *carried)} | {n: columns[n] for n in doc["selected"]}


@cli_main
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m jaxsel.apply", description=__doc__.splitlines()[0])
    ap.add_argument("--mask", required=True, help="mask.json written by jaxsel.train")
    ap.add_argument(
        "--data", required=True, help="feature table (CSV or NPZ) with the mask's feature columns"
    )
    ap.add_argument("--out", required=True, help="output CSV with only the selected columns")
    ap.add_argument(
        "--keep",
        default="",
        help="comma-separated non-feature columns to carry over (e.g. run,timestamp); the "
        "training table's target and group columns are carried without it",
    )
    args = ap.parse_args(argv)
    doc = load_mask(args.mask)
    cols = read_columns(args.data)
    keep = [k.strip() for k in args.keep.split(",") if k.strip()]
    picked = select_columns(doc, cols, keep)
    n = len(next(iter(cols.values())))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(picked))
    values = [np.asarray(v).astype(str) for v in picked.values()]
    for i in range(n):
        w.writerow([v[i] for v in values])
    with atomic_path(Path(args.out), suffix=".csv") as tmp:
        tmp.write_text(buf.getvalue())
    carried = [c for c in picked if c not in doc["selected"]]
    also = f" (and {', '.join(carried)})" if carried else ""
    print(f"wrote {args.out}: {n} rows × {len(doc['selected'])} selected features{also}")


if __name__ == "__main__":
    main()
