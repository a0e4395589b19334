"""``python -m jaxsel.train``: train PPO feature selectors, pick the subset, write mask.json.

With no arguments: the embedded simulated robot dataset (all loads), one agent, defaults sized
to finish in about a minute on 2 CPU cores. A grid (``--grid lr=1e-4,1e-3 clip=0.2,0.3
--seeds 0,1``) trains every combination as one vmapped, compiled program, optionally sharded
over devices. Between jitted chunks of updates: RF calibration of the reward, metrics,
progress bar and orbax checkpoints; ``--resume`` continues from the newest good checkpoint
and ends with the same mask as an uninterrupted run.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import functools
import hashlib
import json
import shutil
import sys
import threading
import time
from concurrent.futures import Future
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsel import __version__, bitmask, data, plots
from jaxsel import env as E
from jaxsel.agents.config import (
    Hyperparams,
    TrainConfig,
    check_seed,
    expand_grid,
    load_toml,
    parse_grid,
    parse_seeds,
)
from jaxsel.agents.ppo import make_train
from jaxsel.errors import HelpFormatter, JaxselError, cli_main
from jaxsel.io.atomic import write_json, write_text
from jaxsel.io.checkpoint import Checkpoints
from jaxsel.io.export import mask_document, save_mask
from jaxsel.reward import METRICS, RewardConfig, RewardWeights, agreement
from jaxsel.reward.host import Reward
from jaxsel.search import select as S

OWN_FILES = {"mask.json", "metrics.jsonl", "run.json", "checkpoints"}
CURVE_KEYS = ("episodes", "episode_return", "value_loss", "n_features", "jaccard")


@dataclasses.dataclass
class RunSpec:
    """Everything that defines a run (and so its identity for --resume)."""

    config: TrainConfig
    base: Hyperparams
    grid: dict
    seeds: list
    weights: RewardWeights
    reward_config: RewardConfig
    devices: int = 1
    selection_starts: int = 16  # random starts for the greedy rollouts (plus the empty set)
    verify_top: int = 6  # candidates per agent re-scored by the RF judge
    polish_fits: int = S.POLISH_FITS  # RF fits of the local search that polishes the winner

    def resolved(self) -> dict:
        w = self.weights
        return {
            "train": dataclasses.asdict(self.config),
            "ppo": self.base.as_dict(),
            "grid": self.grid,
            "seeds": list(self.seeds),
            "reward": {
                "metric_weights": [float(x) for x in np.asarray(w.metric_weights)],
                **{
                    k: float(getattr(w, k))
                    for k in (
                        "lambda_cls",
                        "lambda_count",
                        "count_penalty",
                        "lambda_corr",
                        "corr_penalty",
                    )
                },
            },
            "reward_rows": dataclasses.asdict(self.reward_config),
            "selection": {
                "starts": self.selection_starts,
                "verify_top": self.verify_top,
                "polish_fits": self.polish_fits,
            },
        }

    def identity(self, fingerprint: dict) -> str:
        blob = json.dumps(
            {"config": self.resolved(), "data": fingerprint["sha256"]}, sort_keys=True
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- output folder


def prepare_out(out: Path, identity: str, resume: bool) -> None:
    """Refuse a folder that holds something else; on a fresh start clear this run's own files."""
    if out.exists() and not out.is_dir():
        raise JaxselError(f"--out {out} exists and is not a folder")
    entries = {p.name for p in out.iterdir()} if out.exists() else set()
    marker = out / "run.json"
    if entries and not marker.exists():
        raise JaxselError(
            f"--out {out} is not empty and holds no jaxsel run; choose another folder"
        )
    if marker.exists():
        try:
            other = json.loads(marker.read_text()).get("identity")
        except (json.JSONDecodeError, AttributeError):
            raise JaxselError(f"--out {out}: run.json is corrupt; choose another folder") from None
        if other != identity:
            raise JaxselError(
                f"--out {out} holds another run (different config or dataset, id {other}); choose another folder"
            )
    if resume:
        if not (out / "checkpoints").exists():
            raise JaxselError(f"--resume: no checkpoint in {out / 'checkpoints'}")
        return
    for name in entries:
        p = out / name
        if name in OWN_FILES or name.endswith(".png"):
            shutil.rmtree(p) if p.is_dir() else p.unlink()


