"""The training run: build the reward and the agents, train in jitted chunks with RF
calibration, metrics and orbax checkpoints between them, select the subset, measure it on the
test split and write ``mask.json``. ``--resume`` continues from the newest good checkpoint and
ends with the same mask as an uninterrupted run.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import functools
import hashlib
import json
import shutil
import sys
import threading
import time
import warnings
from concurrent.futures import Future
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsel import __version__, bitmask, distributed, plots
from jaxsel import env as E
from jaxsel import groups as G
from jaxsel.agents.config import Hyperparams, TrainConfig, expand_grid
from jaxsel.agents.ppo import make_train, rescore
from jaxsel.errors import JaxselError
from jaxsel.io.atomic import write_json, write_text
from jaxsel.io.checkpoint import Checkpoints
from jaxsel.io.export import (
    jsonable,
    mask_document,
    named_metrics,
    reward_parts,
    save_mask,
    widen_document,
)
from jaxsel.reward import RewardConfig, RewardWeights, agreement, compact
from jaxsel.reward.host import Reward, check_task
from jaxsel.reward.metrics import headline
from jaxsel.reward.rows import screen_columns
from jaxsel.search import select as S
from jaxsel.search.polish import POLISH_FITS, best_judged
from jaxsel.stability import stability_section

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
    polish_fits: int = POLISH_FITS  # RF fits of the local search that polishes the winner
    # A front's other points' polish (the reward's own λ's gets polish_fits): 0, by default,
    # keeps the front's RF cost near one run's (``docs/decisions.md``).
    front_polish_fits: int = 0
    constant_columns: str = "drop"  # a column flat on the rows it is fitted on: drop | error
    k: int | None = None  # select exactly k features (``select(k=)``); None: as many as pay
    keep_features: tuple = ()  # names every subset holds, counted in its size (``forced``)
    stability: int = 0  # the selection repeated on this many block bootstrap resamples
    # Feature groups selected whole: "prefix" (one per signal of a signal log) or
    # {name: [column, ...]}; None: every column alone (``jaxsel.groups``).
    groups: object = None
    count_by: str = "groups"  # what the count penalty counts where there are groups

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
            "reward_rows": self.reward_config.as_dict(),
            "selection": {
                "starts": self.selection_starts,
                "verify_top": self.verify_top,
                "polish_fits": self.polish_fits,
                "constant_columns": self.constant_columns,
            }
            | ({} if self.k is None else {"k": self.k})
            | ({"keep_features": list(self.keep_features)} if self.keep_features else {})
            | ({"stability": self.stability} if self.stability else {})
            | ({"groups": self.groups, "count_by": self.count_by} if self.groups else {})
            | (
                {"front_polish_fits": self.front_polish_fits}
                if "count_penalty" in self.grid
                else {}
            ),
        }

    def identity(self, fingerprint: dict) -> str:
        blob = json.dumps(
            {"config": self.resolved(), "data": fingerprint["sha256"]}, sort_keys=True
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- output folder


def prepare_out(out: Path, identity: str, resume: bool, clear: bool = True) -> None:
    """Refuse a folder that holds something else; on a fresh start (and with ``clear``) clear
    this run's own files."""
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
    if not clear:
        return
    for name in entries:
        p = out / name
        if name in OWN_FILES or name.endswith(".png"):
            shutil.rmtree(p) if p.is_dir() else p.unlink()


# --------------------------------------------------------------------------- the loop


@dataclasses.dataclass
class _Run:
    """The state a run carries between its steps."""

    spec: RunSpec
    dataset: object
    out: Path | None
    identity: str
    reward: Reward
    env_params: E.EnvParams
    hps: Hyperparams
    seeds: list
    grid_rows: list
    chunk_fn: object
    runner: object
    sharding: object
    ckpt: Checkpoints | None
    groups: G.FeatureGroups | None = None
    start_chunk: int = 0
    lines: list = dataclasses.field(default_factory=list)
    curves: list = dataclasses.field(default_factory=list)


