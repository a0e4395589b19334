"""``python -m jaxsel.train``: train PPO feature selectors, pick the subset, write mask.json.

With no arguments: the embedded simulated robot dataset (all loads), one agent, defaults sized
to finish in about a minute on 2 CPU cores. A grid (``--grid lr=1e-4,1e-3 clip=0.2,0.3
--seeds 0,1``) trains every combination as one vmapped, compiled program, optionally sharded
over devices. The run itself is ``jaxsel.run.train_run``; this module parses the options.
"""

from __future__ import annotations

# Light imports only at the top: ``--help`` and a usage error answer before JAX and
# scikit-learn are imported (``main`` imports them once the arguments are read).
import argparse
import dataclasses
import json
import warnings
from pathlib import Path

from jaxsel.agents.config import (
    HYPERPARAM_RANGES,
    Hyperparams,
    TrainConfig,
    check_seed,
    front_lambdas,
)
from jaxsel.cli.common import ArgumentParser, HelpFormatter, cli_main
from jaxsel.cli.data_args import add_data_arguments, dataset_from_args
from jaxsel.cli.parsers import load_toml, parse_grid, parse_lambdas, parse_seeds
from jaxsel.errors import JaxselError, JaxselWarning
from jaxsel.groups import COUNT_BY, load_groups
from jaxsel.io.atomic import check_writable
from jaxsel.progress import BARS
from jaxsel.reward import RewardConfig, RewardWeights
from jaxsel.reward.config import CONSTANT_COLUMNS
from jaxsel.run.summary import summary_lines, summary_of
from jaxsel.search.config import SCREENS, SelectionConfig, flag_names

# A library parameter → the flag that sets it, for the one-line errors (``cli_main``); a PPO
# hyperparameter by every place that sets it.
FLAGS = flag_names() | {
    "lr": "ppo lr (--lr, grid lr)",
    "clip_eps": "ppo clip_eps (--clip, grid clip)",
    "ent_coef": "ppo ent_coef (--ent-coef, grid ent)",
    "gamma": "ppo gamma (grid gamma)",
    "count_penalty": "reward count_penalty (grid count, --front-lambdas)",
    "out": "--out",
    "resume": "--resume",
    "devices": "--devices",
    "front_lambdas": "--front-lambdas",
    "coordinator": "--coordinator",
    "num_processes": "--num-processes",
    "process_id": "--process-id",
    "timeout": "--distributed-timeout",
}
FLAGS |= {name: f"ppo {name}" for name in HYPERPARAM_RANGES if name not in FLAGS}

__all__ = ["build_parser", "dataset_from_args", "main", "spec_from_args", "summary_text"]


