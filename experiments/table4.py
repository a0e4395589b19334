"""Table 4: CNN-LSTM macro F-score of PPO vs the classic selectors per load combination.

For each combination (1 kg; 1+2; 1+2+3; 1+2+3+5 kg) the PPO subset and each classic selector's
subset at PPO's size k and at its own best size; every subset's CNN-LSTM macro F-score on the
test split's windows, mean ± std over the classifier seeds, and the RF-judged test macro-F1.
Writes ``table4.md``, ``table4.csv`` and ``table4_runs.json`` (per seed, per label).

    python experiments/table4.py            # full: 4 combinations, 3 seeds
    python experiments/table4.py --quick    # 1 kg, 1 seed, short training
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common as C  # noqa: E402

from jaxsel.io.atomic import write_json, write_text  # noqa: E402


def rows_for(combo: str, mode: C.Mode, results: Path, cache: C.ScoreCache) -> list[dict]:
    ppo = C.ppo_mask(combo, mode, results)
    k = len(ppo["selected"])
    docs = {"PPO": ppo} | C.selector_masks(combo, k, mode, results)
    rows = []
    for label, doc in docs.items():
        reports = cache.scores(combo, doc["selected"], mode)
        mean, std = C.mean_std([r["macro_f"] for r in reports])
        per_label = {
            name: C.mean_std([r["per_label_f"][name] for r in reports])
            for name in reports[0]["per_label_f"]
        }
        rows.append(
            {
                "combination": combo,
                "method": label,
                "k": len(doc["selected"]),
                "features": " ".join(doc["selected"]),
                "n_noise": sum(n.startswith("noise_") for n in doc["selected"]),
                "cnn_macro_f_mean": mean,
                "cnn_macro_f_std": std,
                "seeds": len(reports),
                "rf_test_f1": doc["metrics"]["rf_test"]["f1"],
                "rf_reward": doc["reward"]["rf"]["total"],
                **{f"f_{n}": v[0] for n, v in per_label.items()},
                "reports": reports,
            }
        )
        print(
            f"{combo:8s} {label:18s} k={rows[-1]['k']:2d} CNN-LSTM F {mean:.4f} ± {std:.4f}  "
            f"RF F1 {rows[-1]['rf_test_f1']:.4f}",
            flush=True,
        )
    return rows


def markdown(rows: list[dict], mode: C.Mode) -> str:
    combos = list(dict.fromkeys(r["combination"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    cell = {(r["method"], r["combination"]): r for r in rows}
    out = io.StringIO()
    out.write(C.header() + "\n\n")
    out.write(
        f"CNN-LSTM macro F-score on the test split's windows, mean ± std over "
        f"{len(mode.seeds)} classifier seed(s) (T = {mode.classifier.seq_len} slices); "
        "below it the RF(100)-judged test macro-F1 and the subset size k. Best CNN-LSTM "
        "score per combination in bold. PPO: default `jaxsel.train` settings "
        f"({mode.ppo_steps} env steps, seed 0).\n\n"
    )
    out.write("| method | " + " | ".join(f"{c} kg" for c in combos) + " |\n")
    out.write("|---|" + "---|" * len(combos) + "\n")
    best = {c: max(r["cnn_macro_f_mean"] for r in rows if r["combination"] == c) for c in combos}
    for m in methods:
        cells = []
        for c in combos:
            r = cell.get((m, c))
            if r is None:
                cells.append("")
                continue
            f = f"{r['cnn_macro_f_mean']:.4f} ± {r['cnn_macro_f_std']:.4f}"
            if r["cnn_macro_f_mean"] == best[c]:
                f = f"**{f}**"
            cells.append(f"{f}<br>RF {r['rf_test_f1']:.4f}, k={r['k']}")
        out.write(f"| {m} | " + " | ".join(cells) + " |\n")
    out.write("\nSubsets:\n\n")
    for r in rows:
        noise = f" ({r['n_noise']} noise)" if r["n_noise"] else ""
        out.write(f"- {r['combination']} kg, {r['method']}{noise}: {r['features']}\n")
    return out.getvalue()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    C.add_mode_arguments(ap)
    args = ap.parse_args(argv)
    mode, results = C.mode_from_args(args)
    cache = C.ScoreCache(results / "cnn_scores.json")
    rows = [r for combo in mode.combos for r in rows_for(combo, mode, results, cache)]
    write_text(results / "table4.md", markdown(rows, mode))
    fields = [k for k in rows[0] if k != "reports"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    for r in rows:
        w.writerow({k: r[k] for k in fields})
    write_text(results / "table4.csv", buf.getvalue())
    write_json(results / "table4_runs.json", rows)
    print(f"wrote {results / 'table4.md'}, table4.csv, table4_runs.json")


if __name__ == "__main__":
    main()