def train_run(
    dataset, spec: RunSpec, out: Path | None = None, resume: bool = False, progress: bool = True
) -> dict:
    """Train, select, export. Returns the mask document (also written to ``out``)."""
    t_start = time.perf_counter()
    # Forests fitted on two threads at once (the test-split baseline beside the judge) make
    # scikit-learn's config hand-off to joblib race and warn once per tree, hundreds of lines
    # of a harmless warning (scikit-learn issue #32631); the forests are unaffected.
    warnings.filterwarnings(
        "ignore",
        message=r"`sklearn\.utils\.parallel\.delayed` should be used",
        category=UserWarning,
    )
    spec.config.validate()
    check_task(dataset.task, spec.reward_config)  # before anything is written
    task = dataset.task
    spec = dataclasses.replace(
        spec, reward_config=dataclasses.replace(spec.reward_config, task=task)
    )
    fingerprint = dataset.fingerprint()
    identity = spec.identity(fingerprint)
    full_names, whole = dataset.feature_names, dataset
    dataset, dropped = screen_columns(dataset, spec.reward_config, spec.constant_columns)
    check_kept(spec.keep_features, dataset.feature_names, dropped)
    forced = forced_mask(dataset, spec)  # bad input refused before anything is written
    groups = feature_groups(whole, dataset, spec, forced)
    check_choices(dataset, spec, groups)
    primary = distributed.is_primary()
    if spec.stability and distributed.multi_process():
        raise JaxselError("stability resamples run in one process: leave out --stability")
    if out is not None:
        _open_out(out, identity, spec, fingerprint, resume)
    run = _build(dataset, spec, out, identity, forced, groups)
    if resume:
        _resume(run)
    # The all-features test baseline depends on the data alone: fit it on a spare thread, one
    # core, while the training loop (mostly on the other) compiles and runs.
    rc = spec.reward_config
    progress = progress and primary
    test_all_job = (
        _in_background(_test_metrics, dataset, np.ones(dataset.n_features, bool), rc, n_jobs=1)
        if primary
        else None
    )
    _train_chunks(run, progress)
    sel = _select(run, progress)
    judge_all = run.reward.rf_metrics(np.ones((1, dataset.n_features), bool))[0]
    distributed.check_same(sel.mask, "the selected subset")
    rf_seconds = distributed.each_process(run.reward.judge.seconds)
    if not primary:  # the files and the test split's metrics are process 0's
        distributed.finish()
        return None
    test_job = _in_background(_test_metrics, dataset, sel.mask, rc)
    front = _front(sel, dataset, rc) if sel.front else None
    if out is not None:
        plots.training_curves(run.curves, out)
        plots.correlation_heatmap(dataset.train().X[:, sel.mask], _names(dataset, sel.mask), out)
        if front:
            plots.front(front, out, selected_k=int(sel.mask.sum()))
    metrics = {
        "rf_test": test_job.result(),
        "rf_test_all_features": test_all_job.result(),
        "rf_validation": named_metrics(sel.rf["metrics"], task),
        "rf_validation_all_features": named_metrics(judge_all, task),
        "proxy_validation": named_metrics(sel.proxy["metrics"], task),
    }
    stable = stability_section(whole, spec, spec.stability, progress) if spec.stability else None
    doc = _document(
        run, sel, metrics, fingerprint, time.perf_counter() - t_start, front, stable, rf_seconds
    )
    doc = widen_document(doc, full_names, dropped)
    if out is not None:
        if stable:
            plots.stability(stable, doc["selected"], out)
        save_mask(out / "mask.json", doc)
    distributed.finish()
    return doc