EXAMPLES = """examples:
  python -m jaxsel.train                                   the simulated robot, defaults
  python -m jaxsel.train --data wine.csv --target label    any CSV table
  python -m jaxsel.train --data t.csv --group run          rows grouped by recording
  python -m jaxsel.train --k 5                             exactly 5 features
  python -m jaxsel.train --front                           a subset for each of 8 penalties
  python -m jaxsel.train --out runs/r2 --resume            after a kill

The run ends with the columns selected and the test score to trust; mask.json holds them."""


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(
        prog="python -m jaxsel.train",
        description=__doc__.split("\n\n")[0].split(": ", 1)[1],
        formatter_class=HelpFormatter,
        epilog=EXAMPLES,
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
        "--devices",
        type=int,
        help="shard the agents over this many devices (default 1; over several processes: "
        "every device of every process)",
    )
    run.add_argument(
        "--resume", action="store_true", help="continue from the newest good checkpoint in --out"
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    dist = ap.add_argument_group(
        "several processes (hosts)",
        "one run over N processes on JAX's distributed runtime, started once per process with "
        "its own --process-id (or with python -m jaxsel.launch -n N); they need a shared --out",
    )
    dist.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        help="process 0's address; jaxsel also uses PORT + 1 (env JAX_COORDINATOR_ADDRESS)",
    )
    dist.add_argument(
        "--num-processes",
        type=int,
        metavar="N",
        help="processes in the run (env JAX_NUM_PROCESSES)",
    )
    dist.add_argument(
        "--process-id", type=int, metavar="I", help="this process, 0..N-1 (env JAX_PROCESS_ID)"
    )
    dist.add_argument(
        "--distributed-timeout",
        type=float,
        default=120.0,
        metavar="S",
        help="seconds to wait for the coordinator and for every process to join",
    )
    run.add_argument(
        "--polish-fits",
        type=int,
        help="budget, in RF fits (~0.4 s each on the robot data; a 10-tree screen counts "
        "15/105 of one), of the local search that polishes the selected subset; 0: off "
        f"(default {SelectionConfig.polish_fits})",
    )
    run.add_argument(
        "--front",
        action="store_true",
        help="the accuracy–size front: agents for a grid of count penalties (multiples 0…16 of "
        "the reward's) in one program, a subset per penalty, listed under mask.json's 'front' "
        "and plotted in front.png; 'selected' stays the reward's own penalty's",
    )
    run.add_argument(
        "--front-lambdas",
        metavar="L1,L2,...",
        help="the front's count penalties (implies --front)",
    )
    run.add_argument(
        "--front-polish-fits",
        type=int,
        help="RF fits of the polish of each front point but the reward's own penalty's, which "
        "gets --polish-fits (default 0: those points are their agents' verified best, or a "
        "point's subset that scores better under their penalty)",
    )
    run.add_argument(
        "--keep-features",
        metavar="A,B,...",
        help="feature columns every subset holds (never offered to the agent; counted in the "
        "subset's size and its count penalty)",
    )
    run.add_argument(
        "--k",
        type=int,
        help="select exactly K features (K groups with --groups): the candidates brought to K "
        "and searched by swaps",
    )
    run.add_argument(
        "--groups",
        metavar="prefix|FILE.json",
        help="select feature groups whole: 'prefix', one group per signal of a --signals log "
        "(its '<signal>_' columns), or a JSON file of {name: [columns]} (or a list of column "
        "lists); other columns stay alone. The agent's actions add a group, every search flips "
        "groups, mask.json lists the groups chosen",
    )
    run.add_argument(
        "--count-by",
        choices=COUNT_BY,
        help="with --groups, what the count penalty counts: each group once, or each of its "
        "columns (default groups)",
    )
    run.add_argument(
        "--stability",
        type=int,
        metavar="B",
        help="repeat the selection on B block bootstrap resamples of the training rows: each "
        "feature's selection frequency and Nogueira's stability index in mask.json, "
        "stability.png (B more runs' time)",
    )
    run.add_argument(
        "--judge",
        metavar="MODULE:CLASS",
        help="the classifier that judges subsets (calibration, verification, the polish, the "
        "test split), e.g. sklearn.ensemble:ExtraTreesClassifier; it has no cheap screen, so "
        "every move the polish screens is a full fit (default rf: RandomForest)",
    )
    run.add_argument(
        "--judge-params", metavar="JSON", help="the --judge class's parameters, a JSON object"
    )
    run.add_argument(
        "--regression-metric",
        choices=["r2", "mae"],
        help="a regression target's reward metric: R², or the MAE skill 1 − MAE / mean |y − ȳ| "
        "(default r2)",
    )
    run.add_argument(
        "--constant-columns",
        choices=CONSTANT_COLUMNS,
        help="a feature column with no variance on the rows it is fitted on (the training "
        "split or the reward's inner split): leave it out with a warning and list it under "
        "mask.json's 'dropped', or refuse the table (default drop)",
    )
    run.add_argument(
        "--screen",
        choices=SCREENS,
        help="leave out, before the search, the columns whose forest importance does not beat "
        "that of shadow columns (each column permuted across rows; 3 forests of 200 trees on "
        "the reward's fit rows): 'auto' on tables of 200 columns or more, 'shadow' always, "
        "'off' never (default auto)",
    )
    run.add_argument(
        "--size-tolerance",
        type=float,
        help="the size rule without --k: the smallest subset the judge scored within this many "
        "paired standard errors of the best one (1: the one-standard-error rule, 0: the best "
        "judged subset; default 1)",
    )
    hp = ap.add_argument_group("training (defaults from TrainConfig / Hyperparams)")
    hp.add_argument(
        "--total-steps", type=int, help=f"env steps per agent (default {TrainConfig.total_steps})"
    )
    hp.add_argument(
        "--num-envs", type=int, help=f"parallel envs per agent (default {TrainConfig.num_envs})"
    )
    hp.add_argument(
        "--patience",
        type=int,
        help="stop training once the best RF-judged reward has not risen for N calibrations "
        "(metrics.jsonl's last line says so; default 0: train every step)",
    )
    hp.add_argument("--lr", type=float, help=f"learning rate (default {Hyperparams.lr})")
    hp.add_argument("--clip", type=float, help=f"PPO clip range (default {Hyperparams.clip_eps})")
    hp.add_argument(
        "--ent-coef", type=float, help=f"entropy bonus (default {Hyperparams.ent_coef})"
    )
    return ap


