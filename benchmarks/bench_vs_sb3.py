"""Training throughput: Stable-Baselines3 PPO vs jaxsel PPO on the same env and reward.

    python benchmarks/bench_vs_sb3.py [--quick] [--json OUT.json]

SB3 PPO (MlpPolicy, tanh 64×64, lr 1e-3, clip 0.2, γ 0.95, GAE 0.95, 4 epochs, n_steps 16) on
``benchmarks/gym_env.py`` with 1 and 8 DummyVecEnv envs, vs jaxsel's compiled PPO with 64 …
4096 envs, both on the robot dataset (all loads) with the uncalibrated proxy reward. Rates are
steady-state env-steps/s: jaxsel's first chunk (compile) is timed separately and excluded; SB3
gets a warm-up ``learn`` first. Then where jaxsel's step time goes (the batch proxy timed
alone), and the wall-clock for each to reach a mean episode return (``--target-return``; SB3
over its last 100 episodes, jaxsel per update of 64 envs; both capped). Needs the ``bench``
extra: ``pip install -e ".[bench]"``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).parent))

from gym_env import FeatureSelectionEnv  # noqa: E402
from machine import machine_line  # noqa: E402
from program_timing import time_chunks  # noqa: E402

from jaxsel import bitmask, data  # noqa: E402
from jaxsel import env as E  # noqa: E402
from jaxsel.agents.config import Hyperparams, TrainConfig, expand_grid  # noqa: E402
from jaxsel.io.atomic import write_json  # noqa: E402
from jaxsel.reward.host import Reward  # noqa: E402
from jaxsel.run.training import compiled_train  # noqa: E402


def _sb3_model(venv, seed=0):
    import torch
    from stable_baselines3 import PPO

    n_envs = venv.num_envs
    return PPO(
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


def sb3_rate(reward, n_envs, steps, seed=0):
    import torch
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(os.cpu_count() or 1)
    venv = make_vec_env(lambda: FeatureSelectionEnv(reward), n_envs=n_envs, seed=seed)
    model = _sb3_model(venv, seed)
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
    compile_s, timed = time_chunks(reward, config, hps, seeds, chunks)
    steps = chunks * num_envs * 16 * updates_per_chunk
    return steps / timed, compile_s


def _per_call_us(f, args, per: int, repeats: int = 10) -> float:
    jax.block_until_ready(f(*args))  # compile
    t0 = time.perf_counter()
    for _ in range(repeats):
        out = f(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - t0) / repeats / per * 1e6


def step_profile(reward, num_envs: int) -> dict:
    """µs per env of the vmapped env step alone, of its rank-1 reward (add a feature and
    score), and the reset pool's batch evaluation spread over an update's steps."""
    from jaxsel.reward import incremental as inc

    params = E.EnvParams(reward=reward.params, init_p=0.1)
    pooled = E.with_initial_pool(jax.random.PRNGKey(0), params, max(num_envs, 64))
    keys = jax.random.split(jax.random.PRNGKey(1), num_envs)
    _, states = jax.vmap(E.reset, in_axes=(0, None))(keys, pooled)
    actions = jax.random.randint(jax.random.PRNGKey(2), (num_envs,), 0, reward.n_features)
    step = jax.jit(jax.vmap(E.step, in_axes=(0, 0, 0, None)))
    env_us = _per_call_us(step, (keys, states, actions, pooled), num_envs)
    masks = jax.vmap(bitmask.unpack, in_axes=(0, None))(states.words, reward.n_features)

    def rank1(p, cache, j, m):
        return inc.score(p, inc.add_feature(p, cache, j), m)

    r1 = jax.jit(jax.vmap(rank1, in_axes=(None, 0, 0, 0)))
    reward_us = _per_call_us(r1, (reward.params, states.cache, actions, masks), num_envs)
    pool = jax.jit(E.with_initial_pool, static_argnums=2)
    pool_us = _per_call_us(pool, (jax.random.PRNGKey(3), params, max(num_envs, 64)), 16 * num_envs)
    return {"env_step_us": env_us, "reward_us": reward_us, "pool_us": pool_us}


def sb3_time_to_return(reward, target: float, cap_s: float, n_envs: int = 8, window: int = 100):
    """Seconds until SB3's mean return over the last ``window`` episodes reaches ``target``
    (None if ``cap_s`` ran out first), and the best such mean seen."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(os.cpu_count() or 1)
    venv = make_vec_env(lambda: FeatureSelectionEnv(reward), n_envs=n_envs, seed=0)
    model = _sb3_model(venv)
    state = {"t": None, "best": -float("inf")}
    t0 = time.perf_counter()

    class Watch(BaseCallback):
        def _on_rollout_end(self) -> None:
            buf = [e["r"] for e in self.model.ep_info_buffer][-window:]
            if len(buf) >= window:
                mean = sum(buf) / len(buf)
                state["best"] = max(state["best"], mean)
                if state["t"] is None and mean >= target:
                    state["t"] = time.perf_counter() - t0

        def _on_step(self) -> bool:
            return state["t"] is None and time.perf_counter() - t0 < cap_s

    model.learn(10**9, callback=Watch())
    return state["t"], state["best"], time.perf_counter() - t0


