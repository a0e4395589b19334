"""Feature groups on the robot's signals: which can come off, judged on data the selection
never saw.

    python benchmarks/bench_groups.py                # 5 outer splits of robot_1_signals
    python benchmarks/bench_groups.py --splits 2 --methods groups,exhaustive

The data: the simulated robot at 1 kg with four signals, the accelerometer's magnitude ``a``
and each of its axes ``ax``, ``ay``, ``az`` (``quality_datasets.ROBOT_SIGNALS``, ``axes="both"``):
92 columns, 23 per signal, one group per signal (``--groups prefix``). The protocol is ``bench_quality.py``'s: outer splits by blocks, every
selector sees only the outer training part, the fixed judge (RandomForest(200) fitted on the
outer training part) scores macro-F1 on the outer test part, mean ± standard error over
splits, paired differences against ``groups``.

Methods:
- ``groups``: ``PPOSelector(feature_groups=signals)``, its count penalty counting signals;
- ``groups_by_columns``: the same with ``count_by="features"`` (a signal costs its 23
  columns);
- ``exhaustive``: every non-empty set of signals (2⁴ − 1) scored by the same reward as
  ``groups`` (the RF judge on its inner held-out rows), the best taken: what any search over
  signals on that reward can reach;
- ``skb_groups``: the signals ranked by the mean ANOVA F of their columns, as many as
  ``groups`` took;
- ``columns``: ``PPOSelector()`` on the 92 columns, no groups (which signals it touches);
- ``all``: every column.

Writes ``--json`` (default ``benchmarks/results/groups.json``) and a markdown table beside it.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

import quality_datasets as Q  # noqa: E402
from bench_quality import Judge, mean_se  # noqa: E402
from machine import machine_line  # noqa: E402

from jaxsel.io.atomic import write_json, write_text  # noqa: E402

DATASET = "robot_1_signals"
SIGNALS = ("a", "ax", "ay", "az")
METHODS = ("groups", "groups_by_columns", "exhaustive", "skb_groups", "columns", "all")
RESULTS = Path(__file__).parent / "results"


def signal_groups(names) -> dict:
    return {s: [n for n in names if n.startswith(f"{s}_")] for s in SIGNALS}


def run_split(r: int, methods, done: dict) -> dict:
    """``methods``' masks (and seconds) on outer split ``r``'s training part, beside those
    ``done`` already (``skb_groups`` takes as many signals as ``groups`` did)."""
    from sklearn.feature_selection import f_classif

    from jaxsel import PPOSelector
    from jaxsel import groups as G
    from jaxsel.reward.host import Reward

    sp = Q.split(DATASET, r)
    names = list(sp.feature_names)
    groups = signal_groups(names)
    fg = G.from_named(groups, names)
    by_index = {a: [names.index(n) for n in cols] for a, cols in groups.items()}  # X is an array
    out = dict(done)

    def fit(**kw):
        sel = PPOSelector(random_state=0, n_jobs=-1, **kw)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sel.fit(sp.X_train, sp.y_train, groups=sp.groups_train)
        return sel, time.perf_counter() - t0

    for method, kw in (
        ("groups", {"feature_groups": by_index}),
        ("groups_by_columns", {"feature_groups": by_index, "count_by": "features"}),
        ("columns", {}),
    ):
        if method in methods:
            sel, secs = fit(**kw)
            out[method] = {"mask": sel.get_support().tolist(), "seconds": secs}
    if "exhaustive" in methods:
        t0 = time.perf_counter()
        sel = PPOSelector(random_state=0, n_jobs=-1)
        ds = sel.make_dataset(sp.X_train, sp.y_train, sp.groups_train)
        spec = sel.run_spec()
        reward = Reward(
            ds, spec.weights, spec.reward_config, count_weights=fg.count_weights("groups")
        )
        subsets = np.array(
            [c for c in itertools.product([False, True], repeat=fg.n_groups) if any(c)]
        )
        masks = fg.expand(subsets)
        best = masks[int(np.argmax(reward.rf_reward(masks)["reward"]))]
        out["exhaustive"] = {"mask": best.tolist(), "seconds": time.perf_counter() - t0}
    if "skb_groups" in methods and "groups" in out:
        f, _ = f_classif(sp.X_train, sp.y_train)
        score = [np.nanmean(f[list(cols)]) for cols in fg.members]
        k = int(fg.project(np.asarray(out["groups"]["mask"])).sum())  # signals groups took
        top = np.zeros(fg.n_groups, bool)
        top[np.argsort(score)[::-1][:k]] = True
        out["skb_groups"] = {"mask": fg.expand(top).tolist(), "seconds": 0.0}
    if "all" in methods:
        out["all"] = {"mask": [True] * len(names), "seconds": 0.0}
    for res in out.values():
        m = np.asarray(res["mask"], bool)
        res["signals"] = [a for a in SIGNALS if m[[names.index(n) for n in groups[a]]].any()]
        res["k"] = int(m.sum())
    return out


def markdown(result: dict) -> str:
    lines = [
        f"Feature groups on `{DATASET}` (4 signals × 23 columns), {result['splits']} outer splits; "
        f"judge RandomForest(200) on the outer test part. {result['machine']}",
        "",
        "| method | macro-F1 (mean ± SE) | vs groups (paired) | columns | signals per split | seconds |",
        "|---|---|---|---|---|---|",
    ]
    ref = result["methods"].get("groups", {}).get("f1")
    for method, e in result["methods"].items():
        m, se, n = mean_se(e["f1"])
        diff = "—"
        if ref is not None and method != "groups":
            d = [
                a - b for a, b in zip(e["f1"], ref, strict=True) if a is not None and b is not None
            ]
            dm, dse, _ = mean_se(d)
            tie = " (tie)" if abs(dm) <= dse else ""
            diff = f"{dm:+.3f} ± {dse:.3f}{tie}"
        used = "; ".join("+".join(a) or "none" for a in e["signals"])
        secs = mean_se(e["seconds"])[0]
        lines.append(
            f"| {method} | {m:.3f} ± {se:.3f} (n={n}) | {diff} | {mean_se(e['k'])[0]:.1f} | "
            f"{used} | {secs:.0f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--splits", type=int, default=5)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--json", type=Path, default=RESULTS / "groups.json")
    ap.add_argument("--out", type=Path, default=RESULTS / "groups_runs", help="per-split results")
    args = ap.parse_args(argv)
    methods = [m.strip() for m in args.methods.split(",")]
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        ap.error(f"unknown method(s) {', '.join(unknown)}; methods: {', '.join(METHODS)}")
    args.out.mkdir(parents=True, exist_ok=True)
    judge = Judge(DATASET, args.out / "judge_cache.json")
    per_method = {m: {"f1": [], "k": [], "signals": [], "seconds": []} for m in methods}
    for r in range(args.splits):
        path = args.out / f"split_{r}.json"
        runs = json.loads(path.read_text()) if path.exists() else {}
        todo = [m for m in methods if m not in runs]
        if "skb_groups" in todo and "groups" not in runs:
            todo.append("groups")
        if todo:
            runs = run_split(r, todo, runs)
            write_json(path, runs)
        for m in methods:
            res = runs[m]
            f1 = judge(r, np.asarray(res["mask"], bool))
            for key, v in (
                ("f1", f1),
                ("k", res["k"]),
                ("signals", res["signals"]),
                ("seconds", res["seconds"]),
            ):
                per_method[m][key].append(v)
            print(
                f"split {r} {m:18s} F1 {f1:.3f}  k {res['k']:2d}  signals {'+'.join(res['signals'])}",
                flush=True,
            )
    judge.save()
    result = {
        "dataset": DATASET,
        "splits": args.splits,
        "machine": machine_line(),
        "methods": per_method,
    }
    write_json(args.json, result)
    write_text(args.json.with_suffix(".md"), markdown(result))
    print(markdown(result))


if __name__ == "__main__":
    main()