def spec_from_args(args):
    """The run's spec from the flags over the ``--config`` TOML's sections, validated."""
    check_seed(args.seed)
    doc = load_toml(args.config) if args.config else {}
    selection = selection_from(args, doc.get("selection", {}))
    weights = RewardWeights.default(**doc.get("reward", {}))
    grid = _grid_from(args, weights)
    if selection.front_polish_fits and "count_penalty" not in grid:
        raise JaxselError("--front-polish-fits polishes a front's points: add --front")
    if args.devices is not None and args.devices < 1:
        raise JaxselError(f"--devices must be at least 1, got {args.devices}")
    from jaxsel.run.spec import RunSpec

    spec = RunSpec(
        config=_train_config_from(args, doc.get("train", {})),
        base=_hyperparams_from(args, doc.get("ppo", {})),
        grid=grid,
        seeds=parse_seeds(args.seeds) if args.seeds else [args.seed],
        weights=weights,
        reward_config=_reward_config_from(args, doc.get("reward_rows", {})),
        selection=selection,
        devices=1 if args.devices is None else args.devices,
    )
    return spec.validate()


def _train_config_from(args, section: dict) -> TrainConfig:
    train_kw = dict(section)
    if isinstance(train_kw.get("hidden"), list):
        train_kw["hidden"] = tuple(train_kw["hidden"])
    for flag in ("total_steps", "num_envs", "patience"):
        if getattr(args, flag) is not None:
            train_kw[flag] = getattr(args, flag)
    try:
        config = TrainConfig(**train_kw)
    except TypeError as exc:
        raise JaxselError(f"bad [train] config: {exc}") from None
    config.validate()
    return config


def _reward_config_from(args, section: dict) -> RewardConfig:
    reward_rows = dict(section)
    if args.judge is not None:
        reward_rows["judge"] = args.judge
    if args.judge_params is not None:
        reward_rows["judge_params"] = _json_object(args.judge_params, "--judge-params")
    if args.regression_metric is not None:
        reward_rows["regression_metric"] = args.regression_metric
    if not isinstance(reward_rows.get("judge", "rf"), str):
        raise JaxselError(
            f"reward_rows judge must be 'rf' or module:Class, got {reward_rows['judge']!r}"
        )
    try:
        return RewardConfig(**reward_rows, seed=args.seed).validate()
    except TypeError as exc:
        raise JaxselError(f"bad [reward_rows] config: {exc}") from None


def _hyperparams_from(args, section: dict) -> Hyperparams:
    ppo_kw = dict(section)
    for flag, field in (("lr", "lr"), ("clip", "clip_eps"), ("ent_coef", "ent_coef")):
        if getattr(args, flag) is not None:
            ppo_kw[field] = getattr(args, flag)
    for k, v in ppo_kw.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise JaxselError(f"[ppo] {k} must be a number, got {v!r}")
    return Hyperparams(**{k: float(v) for k, v in ppo_kw.items()}).validate()


def _grid_from(args, weights: RewardWeights) -> dict:
    """``--grid``, with ``--front``'s count penalties as one more axis."""
    grid = parse_grid(args.grid)
    if args.front or args.front_lambdas:
        if "count_penalty" in grid:
            raise JaxselError("--front sets the count penalties; give them once (--front-lambdas)")
        grid["count_penalty"] = (
            parse_lambdas(args.front_lambdas)
            if args.front_lambdas
            else front_lambdas(weights.count_penalty)
        )
    return grid


