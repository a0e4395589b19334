"""The run's training stage: the agents built from the spec (sharded if asked), trained in
jitted chunks with a calibration round between some of them, each chunk a ``metrics.jsonl``
line and a checkpoint; ``resume`` puts a checkpoint's state back first. The state a run
carries between chunks is one value, ``Training``, whose device part a checkpoint saves."""

from __future__ import annotations

import dataclasses
import functools
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsel import bitmask, distributed
from jaxsel import env as E
from jaxsel.agents.config import CHECKPOINT_AFTER_S, TrainConfig, expand_grid
from jaxsel.agents.ppo import make_train, rescore
from jaxsel.errors import JaxselError
from jaxsel.io.checkpoint import Checkpoints
from jaxsel.io.run_folder import append_metrics, read_metrics
from jaxsel.progress import progress_bar, stage
from jaxsel.reward.calibrate import calibrate, visited_masks
from jaxsel.reward.host import Reward
from jaxsel.run.inputs import RunInputs
from jaxsel.search.polish import best_judged
from jaxsel.search.teacher_trial import keep_trial, stored_trial, teacher_trial, trial_path

CURVE_KEYS = ("episodes", "episode_return", "value_loss", "n_features", "jaccard")


@dataclasses.dataclass
class Training:
    """What a run carries between chunks. The reward's params live in ``reward`` alone; the
    env's params are ``env_base`` with them (``env_params``)."""

    inputs: RunInputs
    reward: Reward
    env_base: E.EnvParams
    hps: object  # stacked Hyperparams, one row per agent
    seeds: list
    grid_rows: list
    runner: object
    sharding: object
    start_chunk: int = 0
    lines: list = dataclasses.field(default_factory=list)
    curves: list = dataclasses.field(default_factory=list)
    teacher: dict | None = None  # the masked network's training seconds, and its trial's verdict

    @property
    def spec(self):
        return self.inputs.spec

    def env_params(self) -> E.EnvParams:
        return self.env_base.replace(reward=self.reward.params)

    def device_state(self) -> dict:
        """The part of the state a checkpoint saves as arrays."""
        return {"runner": self.runner, "calibration": self.reward.params.calibration}


def build(inputs: RunInputs) -> Training:
    """The reward on the screened data, and the agents' initial state (sharded if asked)."""
    spec, dataset, groups = inputs.spec, inputs.dataset, inputs.groups
    config = spec.config
    count_weights = None if groups is None else groups.count_weights(spec.selection.count_by)
    hps, seeds, grid_rows = expand_grid(spec.base, spec.grid, spec.seeds)
    sharding = agent_sharding(spec.devices, len(seeds))  # refused before the reward's fit
    reward = Reward(
        dataset, spec.weights, spec.reward_config, forced=inputs.forced, count_weights=count_weights
    )
    teacher = None
    seed = spec.reward_config.seed
    trial_at = trial_path(reward, seed) if reward.teacher_mode == "auto" else None
    kept = stored_trial(trial_at)
    if kept is not None and kept["chosen"] == "rf":  # it lost on these rows: no network
        reward.drop_teacher()
        teacher = {"training_seconds": 0.0, "trial": kept}
    elif reward.teacher_mode != "rf":
        reward.masked_network()  # trained before the trial, so its seconds are its own
        teacher = {"training_seconds": round(reward.teacher_seconds, 3)}
        if kept is not None:
            reward.adopt_teacher()
            teacher["trial"] = kept
        elif reward.teacher_mode == "auto":
            teacher["trial"] = teacher_trial(reward, seed)
            keep_trial(trial_at, teacher["trial"])
    env_base = E.EnvParams(
        reward=reward.params,
        init_p=spec.base.init_p,
        max_steps=config.max_steps,
        init_mode=config.init_mode,
        init_size=config.init_size,
        start_features=config.start_features,
        forced=tuple(int(i) for i in np.flatnonzero(inputs.forced)),
        groups=None if groups is None else jnp.asarray(groups.padded()),
    )
    init_v, _ = compiled_train(config)
    keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])
    runner = init_v(keys, hps, env_base)
    if sharding is not None:
        runner, hps = distributed.to_global((runner, hps), sharding)
    return Training(
        inputs, reward, env_base, hps, seeds, grid_rows, runner, sharding, teacher=teacher
    )