def _open_out(out: Path, identity: str, spec: RunSpec, fingerprint: dict, resume: bool) -> None:
    """Check the output folder (every process), then clear it and write run.json (process 0);
    every process waits for that before going on."""
    prepare_out(out, identity, resume, clear=False)
    distributed.barrier("jaxsel-out-checked")
    if distributed.is_primary():
        prepare_out(out, identity, resume)
        out.mkdir(parents=True, exist_ok=True)
        write_json(
            out / "run.json",
            {"identity": identity, "config": spec.resolved(), "dataset": fingerprint},
        )
    distributed.barrier("jaxsel-out-written")


def check_kept(names, feature_names, dropped=None) -> None:
    """Refuse ``--keep-features`` names that are repeated, not feature columns, or (given the
    screen's ``dropped``) left out as constant."""
    seen = set()
    for n in names:
        if n in seen:
            raise JaxselError(f"--keep-features repeats '{n}'")
        seen.add(n)
        if n in feature_names:
            continue
        flat = [x for x in dropped or () if x["name"] == n]
        if flat:
            raise JaxselError(
                f"--keep-features: '{n}' is constant on {flat[0]['constant_on']}, so it cannot "
                "be kept; leave it out"
            )
        raise JaxselError(f"--keep-features: '{n}' is not a feature column")


def forced_mask(dataset, spec: RunSpec) -> np.ndarray:
    """(d,) bool of ``spec.keep_features`` in the screened ``dataset``; refused where they
    leave nothing to select, outnumber ``--k``, or fill a wide table's start."""
    forced = np.isin(dataset.feature_names, list(spec.keep_features))
    n, d = int(forced.sum()), dataset.n_features
    if n == d:
        raise JaxselError("--keep-features names every feature column searched: nothing to select")
    if spec.k is not None and spec.k < n:
        raise JaxselError(f"--k {spec.k} is fewer than the {n} features --keep-features forces")
    cap = compact.block_size(d)  # ``EnvParams.start_cap`` on wide data
    if n and cap and cap <= n:
        raise JaxselError(
            f"--keep-features forces {n} features; a start on a table of {d} columns holds at "
            f"most {cap}: force fewer"
        )
    return forced


def feature_groups(whole, dataset, spec: RunSpec, forced) -> G.FeatureGroups | None:
    """``spec.groups`` over the screened ``dataset``'s columns, checked against every column
    of ``whole`` (a constant column is left out of its group, not reported missing) and
    against the kept features; None without groups."""
    if spec.groups is None:
        return None
    if spec.count_by not in G.COUNT_BY:
        raise JaxselError(f"count_by must be one of {', '.join(G.COUNT_BY)}, got {spec.count_by!r}")
    named = G.load_groups(spec.groups, whole.feature_names, whole.meta.get("signals"))
    G.from_named(named, whole.feature_names)  # refusals name the data's own columns
    groups = G.from_named(G.restrict(named, dataset.feature_names), dataset.feature_names)
    G.check_forced(groups, forced)
    if groups.n_groups < 2:
        raise JaxselError("the feature groups leave fewer than 2 groups to choose from")
    return groups


def check_choices(dataset, spec: RunSpec, groups=None) -> None:
    """Refuse an ``init_size`` or ``--k`` beyond the columns (or the groups) to choose from."""
    choices, what = (
        (dataset.n_features, "feature columns") if groups is None else (groups.n_groups, "groups")
    )
    size = spec.config.init_size
    if spec.config.init_mode == "fixed" and not 0 <= size <= choices:
        raise JaxselError(f"init_size must lie in 0..{choices} (the {what}), got {size}")
    if spec.k is not None and not 1 <= spec.k <= choices:
        raise JaxselError(f"--k must lie in 1..{choices} (the {what} searched), got {spec.k}")


