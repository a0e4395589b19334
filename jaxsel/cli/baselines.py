"""``python -m jaxsel.baselines``: run a classic feature selector (``jaxsel.search.classic``)
on the same split and judge as PPO and write its mask.json.

    python -m jaxsel.baselines --method rfe --k 8 --out runs/rfe

``--out`` is a folder that gets ``mask.json``, as ``python -m jaxsel.train``'s is (default
``runs/<method>``); a path ending in ``.json`` is the mask file itself.
"""

from __future__ import annotations

import time
from pathlib import Path

from jaxsel.cli.common import ArgumentParser, HelpFormatter, cli_main
from jaxsel.cli.data_args import add_data_arguments, dataset_from_args
from jaxsel.io.atomic import check_writable
from jaxsel.io.export import save_mask, widen_document
from jaxsel.reward import RewardConfig
from jaxsel.reward.host import Reward
from jaxsel.reward.rows import screen_columns
from jaxsel.search.classic import METHODS, mask_doc, selector_mask


@cli_main
def main(argv=None):
    ap = ArgumentParser(
        prog="python -m jaxsel.baselines",
        description="Run a classic feature selector and write its mask.json.",
        formatter_class=HelpFormatter,
    )
    ap.add_argument("--method", required=True, choices=METHODS, help="the selector")
    ap.add_argument("--k", type=int, help="subset size (default: the method's own best size)")
    ap.add_argument(
        "--out",
        help="output folder for mask.json (default runs/METHOD), or a .json path for the file",
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of the split and the forests")
    add_data_arguments(ap)
    args = ap.parse_args(argv)
    out = Path(args.out or f"runs/{args.method}")
    mask_path = out if out.suffix == ".json" else out / "mask.json"
    check_writable(mask_path)
    full = dataset_from_args(args)
    config = RewardConfig(seed=args.seed)
    dataset, dropped = screen_columns(full, config)
    reward = Reward(dataset, config=config)
    t0 = time.perf_counter()
    mask = selector_mask(args.method, dataset, reward, args.k, args.seed)
    doc = mask_doc(args.method, dataset, reward, mask, args.k, args.seed, time.perf_counter() - t0)
    doc = widen_document(doc, full.feature_names, dropped, full.fingerprint())
    save_mask(mask_path, doc)
    print(f"{args.method}: {', '.join(doc['selected'])}")
    test = doc["metrics"]["rf_test"]
    label, value = ("R²", test["r2"]) if "r2" in test else ("macro-F1", test["f1"])
    print(f"test {label} {value:.3f}; wrote {mask_path}")


if __name__ == "__main__":
    main()