def resume(run: Training, ckpt: Checkpoints | None, identity: str, out: Path) -> None:
    """Continue from the newest good checkpoint: agents, map, judged subsets, metrics."""
    if ckpt is None:
        raise JaxselError(
            "resume needs checkpoints (checkpoint_every > 0 and an out folder)", "resume"
        )
    _, state, host = ckpt.restore_latest(run.device_state())
    if host.get("identity") != identity:
        raise JaxselError("resume: the checkpoint is from a different config or dataset", "resume")
    if distributed.multi_process():  # restored onto the global mesh, as saved
        run.runner = state["runner"]
    else:
        run.runner = jax.tree_util.tree_map(jnp.asarray, state["runner"])
        if run.sharding is not None:
            run.runner = jax.device_put(run.runner, run.sharding)
    run.reward.params = run.reward.params.replace(
        calibration=jax.tree_util.tree_map(jnp.asarray, state["calibration"])
    )
    run.reward.restore_cache_state(host)
    run.start_chunk = int(host["chunk"])
    run.lines = read_metrics(out / "metrics.jsonl", run.start_chunk, distributed.is_primary())
    run.curves = [u for line in run.lines for u in line["updates"]]
    if host["skipped"] and distributed.is_primary():
        print(
            f"warning: skipped unreadable checkpoint(s): {', '.join(host['skipped'])}",
            file=sys.stderr,
        )


def train(
    run: Training, out: Path | None, ckpt: Checkpoints | None, identity: str, progress: bool
) -> None:
    """The jitted chunks of updates, with calibration, metrics and checkpoints between; with
    ``patience``, until the best RF-judged reward stops rising (``early_stop``)."""
    config = run.spec.config
    if run.lines and run.lines[-1].get("stopped"):  # resumed after an early stop
        return
    _, chunk_fn = compiled_train(config, run.sharding)
    if run.start_chunk < config.num_chunks:
        with stage("compiling the training program", progress):
            chunk_fn.compile(run.runner, run.hps, distributed.replicated(run.env_params()))
    bar = progress_bar(config.num_chunks, run.start_chunk, progress)
    due = _checkpoint_rule(config, resumed=run.start_chunk > 0)
    for chunk in range(run.start_chunk, config.num_chunks):
        t0 = time.perf_counter()
        run.runner, (metrics, visited) = chunk_fn(
            run.runner, run.hps, distributed.replicated(run.env_params())
        )
        line = chunk_line(run, chunk, _host(metrics), time.perf_counter() - t0)
        if config.calibrate_every and (chunk + 1) % config.calibrate_every == 0:
            line["calibration"] = calibration_round(run, _host(visited), chunk)
            why = early_stop(run.lines + [line], config.patience)
            if why:
                line["stopped"] = why
        run.lines.append(line)
        append_metrics(out, line)
        last = chunk + 1 == config.num_chunks or "stopped" in line
        if ckpt is not None and due(chunk, last):
            host = {"chunk": chunk + 1, "identity": identity, **run.reward.cache_state()}
            ckpt.save(chunk + 1, run.device_state(), host)
        bar.update(1)
        bar.set_postfix(ret=f"{line['episode_return']:.3f}", nfeat=f"{line['n_features']:.1f}")
        if "stopped" in line:
            break
    bar.close()


def _checkpoint_rule(config, resumed: bool):
    """``due(chunk, last)``: whether to checkpoint after ``chunk``. Every ``checkpoint_every``
    chunks and after the last; ``"auto"``: after each chunk once training has run
    ``CHECKPOINT_AFTER_S`` (the slowest process's clock, so that all save together), at once
    after a resume."""
    every = config.checkpoint_every
    if every != "auto":
        return lambda chunk, last: (chunk + 1) % every == 0 or last
    start = time.perf_counter()
    long_enough = [resumed]

    def due(chunk, last):
        if not long_enough[0]:
            ran = max(distributed.each_process(time.perf_counter() - start))
            long_enough[0] = ran >= CHECKPOINT_AFTER_S
        return long_enough[0]

    return due


