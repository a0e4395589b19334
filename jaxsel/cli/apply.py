"""``python -m jaxsel.apply --mask mask.json --data X.csv --out Y.csv``: keep the selected columns.

Columns are matched by name. The table must hold every candidate feature the mask was trained
on. The training table's target and group columns, as mask.json records them, are carried over
when the table has them; other non-feature columns (a run id, a timestamp) are carried with
``--keep``. A table with columns the mask does not know, or missing one of its features, is
refused rather than silently misaligned. ``--k K`` keeps the columns of the mask's front
point of K features instead (a mask from ``python -m jaxsel.train --front``).
"""

from __future__ import annotations

from jaxsel.cli.common import ArgumentParser, cli_main
from jaxsel.data import read_columns
from jaxsel.io.export import at_front_point, load_mask
from jaxsel.io.tables import select_columns, write_columns_csv


@cli_main(flags={"keep": "--keep", "k": "--k"})
def main(argv=None):
    ap = ArgumentParser(prog="python -m jaxsel.apply", description=__doc__.splitlines()[0])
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
    ap.add_argument(
        "--k",
        type=int,
        help="take the point of K features from the mask's front (a run with --front)",
    )
    args = ap.parse_args(argv)
    doc = load_mask(args.mask)
    if args.k is not None:
        doc = at_front_point(doc, args.k, f"mask file {args.mask}")
    cols = read_columns(args.data)
    keep = [k.strip() for k in args.keep.split(",") if k.strip()]
    picked = select_columns(doc, cols, keep)
    n = write_columns_csv(args.out, picked)
    carried = [c for c in picked if c not in doc["selected"]]
    also = f" (and {', '.join(carried)})" if carried else ""
    print(f"wrote {args.out}: {n} rows × {len(doc['selected'])} selected features{also}")


if __name__ == "__main__":
    main()