def _build(dataset, spec: RunSpec, out: Path | None, identity: str, forced, groups=None) -> _Run:
    """The reward, the agents' initial state (sharded if asked) and the checkpointer;
    ``forced``: the (d,) bool mask of ``spec.keep_features``; ``groups``: the
    ``FeatureGroups`` the actions add whole, or None."""
    config = spec.config
    if config.patience and spec.reward_config.teacher != "rf":
        raise JaxselError(
            "patience watches the best RF-judged reward, which a teacher's calibration does not "
            "judge: use it with teacher 'rf'"
        )
    count_weights = None if groups is None else groups.count_weights(spec.count_by)
    reward = Reward(
        dataset, spec.weights, spec.reward_config, forced=forced, count_weights=count_weights
    )
    hps, seeds, grid_rows = expand_grid(spec.base, spec.grid, spec.seeds)
    env_params = E.EnvParams(
        reward=reward.params,
        init_p=spec.base.init_p,
        max_steps=config.max_steps,
        init_mode=config.init_mode,
        init_size=config.init_size,
        start_features=config.start_features,
        forced=tuple(int(i) for i in np.flatnonzero(forced)),
        groups=None if groups is None else jnp.asarray(groups.padded()),
    )
    sharding = agent_sharding(spec.devices, len(seeds))  # refused before anything compiles
    init_v, chunk_v = compiled_train(config)
    keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])
    runner = init_v(keys, hps, env_params)
    if sharding is not None:
        runner, hps = distributed.to_global((runner, hps), sharding)
    ckpt = (
        Checkpoints(out / "checkpoints", config.keep_checkpoints)
        if out is not None and config.checkpoint_every
        else None
    )
    return _Run(
        spec, dataset, out, identity, reward, env_params, hps, seeds, grid_rows, chunk_v,
        runner, sharding, ckpt, groups,
    )  # fmt: skip


def _resume(run: _Run) -> None:
    """Continue from the newest good checkpoint: agents, map, judged subsets, metrics."""
    if run.ckpt is None:
        raise JaxselError("--resume needs checkpoints (checkpoint_every > 0 and --out)")
    like = {"runner": run.runner, "calibration": run.reward.params.calibration}
    _, state, host = run.ckpt.restore_latest(like)
    if host.get("identity") != run.identity:
        raise JaxselError("--resume: the checkpoint is from a different config or dataset")
    if distributed.multi_process():  # restored onto the global mesh, as saved
        run.runner = state["runner"]
    else:
        run.runner = jax.tree_util.tree_map(jnp.asarray, state["runner"])
        if run.sharding is not None:
            run.runner = jax.device_put(run.runner, run.sharding)
    run.reward.params = run.reward.params.replace(
        calibration=jax.tree_util.tree_map(jnp.asarray, state["calibration"])
    )
    run.reward.judge.cache = _cache_load(host["rf_cache"])
    run.reward.teacher_cache = _cache_load(host.get("teacher_cache", []))
    run.start_chunk = int(host["chunk"])
    run.lines = _read_metrics(run.out / "metrics.jsonl", run.start_chunk, distributed.is_primary())
    run.curves = [u for line in run.lines for u in line["updates"]]
    if host["skipped"] and distributed.is_primary():
        print(
            f"warning: skipped unreadable checkpoint(s): {', '.join(host['skipped'])}",
            file=sys.stderr,
        )


