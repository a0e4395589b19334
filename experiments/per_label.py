"""Fig 11: per-label CNN-LSTM F-score (Safe / Potential Hazard / Hazard) for each selector.

Reuses Table 4's runs (the same masks and classifier seeds, from the score cache) for one
load combination, default all four loads; computes whatever is missing. Grouped bars: PPO
and every classic selector at PPO's size k (``--own-k``: at each selector's own size), error
bars the std over seeds. Writes ``per_label.png`` and ``per_label.md``.

    python experiments/per_label.py [--quick] [--combo 1+2+3+5] [--own-k]
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common as C  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from table4 import rows_for  # noqa: E402

from jaxsel.io.atomic import atomic_path, write_text  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    C.add_mode_arguments(ap)
    C.add_combo_argument(ap)
    ap.add_argument("--own-k", action="store_true", help="selectors at their own best size")
    args = ap.parse_args(argv)
    mode, results = C.mode_from_args(args)
    combo = C.combo_from_args(args, mode)
    cache = C.ScoreCache(results / "cnn_scores.json")
    rows = rows_for(combo, mode, results, cache)
    tag = "(own k)" if args.own_k else "(PPO's k)"
    rows = [r for r in rows if r["method"] == "PPO" or tag in r["method"]]
    labels = list(rows[0]["reports"][0]["per_label_f"])
    fig, ax = plt.subplots(figsize=(9, 4))
    width = 0.8 / len(rows)
    table = io.StringIO()
    table.write(C.header() + "\n\n")
    table.write(
        f"Per-label CNN-LSTM F-score, {combo} kg, mean ± std over {len(mode.seeds)} seed(s).\n\n"
    )
    table.write(
        "| method | k | " + " | ".join(labels) + " |\n|---|---|" + "---|" * len(labels) + "\n"
    )
    for i, r in enumerate(rows):
        stats = [C.mean_std([rep["per_label_f"][lab] for rep in r["reports"]]) for lab in labels]
        means = [m for m, _ in stats]
        stds = [s for _, s in stats]
        x = np.arange(len(labels)) + (i - (len(rows) - 1) / 2) * width
        ax.bar(x, means, width, yerr=stds, capsize=2, label=f"{r['method']}")
        cells = " | ".join(f"{m:.4f} ± {s:.4f}" for m, s in stats)
        table.write(f"| {r['method']} | {r['k']} | {cells} |\n")
    ax.set_xticks(np.arange(len(labels)), labels)
    ax.set(ylabel="F-score", ylim=(0, 1), title=f"Per-label F-score, {combo} kg (CNN-LSTM)")
    ax.legend(fontsize=7, ncol=2, loc="lower right")
    with atomic_path(results / "per_label.png", suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)
    write_text(results / "per_label.md", table.getvalue())
    print(table.getvalue())
    print(f"wrote {results / 'per_label.png'}")


if __name__ == "__main__":
    main()