def calibration_round(run: Training, visited: dict, chunk: int) -> dict:
    """A calibration of the reward's map on the chunk's visited subsets and the agents' best,
    then the agents' scores rescored under the new map; what it did, for the metrics line."""
    rng = np.random.default_rng([int(run.spec.seeds[0]), chunk, 5])
    t1 = time.perf_counter()
    d = run.reward.n_features
    best = bitmask.unpack_np(_host(run.runner.best_words), d)
    info = calibrate(
        run.reward, visited_masks(visited, d), best, run.spec.config.calibration_subsets, rng
    )
    run.runner = compiled_rescore(run.sharding)(
        run.runner, run.hps, distributed.replicated(run.env_params())
    )
    info["seconds"] = time.perf_counter() - t1
    judged = best_judged(run.reward)
    info["best_rf_reward"] = None if judged is None else judged[0]
    return info


def early_stop(lines: list[dict], patience: int) -> str | None:
    """Why training stops after the last of ``lines``, or None: the best RF-judged reward (a
    calibration's ``best_rf_reward``) has not risen over the last ``patience`` calibrations."""
    best = [
        x["calibration"]["best_rf_reward"]
        for x in lines
        if x.get("calibration", {}).get("best_rf_reward") is not None
    ]
    if not patience or len(best) <= patience:
        return None
    before = max(best[:-patience])
    if max(best[-patience:]) > before + 1e-12:
        return None
    return (
        f"early stop: the best RF-judged reward ({before:.4f}) has not risen for {patience} "
        f"calibration(s)"
    )


def chunk_line(run: Training, chunk: int, metrics: dict, train_s: float) -> dict:
    """The metrics.jsonl line of one chunk (its per-update curves join the run's)."""
    config = run.spec.config
    chunk_curves, summary = agent_means(metrics)
    run.curves += chunk_curves
    steps_per_chunk = config.num_envs * config.num_steps * config.updates_per_chunk
    best = bitmask.unpack_np(_host(run.runner.best_words), run.reward.n_features)
    return {
        "chunk": chunk,
        "updates": chunk_curves,
        "update": (chunk + 1) * config.updates_per_chunk,
        "env_steps_per_agent": (chunk + 1) * steps_per_chunk,
        **summary,
        "best_subset_per_agent": [np.flatnonzero(row).tolist() for row in best],
        "train_seconds": train_s,
    }


def agent_means(metrics: dict) -> tuple[list[dict], dict]:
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


def _host(tree):
    """Numpy copies, whole on every process (``distributed.gather``)."""
    return distributed.gather(tree)