def _train_chunks(run: _Run, progress: bool) -> None:
    """The jitted chunks of updates, with RF calibration, metrics and checkpoints between;
    with ``patience``, until the best RF-judged reward stops rising (``_early_stop``)."""
    config = run.spec.config
    bar = progress_bar(config.num_chunks, run.start_chunk, progress)
    if run.lines and run.lines[-1].get("stopped"):  # resumed after an early stop
        bar.close()
        return
    for chunk in range(run.start_chunk, config.num_chunks):
        run.env_params = run.env_params.replace(reward=run.reward.params)
        t0 = time.perf_counter()
        run.runner, (metrics, visited) = run.chunk_fn(
            run.runner, run.hps, distributed.replicated(run.env_params)
        )
        line = _chunk_line(run, chunk, _host(metrics), time.perf_counter() - t0)
        if config.calibrate_every and (chunk + 1) % config.calibrate_every == 0:
            rng = np.random.default_rng([int(run.spec.seeds[0]), chunk, 5])
            t1 = time.perf_counter()
            line["calibration"] = _calibrate(
                run.reward,
                _host(visited),
                _host(run.runner.best_words),
                config.calibration_subsets,
                rng,
            )
            run.env_params = run.env_params.replace(reward=run.reward.params)
            run.runner = compiled_rescore()(
                run.runner, run.hps, distributed.replicated(run.env_params)
            )
            line["calibration"]["seconds"] = time.perf_counter() - t1
            best = best_judged(run.reward)
            line["calibration"]["best_rf_reward"] = None if best is None else best[0]
            why = _early_stop(run.lines + [line], config.patience)
            if why:
                line["stopped"] = why
        run.lines.append(line)
        if run.out is not None and distributed.is_primary():
            with open(run.out / "metrics.jsonl", "a") as f:
                f.write(json.dumps(line) + "\n")
        last = chunk + 1 == config.num_chunks or "stopped" in line
        if run.ckpt is not None and ((chunk + 1) % config.checkpoint_every == 0 or last):
            host = {
                "chunk": chunk + 1,
                "identity": run.identity,
                "rf_cache": _cache_json(run.reward.judge.cache),
                "teacher_cache": _cache_json(run.reward.teacher_cache),
            }
            state = {"runner": run.runner, "calibration": run.reward.params.calibration}
            run.ckpt.save(chunk + 1, state, host)
        bar.update(1)
        bar.set_postfix(ret=f"{line['episode_return']:.3f}", nfeat=f"{line['n_features']:.1f}")
        if "stopped" in line:
            break
    bar.close()
    if run.ckpt is not None:
        run.ckpt.close()


def _early_stop(lines: list[dict], patience: int) -> str | None:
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


def _chunk_line(run: _Run, chunk: int, metrics: dict, train_s: float) -> dict:
    """The metrics.jsonl line of one chunk (its per-update curves join the run's)."""
    config = run.spec.config
    chunk_curves, summary = _agent_means(metrics)
    run.curves += chunk_curves
    steps_per_chunk = config.num_envs * config.num_steps * config.updates_per_chunk
    best = bitmask.unpack_np(_host(run.runner.best_words), run.dataset.n_features)
    return {
        "chunk": chunk,
        "updates": chunk_curves,
        "update": (chunk + 1) * config.updates_per_chunk,
        "env_steps_per_agent": (chunk + 1) * steps_per_chunk,
        **summary,
        "best_subset_per_agent": [np.flatnonzero(row).tolist() for row in best],
        "train_seconds": train_s,
    }


def _select(run: _Run, progress: bool = False) -> S.Selection:
    run.env_params = run.env_params.replace(reward=run.reward.params)
    spec = run.spec
    n_agents = len(run.seeds)
    lams = count_penalties(run.grid_rows, spec.weights)
    with progress_bar(n_agents + len(set(lams)), 0, progress, desc="selection", unit="step") as bar:
        return S.select(
            run.reward,
            _host(run.runner),
            run.env_params,
            spec.config.hidden,
            run.seeds,
            n_random=spec.selection_starts,
            verify_top=spec.verify_top,
            polish_fits=spec.polish_fits,
            progress=bar,
            count_penalties=lams,
            k=spec.k,
            front_polish_fits=spec.front_polish_fits,
            groups=run.groups,
        )


def count_penalties(grid_rows: list[dict], weights: RewardWeights) -> list[float]:
    """Each agent's count penalty λ, as given (its grid row's, else the reward's): the host
    judges each agent's subsets under it exactly, the env under its float32 rounding."""
    own = float(weights.count_penalty)
    return [float(row.get("count_penalty", own)) for row in grid_rows]