# --------------------------------------------------------------------------- the loop


def _host(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def _agent_means(metrics: dict) -> tuple[list[dict], dict]:
    """Per-update agent-mean curves and per-chunk summaries from (A, U) metric arrays."""
    m = {k: np.asarray(v, dtype=np.float64) for k, v in metrics.items()}
    n_updates = next(iter(m.values())).shape[1]
    curves = [
        {
            k: float(np.nanmean(m[k][:, u])) if np.isfinite(m[k][:, u]).any() else None
            for k in CURVE_KEYS
        }
        for u in range(n_updates)
    ]
    summary = {}
    for k, v in m.items():
        finite = v[np.isfinite(v)]
        summary[k] = float(finite.mean()) if finite.size else None
    summary["episode_return_per_agent"] = [
        float(x) for x in np.nanmean(m["episode_return"], axis=1)
    ]
    if m["episode_return"].shape[0] > 1:  # a grid: each agent's own curves (paper Figs 4, 5)
        summary["updates_per_agent"] = {
            k: [[float(x) if np.isfinite(x) else None for x in row] for row in m[k]]
            for k in CURVE_KEYS
        }
    return curves, summary


def _calibrate(reward: Reward, visited, best_words, count: int, rng) -> dict:
    """RF-score new distinct visited subsets (and the best ones), refit the proxy→RF map."""
    d = reward.n_features
    words = np.asarray(visited["words"])[np.asarray(visited["done"])]
    masks = bitmask.unpack_np(np.unique(words.reshape(-1, words.shape[-1]), axis=0), d)
    new = [m for m in masks if bitmask.key_of(bitmask.pack_np(m)) not in reward.judge.cache]
    if len(new) > count:
        new = [new[i] for i in np.sort(rng.choice(len(new), count, replace=False))]
    best = bitmask.unpack_np(np.asarray(best_words), d)
    new += [m for m in best if bitmask.key_of(bitmask.pack_np(m)) not in reward.judge.cache]
    info = {"new_subsets": len(new)}
    if len(new) >= 3:  # out of sample for the current map
        ag = agreement(
            reward.proxy(np.array(new))["reward"], reward.rf_reward(np.array(new))["reward"]
        )
        info.update({f"holdout_{k}": v for k, v in ag.items()})
    if not new and not reward.judge.cache:
        return info
    cached = np.unique(
        np.concatenate([reward.rf_scored_masks(), np.array(new, bool).reshape(-1, d)]), axis=0
    )
    if len(cached) < 4:
        reward.rf_reward(cached)
        return info
    reward.params, stats = reward.fit_calibration(cached, reward.params)
    info.update(stats)
    return info


def _rf_cache_json(reward: Reward) -> list:
    return [[k.hex(), [float(x) for x in v]] for k, v in reward.judge.cache.items()]


def _rf_cache_load(reward: Reward, rows: list) -> None:
    reward.judge.cache = {bytes.fromhex(k): np.asarray(v, dtype=np.float64) for k, v in rows}


@functools.lru_cache(maxsize=8)
def compiled_train(config: TrainConfig):
    """Jitted, agent-vmapped ``init`` and ``run_chunk`` for a static config, built once per
    process so repeated runs (a selector in a grid search, a rerun) reuse compiled programs."""
    init, run_chunk = make_train(config)
    return (
        jax.jit(jax.vmap(init, in_axes=(0, 0, None))),
        jax.jit(jax.vmap(run_chunk, in_axes=(0, 0, None))),
    )


def train_run(
    dataset, spec: RunSpec, out: Path | None = None, resume: bool = False, progress: bool = True
) -> dict:
    """Train, select, export. Returns the mask document (also written to ``out``)."""
    t_start = time.perf_counter()
    config = spec.config.validate()
    fingerprint = dataset.fingerprint()
    identity = spec.identity(fingerprint)
    if out is not None:
        prepare_out(out, identity, resume)
        out.mkdir(parents=True, exist_ok=True)
        write_json(
            out / "run.json",
            {"identity": identity, "config": spec.resolved(), "dataset": fingerprint},
        )
    reward = Reward(dataset, spec.weights, spec.reward_config)
    hps, seeds, rows = expand_grid(spec.base, spec.grid, spec.seeds)
    n_agents = len(seeds)
    env_params = E.EnvParams(
        reward=reward.params,
        init_p=spec.base.init_p,
        max_steps=config.max_steps,
        init_mode=config.init_mode,
        init_size=config.init_size,
    )
    if config.init_mode == "fixed" and not 0 <= config.init_size <= dataset.n_features:
        raise JaxselError(f"init_size must lie in 0..{dataset.n_features}, got {config.init_size}")
    init_v, chunk_v = compiled_train(config)
    keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])
    runner = init_v(keys, hps, env_params)
    sharding = _agent_sharding(spec.devices, n_agents)
    if sharding is not None:
        runner, hps = jax.device_put((runner, hps), sharding)

    ckpt = (
        Checkpoints(out / "checkpoints", config.keep_checkpoints)
        if out is not None and config.checkpoint_every
        else None
    )
    start_chunk, lines, curves = 0, [], []
    if resume:
        if ckpt is None:
            raise JaxselError("--resume needs checkpoints (checkpoint_every > 0 and --out)")
        like = {"runner": runner, "calibration": reward.params.calibration}
        _, state, host = ckpt.restore_latest(like)
        if host.get("identity") != identity:
            raise JaxselError("--resume: the checkpoint is from a different config or dataset")
        runner = jax.tree_util.tree_map(jnp.asarray, state["runner"])
        if sharding is not None:
            runner = jax.device_put(runner, sharding)
        reward.params = reward.params.replace(
            calibration=jax.tree_util.tree_map(jnp.asarray, state["calibration"])
        )
        _rf_cache_load(reward, host["rf_cache"])
        start_chunk = int(host["chunk"])
        lines = _read_metrics(out / "metrics.jsonl", start_chunk)
        curves = [u for line in lines for u in line["updates"]]
        if host["skipped"]:
            print(
                f"warning: skipped unreadable checkpoint(s): {', '.join(host['skipped'])}",
                file=sys.stderr,
            )

    rc = spec.reward_config
    # The all-features test baseline depends on the data alone: fit it on a spare thread, one
    # core, while the training loop (mostly on the other) compiles and runs.
    test_all_job = _in_background(
        S.heldout_metrics,
        dataset,
        np.ones(dataset.n_features, bool),
        seed=rc.seed,
        trees=rc.rf_trees,
        n_jobs=1,
    )
    bar = _progress(config.num_chunks, start_chunk, progress)
    steps_per_chunk = config.num_envs * config.num_steps * config.updates_per_chunk
    for chunk in range(start_chunk, config.num_chunks):
        env_params = env_params.replace(reward=reward.params)
        t0 = time.perf_counter()
        runner, (metrics, visited) = chunk_v(runner, hps, env_params)
        metrics = _host(metrics)
        train_s = time.perf_counter() - t0
        chunk_curves, summary = _agent_means(metrics)
        curves += chunk_curves
        line = {
            "chunk": chunk,
            "updates": chunk_curves,
            "update": (chunk + 1) * config.updates_per_chunk,
            "env_steps_per_agent": (chunk + 1) * steps_per_chunk,
            **summary,
            "best_subset_per_agent": [
                np.flatnonzero(row).tolist()
                for row in bitmask.unpack_np(np.asarray(runner.best_words), dataset.n_features)
            ],
            "train_seconds": train_s,
        }
        if config.calibrate_every and (chunk + 1) % config.calibrate_every == 0:
            rng = np.random.default_rng([int(spec.seeds[0]), chunk, 5])
            t1 = time.perf_counter()
            line["calibration"] = _calibrate(
                reward, _host(visited), _host(runner.best_words), config.calibration_subsets, rng
            )
            line["calibration"]["seconds"] = time.perf_counter() - t1
        lines.append(line)
        if out is not None:
            with open(out / "metrics.jsonl", "a") as f:
                f.write(json.dumps(line) + "\n")
        if ckpt is not None and (
            (chunk + 1) % config.checkpoint_every == 0 or chunk + 1 == config.num_chunks
        ):
            host = {"chunk": chunk + 1, "identity": identity, "rf_cache": _rf_cache_json(reward)}
            ckpt.save(chunk + 1, {"runner": runner, "calibration": reward.params.calibration}, host)
        bar.update(1)
        bar.set_postfix(
            ret=f"{summary['episode_return']:.3f}", nfeat=f"{summary['n_features']:.1f}"
        )
    bar.close()
    if ckpt is not None:
        ckpt.close()

    env_params = env_params.replace(reward=reward.params)
    runner_host = _host(runner)
    sel = S.select(
        reward,
        runner_host,
        env_params,
        config.hidden,
        seeds,
        n_random=spec.selection_starts,
        verify_top=spec.verify_top,
        polish_fits=spec.polish_fits,
    )
    test_job = _in_background(S.heldout_metrics, dataset, sel.mask, seed=rc.seed, trees=rc.rf_trees)
    judge_all = reward.rf_metrics(np.ones((1, dataset.n_features), bool))[0]
    if out is not None:
        plots.training_curves(curves, out)
        plots.correlation_heatmap(dataset.train().X[:, sel.mask], _names(dataset, sel.mask), out)
    test, test_all = test_job.result(), test_all_job.result()
    doc = mask_document(
        dataset.feature_names,
        sel.mask,
        sel.feature_scores,
        metrics={
            "rf_test": test,
            "rf_test_all_features": test_all,
            "rf_validation": _named(sel.rf["metrics"]),
            "rf_validation_all_features": _named(judge_all),
            "proxy_validation": _named(sel.proxy["metrics"]),
        },
        reward={
            "rf": _reward_parts(sel.rf),
            "proxy": _reward_parts(sel.proxy),
            "weights": spec.resolved()["reward"],
            "polish": sel.polish,
        },
        config=spec.resolved() | {"run_id": identity, "dataset_meta": _jsonable(dataset.meta)},
        dataset=fingerprint,
        provenance={
            "jaxsel_version": __version__,
            "jax_version": jax.__version__,
            "seed": int(spec.seeds[0]),
            "seeds": [int(s) for s in spec.seeds],
            "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            "wall_clock_s": round(time.perf_counter() - t_start, 3),
            "rf_seconds": round(reward.judge.seconds, 3),
            "python": sys.version.split()[0],
            "platform": jax.default_backend(),
        },
        agents=[
            {
                "agent": a["agent"],
                "seed": int(seeds[a["agent"]]),
                "hyperparams": rows[a["agent"]],
                "rf_reward": a["rf_reward"],
                "rf_f1": a["rf_f1"],
                "selected": _names(dataset, a["mask"]),
                "final_episode_return": lines[-1]["episode_return_per_agent"][a["agent"]]
                if lines
                else None,
            }
            for a in sel.agents
        ],
    )
    if out is not None:
        save_mask(out / "mask.json", doc)
    return doc