class OverAgents:
    """``fn(state, hp, env_params)`` of one agent applied to every agent of a leading agents'
    axis by one jitted program of one agent (``program``), called agent after agent. Sharded,
    each device of this process runs it on its own agents (async dispatch runs the devices
    side by side) and the outputs are sharded as the inputs were. The per-agent computation
    is thus the same on every device layout and for any number of agents (a program vmapped
    over a device's agents compiles differently for 4 agents than for 2, a program
    partitioned over devices differently from one device's, and float rounding grows through
    training), and a grid of any size compiles one program."""

    def __init__(self, program, sharding=None):
        self.program = program  # ``one_agent(fn)``
        self.sharding = sharding

    def __call__(self, xs, hps, env_params):
        if self.sharding is None:
            return self._each(xs, hps, env_params)
        leaves, treedef = jax.tree_util.tree_flatten((xs, hps))
        shards = [{s.device: s.data for s in leaf.addressable_shards} for leaf in leaves]
        mine = self.sharding.addressable_devices
        outs = [
            self._each(
                *jax.tree_util.tree_unflatten(treedef, [by[device] for by in shards]),
                jax.device_put(env_params, device),
            )
            for device in self.sharding.mesh.devices.flat
            if device in mine
        ]
        n_agents = leaves[0].shape[0]
        return jax.tree_util.tree_map(
            lambda *parts: jax.make_array_from_single_device_arrays(
                (n_agents, *parts[0].shape[1:]), self.sharding, list(parts)
            ),
            *outs,
        )

    def compile(self, xs, hps, env_params) -> None:
        """Compile the one-agent program for these arguments now (the calls that follow reuse
        it); sharded, the first call compiles it on each device."""
        if self.sharding is not None:
            return
        n = jax.tree_util.tree_leaves(xs)[0].shape[0]
        x, hp = (xs, hps) if n == 1 else _split((xs, hps), n)[0]
        self.program.lower(x, hp, env_params).compile()

    def _each(self, xs, hps, env_params):
        n = jax.tree_util.tree_leaves(xs)[0].shape[0]
        if n == 1:
            return self.program(xs, hps, env_params)
        outs = [self.program(x, hp, env_params) for x, hp in _split((xs, hps), n)]
        return _join(outs)


@functools.partial(jax.jit, static_argnums=1)
def _split(tree, n: int):
    """``n`` one-agent slices of a tree with a leading agents' axis, in one dispatch."""
    return tuple(jax.tree_util.tree_map(lambda x, i=i: x[i : i + 1], tree) for i in range(n))


@jax.jit
def _join(parts):
    return jax.tree_util.tree_map(lambda *p: jnp.concatenate(p), *parts)


def one_agent(fn):
    """The jitted program of ``fn(state, hp, env_params)`` on a block of one agent."""
    return jax.jit(jax.vmap(fn, in_axes=(0, 0, None)))


def compiled_rescore(sharding=None):
    """``ppo.rescore`` over the agents (``OverAgents``): run after each refit of the
    calibration map (its program built once, so that each refit reuses the compiled one)."""
    return OverAgents(_rescore_program(), sharding)


@functools.lru_cache(maxsize=1)
def _rescore_program():
    return one_agent(rescore)


def compiled_train(config: TrainConfig, sharding=None):
    """``init`` and ``run_chunk`` over the agents (``OverAgents``; ``init`` unsharded) for a
    static config. Their one-agent programs are built once per ``config.program_key()`` and
    process, so repeated runs (a selector in a grid search, a rerun, a longer run) and every
    layout reuse them."""
    init, run_chunk = train_programs(config.program_key())
    num_updates = jnp.int32(config.num_updates)
    return (
        OverAgents(lambda keys, hps, env_params: init(keys, hps, env_params, num_updates)),
        OverAgents(run_chunk, sharding),
    )


@functools.lru_cache(maxsize=8)
def train_programs(key: TrainConfig):
    """The jitted one-agent programs ``init(keys, hps, env_params, num_updates)`` and
    ``run_chunk(state, hps, env_params)`` of a ``TrainConfig.program_key()``."""
    init, run_chunk = make_train(key)
    return jax.jit(jax.vmap(init, in_axes=(0, 0, None, None))), one_agent(run_chunk)


def agent_sharding(devices: int, n_agents: int):
    """The agents' axis split over ``devices`` devices (of every process, where the run spans
    processes); None for one device of one process."""
    if distributed.multi_process():
        chosen = distributed.global_devices(devices)
    elif devices <= 1:
        return None
    else:
        available = jax.devices()
        if devices > len(available):
            raise JaxselError(
                f"devices {devices}: only {len(available)} device(s) visible "
                "(on CPU set XLA_FLAGS=--xla_force_host_platform_device_count=N)",
                "devices",
            )
        chosen = available[:devices]
    devices = len(chosen)
    if n_agents % devices:
        raise JaxselError(f"{n_agents} agents do not split evenly over {devices} devices")
    mesh = jax.sharding.Mesh(np.array(chosen), ("agents",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("agents"))