def _front(sel: S.Selection, dataset, rc: RewardConfig) -> list[dict]:
    """``mask.json``'s front: one point per distinct subset of the λ grid, in increasing λ
    (the λ that chose the same subset merged into one point), each RF-verified on the reward's
    held-out rows and measured on the test split."""
    points: dict[bytes, dict] = {}
    for p in sel.front:
        key = bitmask.key_of(bitmask.pack_np(p.mask))
        if key in points:
            points[key]["count_penalty"].append(p.count_penalty)
            points[key]["polish_rf_fits"] += float(p.polish["rf_fits"])
            continue
        points[key] = {
            "count_penalty": [p.count_penalty],
            "k": int(p.mask.sum()),
            "selected": _names(dataset, p.mask),
            "rf_reward": float(p.rf["reward"]),
            "rf_validation": named_metrics(p.rf["metrics"], dataset.task),
            "rf_test": _test_metrics(dataset, p.mask, rc),
            "polish_rf_fits": float(p.polish["rf_fits"]),
        }
    return list(points.values())


def _test_metrics(dataset, mask, rc: RewardConfig, n_jobs: int = -1) -> dict:
    """The test split's metrics of ``mask`` by the run's judge (``S.heldout_metrics``)."""
    return S.heldout_metrics(
        dataset, mask, seed=rc.seed, trees=rc.rf_trees, n_jobs=n_jobs, judge=rc.judge_estimator()
    )


def _document(
    run: _Run,
    sel: S.Selection,
    metrics: dict,
    fingerprint: dict,
    wall_s: float,
    front=None,
    stability=None,
    rf_seconds=None,
):
    spec, dataset = run.spec, run.dataset
    rf_seconds = rf_seconds or [run.reward.judge.seconds]
    head = headline(dataset.task)
    last = run.lines[-1]["episode_return_per_agent"] if run.lines else None
    agents = [
        {
            "agent": a["agent"],
            "seed": int(run.seeds[a["agent"]]),
            "hyperparams": run.grid_rows[a["agent"]],
            "rf_reward": a["rf_reward"],
            f"rf_{head}": a[f"rf_{head}"],
            "selected": _names(dataset, a["mask"]),
            "final_episode_return": last[a["agent"]] if last else None,
        }
        for a in sel.agents
    ]
    return mask_document(
        dataset.feature_names,
        sel.mask,
        sel.feature_scores,
        metrics=metrics,
        reward={
            "rf": reward_parts(sel.rf),
            "proxy": reward_parts(sel.proxy),
            "weights": spec.resolved()["reward"]
            | {"metric_weights": [float(x) for x in np.asarray(run.reward.weights.metric_weights)]},
            "polish": {k: v for k, v in sel.polish.items() if k != "seconds"}
            | {"selected_before": _names(dataset, sel.start)},
        },
        config=spec.resolved() | {"run_id": run.identity, "dataset_meta": jsonable(dataset.meta)},
        dataset=fingerprint,
        provenance={
            "jaxsel_version": __version__,
            "jax_version": jax.__version__,
            "seed": int(spec.seeds[0]),
            "seeds": [int(s) for s in spec.seeds],
            "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            "wall_clock_s": round(wall_s, 3),
            "rf_seconds": round(rf_seconds[0], 3),
            "polish_seconds": round(
                sum(p.polish["seconds"] for p in sel.front) if sel.front else sel.polish["seconds"],
                3,
            ),
            "python": sys.version.split()[0],
            "platform": jax.default_backend(),
        }
        | (
            {
                "processes": len(rf_seconds),
                "rf_seconds_per_process": [round(x, 3) for x in rf_seconds],
            }
            if len(rf_seconds) > 1
            else {}
        ),
        agents=agents,
        front=front,
        stability=stability,
        groups=None
        if run.groups is None
        else run.groups.section(dataset.feature_names, sel.mask, spec.count_by),
    )