def selection_from(args, section: dict) -> SelectionConfig:
    """The ``[selection]`` table with the selection flags over it, validated; a refusal names
    the flag where one set the value, else the file's key."""
    kw = dict(section)
    flags = flag_names()
    given = {name for name in flags if getattr(args, name, None) is not None}
    for name in given:
        kw[name] = getattr(args, name)
    if "keep_features" in given:
        kw["keep_features"] = [n.strip() for n in args.keep_features.split(",") if n.strip()]
        if not kw["keep_features"]:
            raise JaxselError("--keep-features needs at least one column name")
    if "groups" in given and args.groups != "prefix":
        kw["groups"] = load_groups(args.groups, ())
    if "count_by" in given and "groups" not in kw:
        raise JaxselError("--count-by says what the count penalty counts of --groups: add --groups")
    try:
        return SelectionConfig.from_section(kw)
    except JaxselError as exc:
        if exc.param in given:
            raise exc.renamed(flags) from None
        raise exc.renamed({exc.param: f"selection {exc.param}"}) from None


def _json_object(text: str, flag: str) -> dict:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise JaxselError(f"{flag} is not valid JSON ({exc.msg} at column {exc.colno})") from None
    if not isinstance(value, dict):
        raise JaxselError(f"{flag} must be a JSON object of parameters, got {text!r}")
    return value


def summary_text(doc: dict, out) -> str:
    """The run's answer in plain words (``run.summary``), then what else it measured."""
    lines = summary_lines(doc.get("summary") or summary_of(doc))
    if "stability" in doc:
        st = doc["stability"]
        lo, hi = st["index_ci95"]
        lines.append(
            f"stability over {st['resamples']} resamples: Nogueira index {st['index']:.2f} "
            f"(95% CI {lo:.2f}–{hi:.2f}), sizes {min(st['sizes'])}–{max(st['sizes'])}"
        )
    if "groups" in doc:
        g = doc["groups"]
        lines.append(f"groups selected: {', '.join(g['selected']) or 'none'}")
    took = f"took {doc['provenance']['wall_clock_s']:.1f} s"
    lines.append(f"{took}; wrote {Path(out) / 'mask.json'}" if out is not None else took)
    return "\n".join(lines)


@cli_main(flags=FLAGS)
def main(argv=None):
    args = build_parser().parse_args(argv)  # --help and usage errors end here, before JAX
    import jax

    from jaxsel import compile_cache, distributed
    from jaxsel.run.pipeline import train_run

    compile_cache.enable()
    cluster = distributed.cluster_from(
        args.coordinator, args.num_processes, args.process_id, args.distributed_timeout
    )
    if cluster is not None:  # before anything starts JAX's backend
        distributed.start(cluster)
        if cluster.process_id:  # process 0 reports what the data's reading worked around
            warnings.filterwarnings("ignore", category=JaxselWarning)
    spec = spec_from_args(args)
    if cluster is not None and args.devices is None:
        spec = dataclasses.replace(spec, devices=jax.device_count())
    if spec.devices > len(jax.devices()):
        raise JaxselError(
            f"--devices {spec.devices}: {len(jax.devices())} device(s) visible "
            + (
                f"in the global mesh of {jax.process_count()} processes"
                if cluster is not None
                else "(on CPU set XLA_FLAGS=--xla_force_host_platform_device_count=N)"
            )
        )
    out = Path(args.out)
    check_writable(out / "run.json", "out")  # before the data are built
    dataset = dataset_from_args(args)
    try:
        doc = train_run(
            dataset, spec, out=out, resume=args.resume, progress=0 if args.no_progress else BARS
        )
    except jax.errors.JaxRuntimeError as exc:
        if cluster is None:
            raise
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise JaxselError(f"a step across the processes failed: {first}") from None
    if doc is not None:  # process 0 writes the files and prints the summary
        print(summary_text(doc, out))


if __name__ == "__main__":
    main()
