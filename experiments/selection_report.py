"""Is the selected subset good? Compares a run's mask.json with baselines on the same reward.

    python experiments/selection_report.py [--mask runs/robot/mask.json] [--random 1000]

Rebuilds the run's robot dataset and reward rows (same seed and conditions), then reports, on
the RandomForest judge's reward (held-out reward rows, same weights and penalties):
the selected subset; the best of N random subsets of any size (all N ranked by the raw proxy,
the top 20 RF-verified, or all N judged with ``--verify-random N``); greedy forward selection
on the RF reward itself; and all 23 features. It also prints the test-split macro-F1 of the
subset and of all features, the number of noise features selected, and (``--forests K``) each subset's reward by K other
forest seeds on the same rows: the judge's own chance, against which a gap between the
selected subset and greedy forward selection (which climbs one forest's noise) is read; and
the same composite reward on the test split (forests of seeds 0 … K−1 fitted on the train
split), rows that neither the selection nor greedy forward selection ever scored.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from jaxsel import data
from jaxsel.io.export import load_mask
from jaxsel.reward import METRICS, RewardConfig, RewardWeights
from jaxsel.reward.host import Reward
from jaxsel.search.classic import greedy_forward
from jaxsel.search.heldout import heldout_metrics


def test_split(reward: Reward, ds, mask, forests: int) -> tuple[float, np.ndarray]:
    """Test-split macro-F1 of ``mask`` by the seed-0 RandomForest fitted on the train split,
    and (forests,) composite rewards by the forests of seeds 0 … forests−1 (one fit each)."""
    metrics = [heldout_metrics(ds, mask, seed=s) for s in range(max(1, forests))]
    f1 = metrics[0]["f1"]
    metrics = np.array([[m[name] for name in METRICS] for m in metrics[:forests]])
    if not forests:
        return f1, np.empty(0)
    return f1, reward.compose_metrics(metrics, np.repeat(mask[None], forests, axis=0))["reward"]


def _judged(k: int, n: int) -> str:
    return "all RF-judged" if k >= n else f"top {k} by proxy, RF-verified"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mask", default="runs/robot/mask.json")
    ap.add_argument("--random", type=int, default=1000)
    ap.add_argument(
        "--verify-random",
        type=int,
        default=20,
        help="random subsets RF-judged, the proxy's best first; a value ≥ --random judges "
        "them all (~0.5 s each)",
    )
    ap.add_argument(
        "--forests",
        type=int,
        default=4,
        help="other forest seeds to re-judge each subset (0: none)",
    )
    args = ap.parse_args()
    doc = load_mask(args.mask)
    meta = doc["config"]["dataset_meta"]
    loads = tuple(meta["loads_kg"]) if meta.get("source") == "robot" else None
    ds = data.robot_dataset(
        loads, seed=int(meta.get("sim_seed", 0)), split=meta.get("split", "block")
    )
    assert ds.fingerprint()["sha256"] == doc["dataset"]["sha256"], "dataset does not match the mask"
    w = doc["config"]["reward"]
    weights = RewardWeights.default(**w)
    rows = doc["config"]["reward_rows"]
    reward = Reward(ds, weights, RewardConfig(**rows))
    t0 = time.time()
    mask = np.array(doc["mask"])
    sel_r = float(reward.rf_reward(mask[None])["reward"][0])
    rng = np.random.default_rng(0)
    d = ds.n_features
    rand = np.zeros((args.random, d), bool)
    for i, k in enumerate(rng.integers(1, d + 1, args.random)):
        rand[i, rng.choice(d, k, replace=False)] = True
    top = rand[np.argsort(-reward.proxy(rand)["reward"])[: max(1, args.verify_random)]]
    rand_r = reward.rf_reward(top)["reward"]
    fresh = Reward(ds, weights, RewardConfig(**rows))  # greedy's own judge, its fits counted
    t_g = time.perf_counter()
    g_mask, g_r = greedy_forward(fresh)
    g_fits, t_g = fresh.judge.forest_fits, time.perf_counter() - t_g
    all_r = float(reward.rf_reward(np.ones((1, d), bool))["reward"][0])
    noise = [n for n in doc["selected"] if n.startswith("noise_")]
    names = np.array(ds.feature_names)
    rows = [
        ("selected (PPO)", mask, sel_r),
        (
            f"best of {args.random} random ({_judged(len(top), args.random)})",
            top[int(np.argmax(rand_r))],
            float(rand_r.max()),
        ),
        ("greedy forward on the RF reward", g_mask, g_r),
        ("all features", np.ones(d, bool), all_r),
    ]
    others = (
        reward.rf_reward_other_forests(np.array([m for _, m, _ in rows]), args.forests)
        if args.forests
        else None
    )
    print(f"# {args.mask} · {time.time() - t0:.0f} s\n")
    head = "| subset | #features | RF reward (reward rows) | test macro-F1 |"
    if others is not None:
        head += f" RF reward, {args.forests} other forests (mean ± sd) |"
        head += f" test-split reward, {args.forests} forests (mean ± sd) |"
    print(head + "\n|---|---|---|---|" + ("---|---|" if others is not None else ""))
    tests = []
    for i, (label, m, r) in enumerate(rows):
        f1, test_r = test_split(reward, ds, m, args.forests)
        line = f"| {label} | {int(m.sum())} | {r:.4f} | {f1:.3f} |"
        if others is not None:
            sd = others[:, i].std(ddof=1) if args.forests > 1 else 0.0
            line += f" {others[:, i].mean():.4f} ± {sd:.4f} |"
            tests.append(test_r)
            sd = tests[-1].std(ddof=1) if args.forests > 1 else 0.0
            line += f" {tests[-1].mean():.4f} ± {sd:.4f} |"
        print(line)
    if others is not None:
        diff = others[:, 0] - others[:, 2]
        print(
            f"\nselected − greedy: {sel_r - g_r:+.4f} by the judge; by the {args.forests} other "
            f"forests {diff.mean():+.4f} (per forest: {', '.join(f'{x:+.4f}' for x in diff)}); "
            f"on the test split {np.mean(tests[0] - tests[2]):+.4f}"
        )
    print(f"\nnoise features selected: {len(noise)} {noise}")
    print(f"greedy forward picked: {', '.join(names[g_mask])}")
    print(
        f"judge time: greedy forward {g_fits} RF fits, {t_g:.1f} s; the run's "
        f"{doc['provenance']['rf_seconds']:.1f} s (calibration, verification, polish)"
    )


if __name__ == "__main__":
    main()