def _host(tree):
    """Numpy copies, whole on every process (``distributed.gather``)."""
    return distributed.gather(tree)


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
    """RF-score new distinct visited subsets (and the best ones), refit the proxy→RF map;
    with a masked-network teacher, score many more of them by it and fit the map to it."""
    d = reward.n_features
    words = np.asarray(visited["words"])[np.asarray(visited["done"])]
    masks = bitmask.unpack_np(np.unique(words.reshape(-1, words.shape[-1]), axis=0), d)
    if reward.teacher is not None:
        return _calibrate_to_teacher(reward, masks, best_words, rng)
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


def _calibrate_to_teacher(reward: Reward, masks, best_words, rng) -> dict:
    d = reward.n_features
    seen = reward.teacher_cache
    new = [m for m in masks if bitmask.key_of(bitmask.pack_np(m)) not in seen]
    count = reward.config.teacher_subsets
    if len(new) > count:
        new = [new[i] for i in np.sort(rng.choice(len(new), count, replace=False))]
    best = bitmask.unpack_np(np.asarray(best_words), d)
    new += [m for m in best if bitmask.key_of(bitmask.pack_np(m)) not in seen]
    info = {"new_subsets": len(new), "target": "teacher"}
    if len(new) >= 3:  # out of sample for the current map
        new_m = np.array(new)
        ag = agreement(reward.proxy(new_m)["reward"], reward.teacher_reward(new_m)["reward"])
        info.update({f"holdout_{k}": v for k, v in ag.items()})
    elif new:
        reward.teacher_metrics(np.array(new))
    scored = reward.teacher_scored_masks()
    if len(scored) >= 4:
        reward.params, stats = reward.fit_calibration(scored, reward.params, target="teacher")
        info.update(stats)
    return info


def _cache_json(cache: dict) -> list:
    """A bitmask-keyed cache of metric rows (the judge's, the teacher's) as JSON."""
    return [[k.hex(), [float(x) for x in v]] for k, v in cache.items()]


def _cache_load(rows: list) -> dict:
    return {bytes.fromhex(k): np.asarray(v, dtype=np.float64) for k, v in rows}


@functools.lru_cache(maxsize=1)
def compiled_rescore():
    """Jitted, agent-vmapped ``ppo.rescore``: run after each refit of the calibration map
    (built once, so that each refit reuses the compiled program)."""
    return jax.jit(jax.vmap(rescore, in_axes=(0, 0, None)))


@functools.lru_cache(maxsize=8)
def compiled_train(config: TrainConfig):
    """Jitted, agent-vmapped ``init`` and ``run_chunk`` for a static config, built once per
    process so repeated runs (a selector in a grid search, a rerun) reuse compiled programs."""
    init, run_chunk = make_train(config)
    return (
        jax.jit(jax.vmap(init, in_axes=(0, 0, None))),
        jax.jit(jax.vmap(run_chunk, in_axes=(0, 0, None))),
    )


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


def _read_metrics(path: Path, upto: int, rewrite: bool = True) -> list:
    """Lines of a metrics.jsonl for chunks before ``upto``; a torn last line is dropped. With
    ``rewrite``, the file is rewritten with exactly those lines, so appends continue cleanly."""
    lines = []
    if path.exists():
        for raw in path.read_text().splitlines():
            try:
                line = json.loads(raw)
            except json.JSONDecodeError:
                continue
            if line.get("chunk", upto) < upto:
                lines.append(line)
    if rewrite:
        write_text(path, "".join(json.dumps(x) + "\n" for x in lines))
    return lines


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
                f"--devices {devices}: only {len(available)} device(s) visible "
                "(on CPU set XLA_FLAGS=--xla_force_host_platform_device_count=N)"
            )
        chosen = available[:devices]
    devices = len(chosen)
    if n_agents % devices:
        raise JaxselError(f"{n_agents} agents do not split evenly over {devices} devices")
    mesh = jax.sharding.Mesh(np.array(chosen), ("agents",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("agents"))


def progress_bar(total, initial, enabled, desc="chunks", unit="chunk"):
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        disable=not enabled,
    )
