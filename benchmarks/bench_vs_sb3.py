"""Training throughput: Stable-Baselines3 PPO vs jaxsel PPO on the same env and reward.

    python benchmarks/bench_vs_sb3.py [--quick] [--json OUT.json]

SB3 PPO (MlpPolicy, tanh 64×64, lr 1e-3, clip 0.2, γ 0.95, GAE 0.95, 4 epochs, n_steps 16) on
``benchmarks/gym_env.py`` with 1 and 8 DummyVecEnv envs, vs jaxsel's compiled PPO with 64 …
4096 envs, both on the robot dataset (all loads) with the uncalibrated proxy reward. Rates are
steady-state env-steps/s: jaxsel's first chunk (compile) is timed separately and excluded; SB3
gets a warm-up ``learn`` first. Needs the ``bench`` extra: ``pip install -e ".[bench]"``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).parent))

from gym_env import FeatureSelectionEnv  # noqa: E402

from jaxsel import data  # noqa: E402
from jaxsel import env as E  # noqa: E402
from jaxsel.atomic import write_json  # noqa: E402
from jaxsel.config import Hyperparams, TrainConfig, expand_grid  # noqa: E402
from jaxsel.reward import Reward  # noqa: E402
from jaxsel.train import compiled_train  # noqa: E402


def sb3_rate(reward, n_envs, steps, seed=0):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(os.cpu_count() or 1)
    venv = make_vec_env(lambda: FeatureSelectionEnv(reward), n_envs=n_envs, seed=seed)
    model = PPO(
        "MlpPolicy",
        venv,
        learning_rate=1e-3,
        n_steps=16,
        batch_size=max(16, 16 * n_envs // 4),
        n_epochs=4,
        gamma=0.95,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.01,
        vf_coef=0.5,
        max_grad_norm=0.5,
        policy_kwargs={"net_arch": [64, 64], "activation_fn": torch.nn.Tanh},
        seed=seed,
        verbose=0,
        device="cpu",
    )
    model.learn(16 * n_envs * 2)  # warm-up
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t0)


def jaxsel_rate(reward, num_envs, chunks, updates_per_chunk=5):
    config = TrainConfig(
        num_envs=num_envs,
        num_steps=16,
        updates_per_chunk=updates_per_chunk,
        total_steps=num_envs * 16 * updates_per_chunk * (chunks + 1),
        calibrate_every=0,
    )
    hps, seeds, _ = expand_grid(Hyperparams(), {}, [0])
    env_params = E.EnvParams(reward=reward.params, init_p=0.1)
    init_v, chunk_v = compiled_train(config)
    t0 = time.perf_counter()
    rs = init_v(jax.numpy.stack([jax.random.PRNGKey(0)]), hps, env_params)
    rs, out = chunk_v(rs, hps, env_params)
    jax.block_until_ready(out)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(chunks):
        rs, out = chunk_v(rs, hps, env_params)
    jax.block_until_ready(out)
    steps = chunks * num_envs * 16 * updates_per_chunk
    return steps / (time.perf_counter() - t0), compile_s


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller budgets (a few minutes)")
    ap.add_argument(
        "--smoke",
        action="store_true",
        help="a tiny budget, for the test that keeps this script working",
    )
    ap.add_argument("--json")
    args = ap.parse_args()
    import stable_baselines3

    print(
        f"# jax {jax.__version__} · SB3 {stable_baselines3.__version__} · {platform.processor() or platform.machine()} · "
        f"{os.cpu_count()} CPUs · {time.strftime('%Y-%m-%d')}"
    )
    ds = data.robot_dataset(seed=0)
    reward = Reward(ds)
    records = []
    sb3_steps = 128 if args.smoke else 1024 if args.quick else 8192
    print("\n| system | envs | env-steps/s | compile s |\n|---|---|---|---|")
    sb3 = {}
    for n in (1, 8):
        sb3[n] = sb3_rate(reward, n, sb3_steps)
        records.append({"system": "sb3", "envs": n, "steps_per_s": sb3[n]})
        print(f"| SB3 PPO | {n} | {sb3[n]:,.0f} | – |", flush=True)
    best = 0.0
    settings = (64,) if args.smoke else (64, 256, 1024) if args.quick else (64, 256, 1024, 4096)
    for n in settings:
        rate, comp = jaxsel_rate(reward, n, 1 if args.smoke else 2 if args.quick else 4)
        best = max(best, rate)
        records.append({"system": "jaxsel", "envs": n, "steps_per_s": rate, "compile_s": comp})
        print(f"| jaxsel PPO | {n} | {rate:,.0f} | {comp:.1f} |", flush=True)
    summary = {"sb3_steps_per_s": sb3[8], "jaxsel_steps_per_s": best, "ratio": best / sb3[8]}
    records.append(summary)
    print(f"\njaxsel best / SB3 (8 envs): {summary['ratio']:.1f}×")
    if args.json:
        write_json(args.json, records)


if __name__ == "__main__":
    main()
