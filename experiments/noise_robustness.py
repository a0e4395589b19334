"""Fig 12: test accuracy under salt-and-pepper noise, 0 / 2 / 6 / 10 % of the raw samples.

Classifiers are trained on the clean signal; at test time the raw test-side recordings get
salt-and-pepper noise (half the corrupted samples set to the channel's maximum, half to its
minimum), then filtering, slicing and features are recomputed with the clean training
normalization. Every method's subset (PPO and the classic selectors at PPO's size k) is
scored by the CNN-LSTM (mean ± std over seeds) and by a RandomForest(100) fitted on the
clean training rows. Writes ``noise_robustness.png`` and ``noise_robustness.md``.

    python experiments/noise_robustness.py [--quick] [--combo 1+2+3+5]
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

from jaxsel.io.atomic import atomic_path, write_json, write_text  # noqa: E402
from jaxsel.search.heldout import heldout_metrics  # noqa: E402

LEVELS = (0.0, 0.02, 0.06, 0.10)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    C.add_mode_arguments(ap)
    C.add_combo_argument(ap)
    args = ap.parse_args(argv)
    mode, results = C.mode_from_args(args)
    combo = C.combo_from_args(args, mode)
    clean = C.dataset(combo)
    for p in LEVELS[1:]:
        noisy = C.dataset(combo, p)
        # The corruption touches the test side only; the training rows must be bit-identical.
        assert np.array_equal(noisy.X[~noisy.is_test], clean.X[~clean.is_test])
        assert np.array_equal(noisy.is_test, clean.is_test)
    ppo = C.ppo_mask(combo, mode, results)
    k = len(ppo["selected"])
    docs = {"PPO": ppo} | {
        label: doc
        for label, doc in C.selector_masks(combo, k, mode, results).items()
        if "(PPO's k)" in label
    }
    cache = C.ScoreCache(results / "cnn_scores.json")
    rows = []
    for label, doc in docs.items():
        reports = cache.scores(combo, doc["selected"], mode, noise=LEVELS)
        mask = np.asarray(doc["mask"], dtype=bool)
        for p in LEVELS:
            at = [r for r in reports if r["noise"] == p]
            rf = heldout_metrics(C.dataset(combo, p), mask, seed=0)
            rows.append(
                {
                    "method": label,
                    "noise": p,
                    "cnn_accuracy": C.mean_std([r["accuracy"] for r in at]),
                    "cnn_macro_f": C.mean_std([r["macro_f"] for r in at]),
                    "rf_accuracy": rf["accuracy"],
                    "rf_f1": rf["f1"],
                }
            )
            print(
                f"{label:16s} noise {p:4.0%}: CNN-LSTM acc {rows[-1]['cnn_accuracy'][0]:.4f} "
                f"F {rows[-1]['cnn_macro_f'][0]:.4f}; RF acc {rf['accuracy']:.4f}",
                flush=True,
            )
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for label in docs:
        mine = [r for r in rows if r["method"] == label]
        x = [100 * r["noise"] for r in mine]
        m = np.array([r["cnn_accuracy"] for r in mine])
        axes[0].errorbar(x, m[:, 0], yerr=m[:, 1], marker="o", capsize=2, label=label)
        axes[1].plot(x, [r["rf_accuracy"] for r in mine], marker="o", label=label)
    axes[0].set(xlabel="salt-and-pepper noise (% of samples)", ylabel="test accuracy")
    axes[0].set_title(f"CNN-LSTM, {combo} kg")
    axes[1].set(xlabel="salt-and-pepper noise (% of samples)", ylabel="test accuracy")
    axes[1].set_title(f"RandomForest(100), {combo} kg")
    axes[0].legend(fontsize=7)
    with atomic_path(results / "noise_robustness.png", suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)
    out = io.StringIO()
    out.write(C.header() + "\n\n")
    out.write(
        f"Test accuracy (CNN-LSTM mean ± std over {len(mode.seeds)} seed(s); RF(100)) and "
        f"CNN-LSTM macro F under test-time salt-and-pepper noise, {combo} kg, subsets of "
        f"size k = {k}. Drop = accuracy at 0 % minus at 10 %.\n\n"
    )
    out.write("| method | " + " | ".join(f"{p:.0%}" for p in LEVELS) + " | CNN drop | RF drop |\n")
    out.write("|---|" + "---|" * (len(LEVELS) + 2) + "\n")
    for label in docs:
        mine = [r for r in rows if r["method"] == label]
        cells = [
            f"{r['cnn_accuracy'][0]:.4f} ± {r['cnn_accuracy'][1]:.4f} (F {r['cnn_macro_f'][0]:.3f}; "
            f"RF {r['rf_accuracy']:.4f})"
            for r in mine
        ]
        drop = mine[0]["cnn_accuracy"][0] - mine[-1]["cnn_accuracy"][0]
        rf_drop = mine[0]["rf_accuracy"] - mine[-1]["rf_accuracy"]
        out.write(f"| {label} | " + " | ".join(cells) + f" | {drop:.4f} | {rf_drop:.4f} |\n")
    write_text(results / "noise_robustness.md", out.getvalue())
    write_json(results / "noise_robustness.json", rows)
    print(out.getvalue())
    print(f"wrote {results / 'noise_robustness.png'}")


if __name__ == "__main__":
    main()
