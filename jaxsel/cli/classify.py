"""python -m jaxsel.classify: train the CNN-LSTM on a mask's features and report F-scores.

The data are rebuilt the way the mask's run built them (same loads, split and seed) unless
given; the mask's candidate names must equal the data's feature columns, in order. Prints
and writes (``--json``) the macro F-score, the per-label F-score, accuracy and the
confusion matrix on the test split's windows; ``--out DIR`` keeps an orbax checkpoint of
the best weights.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from jaxsel.cli.common import ArgumentParser, HelpFormatter, cli_main
from jaxsel.cli.parsers import parse_seeds
from jaxsel.errors import JaxselError
from jaxsel.io.atomic import check_writable, write_json
from jaxsel.io.export import load_mask
from jaxsel.models.cnn_lstm import ClassifierConfig, fit_classifiers


def check_mask_matches(doc: dict, dataset) -> None:
    names = list(doc["feature_names"])
    have = list(dataset.feature_names)
    if names == have:
        return
    missing = [n for n in names if n not in have]
    extra = [n for n in have if n not in names]
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"the data lack {', '.join(missing[:4])}")
        if extra:
            parts.append(f"the mask does not know {', '.join(extra[:4])}")
        raise JaxselError(f"mask features do not match the data: {'; '.join(parts)}")
    raise JaxselError("mask features are the data's columns in another order")


def _defaults_from_mask(args, doc) -> None:
    """Rebuild the split the mask was trained on (and the robot's loads) unless told
    otherwise, where the mask came from the same kind of source."""
    meta = doc.get("config", {}).get("dataset_meta", {})
    robot = args.data == "robot" and not args.signals
    if robot and meta.get("source") == "robot":
        if args.conditions is None and meta.get("loads_kg"):
            args.conditions = "+".join(f"{x:g}" for x in meta["loads_kg"])
    same_kind = robot == (meta.get("source") == "robot") and not args.signals
    if args.split is None and same_kind and meta.get("split"):
        args.split = meta["split"]


@cli_main
def main(argv=None):
    from jaxsel import compile_cache
    from jaxsel.cli.data_args import add_data_arguments, dataset_from_args

    compile_cache.enable()

    ap = ArgumentParser(
        prog="python -m jaxsel.classify",
        description="Train and evaluate the CNN-LSTM hazard classifier on a mask's features.",
        formatter_class=HelpFormatter,
    )
    ap.add_argument("--mask", required=True, help="mask.json (jaxsel.train or jaxsel.baselines)")
    ap.add_argument("--json", help="write the report here")
    ap.add_argument("--out", help="folder for the best weights' orbax checkpoint")
    ap.add_argument("--seed", type=int, default=0, help="seed of the data split")
    ap.add_argument(
        "--seeds", default="0", help="comma-separated classifier seeds (report mean ± std)"
    )
    ap.add_argument("--seq-len", type=int, default=ClassifierConfig.seq_len, help="slices T")
    ap.add_argument("--epochs", type=int, default=ClassifierConfig.max_epochs, help="max epochs")
    add_data_arguments(ap)
    ap.set_defaults(split=None)
    args = ap.parse_args(argv)
    doc = load_mask(args.mask)
    _defaults_from_mask(args, doc)
    seeds = parse_seeds(args.seeds)
    if args.json:
        check_writable(args.json)
    dataset = dataset_from_args(args)
    check_mask_matches(doc, dataset)
    config = ClassifierConfig(seq_len=args.seq_len, max_epochs=args.epochs, seed=seeds[0])
    fitted = fit_classifiers(dataset, doc["selected"], config, seeds)
    reports = [
        f.evaluate(dataset) | {"seed": f.config.seed, "best_epoch": f.best_epoch} for f in fitted
    ]
    macro = np.array([r["macro_f"] for r in reports])
    result = {
        "mask": str(args.mask),
        "selected": list(doc["selected"]),
        "config": dataclasses.asdict(config),
        "dataset": dataset.fingerprint(),
        "dataset_matches_mask": dataset.fingerprint()["sha256"] == doc["dataset"].get("sha256"),
        "macro_f_mean": float(macro.mean()),
        "macro_f_std": float(macro.std()),
        "runs": reports,
    }
    if args.out:
        for f in fitted:
            f.save(Path(args.out) / f"classifier_seed{f.config.seed}")
    if args.json:
        write_json(args.json, result)
    _print_report(result, args.json)


def _print_report(result: dict, json_path) -> None:
    reports, macro = result["runs"], np.array([r["macro_f"] for r in result["runs"]])
    print(f"CNN-LSTM on {len(result['selected'])} features: {', '.join(result['selected'])}")
    for r in reports:
        labels = ", ".join(f"{k} {v:.3f}" for k, v in r["per_label_f"].items())
        print(
            f"seed {r['seed']}: macro F {r['macro_f']:.4f}, accuracy {r['accuracy']:.4f} "
            f"({labels}); best epoch {r['best_epoch']}"
        )
        print("  confusion (rows true, cols predicted):", r["confusion"])
    if not result["dataset_matches_mask"]:
        print("note: these data are not the ones the mask was selected on (fingerprint differs)")
    if len(reports) > 1:
        print(f"macro F {macro.mean():.4f} ± {macro.std():.4f} over {len(reports)} seeds")
    if json_path:
        print(f"wrote {json_path}")


if __name__ == "__main__":
    main()
