"""End to end: the paper's pipeline (SB3 PPO, RandomForest(100) reward) vs jaxsel.

    python benchmarks/bench_end_to_end.py [--quick] [--cap-s 900] [--json OUT.json]

jaxsel: one default ``train_run`` (proxy reward, RF calibration, selection with RF
verification), wall-clock from the start to the written subset, compile included. Its subset's
RF-verified validation macro-F1 and composite reward set the targets. SB3 + RF: SB3 PPO
(8 DummyVecEnv envs, the hyperparameters of ``bench_vs_sb3``) on the Gymnasium env whose reward
is the same RF judge on the same rows, cached by subset; the clock runs until the best subset it
has visited reaches the target (counting the best visited subset is generous to SB3: the
paper's pipeline would still have to pick one), or until ``--cap-s``. Where the cap stops it the
table says so, with how far it got. Needs the ``bench`` extra.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from bench_vs_sb3 import _sb3_model  # noqa: E402
from gym_env import FeatureSelectionEnv  # noqa: E402
from machine import machine_line  # noqa: E402

from jaxsel import bitmask, data  # noqa: E402
from jaxsel.agents.config import Hyperparams, TrainConfig  # noqa: E402
from jaxsel.io.atomic import write_json  # noqa: E402
from jaxsel.reward import RewardConfig, RewardWeights  # noqa: E402
from jaxsel.reward.host import Reward  # noqa: E402
from jaxsel.run import RunSpec, train_run  # noqa: E402
from jaxsel.search.config import SelectionConfig  # noqa: E402


def run_jaxsel(
    ds, total_steps: int, selection: SelectionConfig = SelectionConfig(), teacher: str = "auto"
) -> dict:
    spec = RunSpec(
        config=TrainConfig(total_steps=total_steps, checkpoint_every=0),
        base=Hyperparams(),
        grid={},
        seeds=[0],
        weights=RewardWeights.default(),
        reward_config=RewardConfig(seed=0, teacher=teacher),
        selection=selection,
    )
    t0 = time.perf_counter()
    doc = train_run(ds, spec, out=None, progress=False)
    return {
        "seconds": time.perf_counter() - t0,
        "f1": doc["metrics"]["rf_validation"]["f1"],
        "reward": doc["reward"]["rf"]["total"],
        "k": len(doc["selected"]),
        "rf_seconds": doc["provenance"]["rf_seconds"],
    }


def run_sb3_rf(ds, target_f1: float, target_reward: float, cap_s: float, n_envs: int = 8):
    """SB3 PPO on the RF-reward env until the best visited subset reaches both targets."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(os.cpu_count() or 1)
    reward = Reward(ds, config=RewardConfig(seed=0))  # same rows and judge as jaxsel's
    venv = make_vec_env(lambda: FeatureSelectionEnv(reward, reward_fn="rf"), n_envs=n_envs, seed=0)
    state = {"best_f1": -1.0, "best_reward": -np.inf, "t_f1": None, "t_reward": None, "seen": 0}
    t0 = time.perf_counter()

    class Watch(BaseCallback):
        def _on_step(self) -> bool:
            cache = reward.judge.cache
            if len(cache) != state["seen"]:
                keys = list(cache)[state["seen"] :]
                state["seen"] = len(cache)
                masks = np.stack(
                    [
                        bitmask.unpack_np(np.frombuffer(k, dtype=np.uint32), reward.n_features)
                        for k in keys
                    ]
                )
                r = reward.rf_reward(masks)  # cached: no new fits
                now = time.perf_counter() - t0
                state["best_f1"] = max(state["best_f1"], float(r["metrics"][:, 3].max()))
                state["best_reward"] = max(state["best_reward"], float(r["reward"].max()))
                if state["t_f1"] is None and state["best_f1"] >= target_f1:
                    state["t_f1"] = now
                if state["t_reward"] is None and state["best_reward"] >= target_reward:
                    state["t_reward"] = now
            done = state["t_f1"] is not None and state["t_reward"] is not None
            return not done and time.perf_counter() - t0 < cap_s

    model = _sb3_model(venv)
    model.learn(10**9, callback=Watch())
    seconds = time.perf_counter() - t0
    return state | {
        "seconds": seconds,
        "env_steps": int(model.num_timesteps),
        "rf_fits": len(reward.judge.cache),
        "rf_seconds": reward.judge.seconds,
        "capped": state["t_f1"] is None or state["t_reward"] is None,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 kg data, 300 s cap")
    ap.add_argument("--smoke", action="store_true", help="tiny budget, for the smoke test")
    ap.add_argument("--cap-s", type=float, help="time cap of the SB3 + RF run (default 900)")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    print(machine_line())
    loads = (1.0,) if args.quick or args.smoke else None
    ds = data.robot_dataset(loads, seed=0)
    cap = args.cap_s or (8 if args.smoke else 300 if args.quick else 900)
    jx = (
        run_jaxsel(ds, 2048, SelectionConfig(selection_starts=2, verify_top=2, polish_fits=2), "rf")
        if args.smoke
        else run_jaxsel(ds, TrainConfig.total_steps)
    )
    print(
        f"jaxsel: {jx['seconds']:.1f} s end to end (compile, training, RF calibration and "
        f"verification: {jx['rf_seconds']:.1f} s of RF), k = {jx['k']}, RF val macro-F1 "
        f"{jx['f1']:.4f}, RF reward {jx['reward']:.4f}",
        flush=True,
    )
    sb = run_sb3_rf(ds, jx["f1"], jx["reward"], cap)
    status = "capped" if sb["capped"] else "reached both targets"
    print(
        f"SB3 + RF: {sb['seconds']:.1f} s ({status}), {sb['env_steps']} env steps, "
        f"{sb['rf_fits']} RF fits ({sb['rf_seconds']:.1f} s); best visited macro-F1 "
        f"{sb['best_f1']:.4f}, best reward {sb['best_reward']:.4f}"
    )
    rows = []
    for name, key, target in (("macro-F1", "t_f1", jx["f1"]), ("reward", "t_reward", jx["reward"])):
        t = sb[key]
        ratio = (t if t is not None else sb["seconds"]) / jx["seconds"]
        rows.append(
            {
                "target": name,
                "value": target,
                "jaxsel_s": jx["seconds"],
                "sb3_rf_s": t,
                "sb3_rf_capped_at_s": None if t is not None else sb["seconds"],
                "ratio": ratio,
                "ratio_is_lower_bound": t is None,
            }
        )
    print("\n| target | value | jaxsel s | SB3+RF s | SB3+RF / jaxsel |\n|---|---|---|---|---|")
    for r in rows:
        sb_s = (
            f"{r['sb3_rf_s']:.1f}"
            if r["sb3_rf_s"] is not None
            else f"> {r['sb3_rf_capped_at_s']:.0f} (cap)"
        )
        bound = "≥ " if r["ratio_is_lower_bound"] else ""
        print(
            f"| {r['target']} | {r['value']:.4f} | {r['jaxsel_s']:.1f} | {sb_s} | "
            f"{bound}{r['ratio']:.2f}× |"
        )
    if args.json:
        write_json(
            args.json,
            [{"jaxsel": jx, "sb3_rf": sb, "machine": platform.processor()}, *rows],
        )


if __name__ == "__main__":
    main()