def jaxsel_time_to_return(reward, target: float, cap_s: float, num_envs: int = 64):
    """Seconds (compile included, and without it) until jaxsel's per-update mean episode
    return reaches ``target``; None if ``cap_s`` ran out first."""
    config = TrainConfig(
        num_envs=num_envs, num_steps=16, updates_per_chunk=1, total_steps=10**9, calibrate_every=0
    )
    hps, _, _ = expand_grid(Hyperparams(), {}, [0])
    env_params = E.EnvParams(reward=reward.params, init_p=0.1)
    init_v, chunk_v = compiled_train(config)
    t0 = time.perf_counter()
    rs = init_v(jax.numpy.stack([jax.random.PRNGKey(0)]), hps, env_params)
    t_first = None
    best = -float("inf")
    while time.perf_counter() - t0 < cap_s:
        rs, (metrics, _) = chunk_v(rs, hps, env_params)
        ret = float(jax.numpy.nanmean(metrics["episode_return"]))
        if t_first is None:
            t_first = time.perf_counter() - t0  # the first update carries the compile
        best = max(best, ret)
        if ret >= target:
            return time.perf_counter() - t0, t_first, best
    return None, t_first, best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller budgets (a few minutes)")
    ap.add_argument(
        "--smoke",
        action="store_true",
        help="a tiny budget, for the test that keeps this script working",
    )
    ap.add_argument(
        "--target-return",
        type=float,
        default=0.12,
        help="mean episode return both must reach for the time-to-target row",
    )
    ap.add_argument("--json")
    args = ap.parse_args()
    print(machine_line())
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
    print(f"\njaxsel best / SB3 (8 envs): {summary['ratio']:.1f}×")
    print(
        "\nwhere jaxsel's step goes (the vmapped env step, its rank-1 reward and the reset"
        " pool's batch evaluation, each timed alone; PPO = the rest: policy, GAE, updates)"
    )
    print(
        "\n| envs | µs per env-step | env step µs | of which reward µs | pool µs | PPO µs |"
        "\n|---|---|---|---|---|---|"
    )
    for r in [x for x in records if x["system"] == "jaxsel"]:
        n = r["envs"]
        per_step = 1e6 / r["steps_per_s"]
        prof = step_profile(reward, n)
        r |= prof
        rest = per_step - prof["env_step_us"] - prof["pool_us"]
        print(
            f"| {n} | {per_step:.1f} | {prof['env_step_us']:.1f} | {prof['reward_us']:.1f} | "
            f"{prof['pool_us']:.1f} | {rest:.1f} |",
            flush=True,
        )
    cap = 5 if args.smoke else 120 if args.quick else 600
    target = args.target_return
    t_sb3, best_sb3, ran = sb3_time_to_return(reward, target, cap)
    t_jx, t_first, best_jx = jaxsel_time_to_return(reward, target, cap)
    fmt = lambda t: f"{t:.1f} s" if t is not None else f"not within {cap} s"  # noqa: E731
    print(
        f"\ntime to a mean episode return of {target}: SB3 (8 envs, last 100 episodes) "
        f"{fmt(t_sb3)} (best {best_sb3:.3f}); jaxsel (64 envs, per update) {fmt(t_jx)} "
        f"(first update with compile {t_first:.1f} s; best {best_jx:.3f})"
    )
    summary |= {
        "target_return": target,
        "sb3_seconds_to_target": t_sb3,
        "jaxsel_seconds_to_target": t_jx,
        "jaxsel_compile_s": t_first,
        "time_cap_s": cap,
    }
    records.append(summary)
    if args.json:
        write_json(args.json, records)


if __name__ == "__main__":
    main()