def _names(dataset, mask) -> list[str]:
    return [n for n, m in zip(dataset.feature_names, mask, strict=True) if m]


def _in_background(fn, *args, **kwargs) -> Future:
    """``fn(*args, **kwargs)`` on a daemon thread; ``.result()`` waits for it and re-raises.
    For RF fits, whose tree building releases the GIL. A daemon, not a ThreadPoolExecutor's
    worker, so that a run that fails elsewhere exits at once instead of waiting for the fit."""
    job = Future()

    def run():
        try:
            job.set_result(fn(*args, **kwargs))
        except BaseException as e:  # handed to whoever waits on the result
            job.set_exception(e)

    threading.Thread(target=run, daemon=True).start()
    return job


def _named(vals) -> dict:
    return {k: float(v) for k, v in zip(METRICS, np.asarray(vals), strict=True)}


def _reward_parts(r) -> dict:
    return {
        "total": float(r["reward"]),
        "classification": float(r["classification"]),
        "n_features": float(r["n_features"]),
        "correlation": float(r["correlation"]),
    }


def _jsonable(obj):
    return json.loads(
        json.dumps(obj, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    )


def _read_metrics(path: Path, upto: int) -> list:
    """Lines of a metrics.jsonl for chunks before ``upto``; a torn last line is dropped. The
    file is rewritten with exactly those lines, so appends continue cleanly."""
    lines = []
    if path.exists():
        for raw in path.read_text().splitlines():
            try:
                line = json.loads(raw)
            except json.JSONDecodeError:
                continue
            if line.get("chunk", upto) < upto:
                lines.append(line)
    write_text(path, "".join(json.dumps(x) + "\n" for x in lines))
    return lines


def _agent_sharding(devices: int, n_agents: int):
    if devices <= 1:
        return None
    available = jax.devices()
    if devices > len(available):
        raise JaxselError(
            f"--devices {devices}: only {len(available)} device(s) visible "
            "(on CPU set XLA_FLAGS=--xla_force_host_platform_device_count=N)"
        )
    if n_agents % devices:
        raise JaxselError(f"{n_agents} agents do not split evenly over {devices} devices")
    mesh = jax.sharding.Mesh(np.array(available[:devices]), ("agents",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("agents"))


def _progress(total, initial, enabled):
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc="chunks",
        unit="chunk",
        file=sys.stderr,
        disable=not enabled,
    )


# --------------------------------------------------------------------------- CLI


def add_data_arguments(ap: argparse.ArgumentParser) -> None:
    """The data options shared by train, classify and baselines (read by dataset_from_args)."""
    src = ap.add_argument_group("data")
    src.add_argument(
        "--data",
        default="robot",
        help="'robot' (the embedded simulated robot) or a feature-table CSV/NPZ",
    )
    src.add_argument(
        "--signals", help="a raw signal log CSV/NPZ (one row a sample) instead of --data"
    )
    src.add_argument("--target", help="label column of --data / --signals (default: label)")
    src.add_argument(
        "--group", help="run/recording id column of --data (split keeps each group on one side)"
    )
    src.add_argument("--run-column", help="recording id column of --signals (default: run)")
    src.add_argument("--sample-rate", type=float, help="sampling rate in Hz of --signals")
    src.add_argument(
        "--channels", help="comma-separated channel columns of --signals (default: all others)"
    )
    src.add_argument(
        "--conditions", help="robot loads in kg, e.g. 1+2+3 (default: all of 1, 2, 3, 5)"
    )
    src.add_argument(
        "--split", choices=["block", "run"], default="block", help="robot/signals split unit"
    )
    src.add_argument("--test-size", type=float, default=0.3, help="held-out fraction")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m jaxsel.train",
        description=__doc__.split("\n\n")[0].split(": ", 1)[1],
        formatter_class=HelpFormatter,
    )
    add_data_arguments(ap)
    run = ap.add_argument_group("run")
    run.add_argument("--out", default="runs/robot", help="output folder")
    run.add_argument(
        "--config",
        help="TOML with [train], [ppo], [reward], [reward_rows] and [selection] sections (as in "
        "mask.json's config); flags override it",
    )
    run.add_argument(
        "--seed", type=int, default=0, help="seed of the data split, reward rows and the agent"
    )
    run.add_argument(
        "--seeds", help="comma-separated agent seeds for a grid (overrides --seed for agents)"
    )
    run.add_argument(
        "--grid", nargs="+", metavar="NAME=V1,V2", help="hyperparameter grid: lr, clip, ent, gamma"
    )
    run.add_argument(
        "--devices", type=int, default=1, help="shard the agents over this many devices"
    )
    run.add_argument(
        "--resume", action="store_true", help="continue from the newest good checkpoint in --out"
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument(
        "--polish-fits",
        type=int,
        help="budget, in RF fits (~0.4 s each on the robot data; a 10-tree screen counts "
        "15/105 of one), of the local search that polishes the selected subset; 0: off "
        f"(default {RunSpec.polish_fits})",
    )
    hp = ap.add_argument_group("training (defaults from TrainConfig / Hyperparams)")
    hp.add_argument(
        "--total-steps", type=int, help=f"env steps per agent (default {TrainConfig.total_steps})"
    )
    hp.add_argument(
        "--num-envs", type=int, help=f"parallel envs per agent (default {TrainConfig.num_envs})"
    )
    hp.add_argument("--lr", type=float, help=f"learning rate (default {Hyperparams.lr})")
    hp.add_argument("--clip", type=float, help=f"PPO clip range (default {Hyperparams.clip_eps})")
    hp.add_argument(
        "--ent-coef", type=float, help=f"entropy bonus (default {Hyperparams.ent_coef})"
    )
    return ap


def spec_from_args(args) -> RunSpec:
    check_seed(args.seed)
    doc = load_toml(args.config) if args.config else {}
    train_kw = dict(doc.get("train", {}))
    if isinstance(train_kw.get("hidden"), list):
        train_kw["hidden"] = tuple(train_kw["hidden"])
    if args.total_steps is not None:
        train_kw["total_steps"] = args.total_steps
    if args.num_envs is not None:
        train_kw["num_envs"] = args.num_envs
    try:
        config = TrainConfig(**train_kw)
    except TypeError as exc:
        raise JaxselError(f"bad [train] config: {exc}") from None
    config.validate()
    selection = dict(doc.get("selection", {}))
    if args.polish_fits is not None:
        if args.polish_fits < 0:
            raise JaxselError(f"--polish-fits must be at least 0, got {args.polish_fits}")
        selection["polish_fits"] = args.polish_fits
    for key, least in (("starts", 0), ("verify_top", 1), ("polish_fits", 0)):
        v = selection.get(key, 0 if key == "starts" else least)
        if isinstance(v, bool) or not isinstance(v, int) or v < least:
            raise JaxselError(f"selection {key} must be an integer ≥ {least}, got {v!r}")
    try:
        reward_config = RewardConfig(**doc.get("reward_rows", {}), seed=args.seed).validate()
    except TypeError as exc:
        raise JaxselError(f"bad [reward_rows] config: {exc}") from None
    ppo_kw = dict(doc.get("ppo", {}))
    for flag, field in (("lr", "lr"), ("clip", "clip_eps"), ("ent_coef", "ent_coef")):
        if getattr(args, flag) is not None:
            ppo_kw[field] = getattr(args, flag)
    for k, v in ppo_kw.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise JaxselError(f"[ppo] {k} must be a number, got {v!r}")
    base = Hyperparams(**{k: float(v) for k, v in ppo_kw.items()}).validate()
    weights = RewardWeights.default(**doc.get("reward", {}))
    seeds = parse_seeds(args.seeds) if args.seeds else [args.seed]
    if args.devices < 1:
        raise JaxselError(f"--devices must be at least 1, got {args.devices}")
    return RunSpec(
        config=config,
        base=base,
        grid=parse_grid(args.grid),
        seeds=seeds,
        weights=weights,
        reward_config=reward_config,
        devices=args.devices,
        selection_starts=selection.get("starts", RunSpec.selection_starts),
        verify_top=selection.get("verify_top", RunSpec.verify_top),
        polish_fits=selection.get("polish_fits", RunSpec.polish_fits),
    )


# Data options and the sources they apply to: one given for another source is refused, not
# silently ignored.
_DATA_OPTIONS = {
    "target": ("table", "signals"),
    "group": ("table",),
    "run_column": ("signals",),
    "sample_rate": ("signals",),
    "channels": ("signals",),
    "conditions": ("robot",),
}
_SOURCE_NAMES = {"robot": "--data robot", "table": "--data FILE", "signals": "--signals"}


def _check_data_options(args) -> str:
    """The data source the arguments name ('robot', 'table' or 'signals'); a one-line error for
    an option that does not apply to it."""
    if args.signals and args.data != "robot":
        raise JaxselError("give --data FILE or --signals, not both")
    source = "signals" if args.signals else "robot" if args.data == "robot" else "table"
    for name, sources in _DATA_OPTIONS.items():
        if getattr(args, name, None) is not None and source not in sources:
            flag = "--" + name.replace("_", "-")
            where = " or ".join(_SOURCE_NAMES[s] for s in sources)
            raise JaxselError(f"{flag} applies only to {where}, not {_SOURCE_NAMES[source]}")
    return source


def dataset_from_args(args):
    if not 0 < args.test_size < 1:
        raise JaxselError(f"--test-size must lie in (0, 1), got {args.test_size}")
    check_seed(args.seed)
    source = _check_data_options(args)
    target = args.target if args.target is not None else "label"
    if source == "signals":
        channels = [c.strip() for c in args.channels.split(",")] if args.channels else None
        log = data.load_signals(
            args.signals,
            label=target,
            run=args.run_column if args.run_column is not None else "run",
            sample_rate_hz=args.sample_rate,
            channels=channels,
        )
        return data.dataset_from_signals(
            log, split=args.split, test_size=args.test_size, seed=args.seed
        )
    if source == "robot":
        return data.robot_dataset(
            data.parse_loads(args.conditions),
            seed=args.seed,
            split=args.split,
            test_size=args.test_size,
        )
    return data.load_table(
        args.data, target=target, group=args.group, test_size=args.test_size, seed=args.seed
    )


def summary_text(doc: dict, out) -> str:
    m = doc["metrics"]
    lines = [
        f"selected {len(doc['selected'])}/{len(doc['feature_names'])}: {', '.join(doc['selected'])}",
        f"RF-verified (held-out reward rows) macro-F1 {m['rf_validation']['f1']:.3f} "
        f"(all features {m.get('rf_validation_all_features', {}).get('f1', float('nan')):.3f}), reward {doc['reward']['rf']['total']:.4f}",
        f"test macro-F1 {m['rf_test']['f1']:.3f} (all features {m['rf_test_all_features']['f1']:.3f}), "
        f"accuracy {m['rf_test']['accuracy']:.3f}",
        f"wall-clock {doc['provenance']['wall_clock_s']:.1f} s",
    ]
    if out is not None:
        lines.append(f"wrote {Path(out) / 'mask.json'}")
    return "\n".join(lines)


@cli_main
def main(argv=None):
    args = build_parser().parse_args(argv)
    spec = spec_from_args(args)
    if spec.devices > len(jax.devices()):
        raise JaxselError(
            f"--devices {spec.devices}: {len(jax.devices())} device(s) visible "
            "(on CPU set XLA_FLAGS=--xla_force_host_platform_device_count=N)"
        )
    dataset = dataset_from_args(args)
    out = Path(args.out)
    doc = train_run(dataset, spec, out=out, resume=args.resume, progress=not args.no_progress)
    print(summary_text(doc, out))


if __name__ == "__main__":
    main()
