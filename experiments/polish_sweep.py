"""How the RF-verified polish's settings trade RF reward for judge fits.

    python experiments/polish_sweep.py [--agent-seeds 0,...,7 | --run-seeds 0,...,7]
        [--variants JSON]

First the default run (``python -m jaxsel.train``, reward seed 0) is trained for each agent
seed with the polish off (``--run-seeds``: for each whole-run seed, ``--seed S``, which also
draws the data split, the reward rows and the judge's forest), and the subset the polish
would start from is kept with the RF verdicts the run had cached (under ``--cache``, reused
while the dataset and seeds match: delete it after changing the training code). Then each
variant polishes every kept start afresh on its own copy of those verdicts, as the run would
(``select.polish``: a second start when the judge already scored a better subset), and prints
the RF reward reached, the fits spent and the seconds taken, per seed and on average, beside
greedy forward selection on the same RF reward. A variant is a JSON object of
``select.rf_polish`` arguments (``max_fits``, ``per_round``, ``screen_trees``, ``add_margin``),
module settings (``SCREEN_TOLERANCE``, ``SWAPS``) and ``one_start`` (no second start).
"""

from __future__ import annotations

import argparse
import functools
import json
import pickle
import time
from pathlib import Path

import numpy as np

from jaxsel import select as S
from jaxsel.reward import Reward
from jaxsel.train import build_parser, dataset_from_args, spec_from_args, train_run

DEFAULT_VARIANTS = [
    {},
    {"SCREEN_TOLERANCE": 0.005},
    {"SCREEN_TOLERANCE": 1.0},
    {"screen_trees": 10},
]
SETTINGS = ("SCREEN_TOLERANCE", "SWAPS")


@functools.lru_cache(maxsize=16)
def _run_data(run_seed: int) -> tuple:
    targs = build_parser().parse_args(["--seed", str(run_seed)])
    return dataset_from_args(targs), spec_from_args(targs)


def run_reward(run_seed: int) -> tuple:
    """(dataset, fresh Reward) of the default run with ``--seed run_seed``."""
    dataset, spec = _run_data(run_seed)
    return dataset, Reward(dataset, spec.weights, spec.reward_config)


def capture_starts(dataset, seeds, cache: Path, run_seeds: bool = False) -> dict:
    """Per agent seed (``run_seeds``: per whole-run seed, each on its own dataset, which
    ``dataset`` then only names): the polish's starting subset, the run's RF verdicts before
    it, its candidate subsets (rollouts, best seen, their proxy hill climbs) and its
    calibrated map."""
    kind = "run seeds" if run_seeds else "agent seeds"
    key = [dataset.fingerprint()["sha256"], list(seeds), kind, "starts+candidates"]
    if cache.exists():
        kept = pickle.loads(cache.read_bytes())
        if kept["key"] == key:
            return kept["starts"]
    real_climb, real_polish, starts, caught = S.hill_climb, S.polish, {}, {}

    def climb(reward, masks, max_rounds=None):
        out = real_climb(reward, masks, max_rounds)
        caught["cands"] = np.unique(np.concatenate([np.asarray(masks, bool), out]), axis=0)
        return out

    def grab(reward, mask, max_fits, **kw):
        caught.update(mask=np.array(mask), rf_cache=dict(reward.rf_cache))
        caught.update(second=dict(reward.rf_second_cache), calibration=reward.params.calibration)
        return real_polish(reward, mask, 0)

    S.hill_climb, S.polish = climb, grab
    try:
        targs = build_parser().parse_args(["--no-progress"])
        for s in seeds:
            if run_seeds:
                targs.seed, run_data = s, _run_data(s)[0]
            else:
                targs.seeds, run_data = str(s), dataset
            train_run(run_data, spec_from_args(targs), progress=False)
            starts[s] = dict(caught, run_seed=s if run_seeds else 0)
    finally:
        S.hill_climb, S.polish = real_climb, real_polish
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_bytes(pickle.dumps({"key": key, "starts": starts}))
    return starts


def run_variant(starts: dict, variant: dict) -> list:
    saved = {k: getattr(S, k) for k in SETTINGS}
    max_fits = variant.get("max_fits", S.POLISH_FITS)
    kwargs = {k: v for k, v in variant.items() if k not in (*SETTINGS, "max_fits", "one_start")}
    rows = []
    try:
        for k in SETTINGS:
            setattr(S, k, variant.get(k, saved[k]))
        for s, st in starts.items():
            dataset, reward = run_reward(st["run_seed"])
            reward.rf_cache, reward.rf_second_cache = dict(st["rf_cache"]), dict(st["second"])
            reward.params = reward.params.replace(calibration=st["calibration"])  # ranks swaps
            t0 = time.perf_counter()
            if variant.get("one_start"):
                mask, fits = S.rf_polish(reward, st["mask"], max_fits, **kwargs)
            else:
                mask, fits, _ = S.polish(reward, st["mask"], max_fits, **kwargs)
            sec = time.perf_counter() - t0
            r = float(reward.rf_reward(mask[None])["reward"][0])
            names = [n for n, m in zip(dataset.feature_names, mask, strict=True) if m]
            rows.append((s, r, fits, sec, names))
    finally:
        for k, v in saved.items():
            setattr(S, k, v)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent-seeds", default="0,1,2,3,4,5,6,7")
    ap.add_argument("--run-seeds", help="whole-run seeds (--seed S) instead of agent seeds")
    ap.add_argument("--variants", default=None, help="JSON list of variants (default: 4)")
    ap.add_argument("--cache", default="runs/polish_starts.pkl")
    ap.add_argument("--no-greedy", action="store_true", help="skip greedy forward selection")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in (args.run_seeds or args.agent_seeds).split(",")]
    variants = json.loads(args.variants) if args.variants else DEFAULT_VARIANTS
    dataset = dataset_from_args(build_parser().parse_args([]))
    starts = capture_starts(dataset, seeds, Path(args.cache), run_seeds=bool(args.run_seeds))
    if not args.no_greedy:
        from selection_report import greedy_forward

        for run_seed in sorted({st["run_seed"] for st in starts.values()}):
            g_mask, g_r = greedy_forward(run_reward(run_seed)[1])
            print(
                f"greedy forward selection on the RF reward of --seed {run_seed}: {g_r:.4f} "
                f"({int(g_mask.sum())} features)"
            )
    for v in variants:
        rows = run_variant(starts, v)
        print(f"\n## variant {json.dumps(v) if v else '(defaults)'}\n")
        kind = "run" if args.run_seeds else "agent"
        print(f"| {kind} seed | RF reward | fits | s | subset |\n|---|---|---|---|---|")
        for s, r, fits, sec, names in rows:
            print(f"| {s} | {r:.4f} | {fits:.1f} | {sec:.1f} | {', '.join(names)} |")
        a = np.array([row[1:4] for row in rows])
        print(
            f"| mean | {a[:, 0].mean():.4f} | {a[:, 1].mean():.1f} | {a[:, 2].mean():.1f} | |",
            flush=True,
        )


if __name__ == "__main__":
    main()
