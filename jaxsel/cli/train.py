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
import sys
import time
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
from jaxsel.cli.options import add_flags, built, given
from jaxsel.cli.parsers import load_toml, parse_grid, parse_lambdas, parse_seeds
from jaxsel.errors import JaxselError, JaxselWarning
from jaxsel.groups import load_groups
from jaxsel.io.atomic import check_writable
from jaxsel.progress import BARS, STAGES, stage
from jaxsel.reward import RewardConfig, RewardWeights
from jaxsel.run.options import flag_names
from jaxsel.run.summary import summary_lines, summary_of
from jaxsel.search.config import SelectionConfig

# A library parameter → the flag that sets it, for the one-line errors (``cli_main``); a PPO
# hyperparameter by every place that sets it.
FLAGS = flag_names() | {
    "lr": "ppo lr (--lr, grid lr)",
    "clip_eps": "ppo clip_eps (--clip, grid clip)",
    "ent_coef": "ppo ent_coef (--ent-coef, grid ent)",
    "gamma": "ppo gamma (--gamma, grid gamma)",
    "count_penalty": "reward count_penalty (--count-penalty, grid count, --front-lambdas)",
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
        usage="%(prog)s [--data FILE | --signals FILE] [--out DIR] [options]",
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
    add_flags(ap.add_argument_group("selection ([selection] in --config)"), "selection")
    judge = ap.add_argument_group("reward and judge ([reward], [reward_rows] in --config)")
    add_flags(judge, "reward")
    add_flags(judge, "reward_rows", skip=("seed",))
    hp = ap.add_argument_group("training ([train], [ppo] in --config)")
    add_flags(hp, "train")
    add_flags(hp, "ppo")
    return ap


def spec_from_args(args):
    """The run's spec from the flags over the ``--config`` TOML's sections, validated."""
    check_seed(args.seed)
    doc = load_toml(args.config) if args.config else {}
    selection = selection_from(args, doc.get("selection", {}))
    weights = _section(args, doc, "reward", lambda kw: RewardWeights.default(**kw))
    grid = _grid_from(args, weights)
    if selection.front_polish_fits and "count_penalty" not in grid:
        raise JaxselError("--front-polish-fits polishes a front's points: add --front")
    if args.devices is not None and args.devices < 1:
        raise JaxselError(f"--devices must be at least 1, got {args.devices}")
    from jaxsel.run.spec import RunSpec

    spec = RunSpec(
        config=_section(args, doc, "train", lambda kw: _make(TrainConfig, "train", kw)),
        base=_section(args, doc, "ppo", _hyperparams),
        grid=grid,
        seeds=parse_seeds(args.seeds) if args.seeds else [args.seed],
        weights=weights,
        reward_config=_section(args, doc, "reward_rows", lambda kw: _reward_config(kw, args.seed)),
        selection=selection,
        devices=1 if args.devices is None else args.devices,
    )
    return spec.validate()


def _section(args, doc: dict, section: str, make):
    """One typed config from the config file's ``section`` with the flags over it."""
    flagged = given(args, section, skip=("seed",))
    kw = dict(doc.get(section, {})) | flagged
    return built(section, make, kw, set(flagged))


def _make(cls, section: str, kw: dict):
    if isinstance(kw.get("hidden"), list):
        kw = kw | {"hidden": tuple(kw["hidden"])}
    try:
        config = cls(**kw)
    except TypeError as exc:
        raise JaxselError(f"bad [{section}] config: {exc}") from None
    return config.validate()


def _reward_config(kw: dict, seed: int) -> RewardConfig:
    if not isinstance(kw.get("judge", "rf"), str):
        raise JaxselError(f"reward_rows judge must be 'rf' or module:Class, got {kw['judge']!r}")
    return _make(RewardConfig, "reward_rows", kw | {"seed": seed})


def _hyperparams(kw: dict) -> Hyperparams:
    for k, v in kw.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise JaxselError(f"[ppo] {k} must be a number, got {v!r}")
    return Hyperparams(**{k: float(v) for k, v in kw.items()}).validate()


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
    flagged = given(args, "selection")
    if "groups" in flagged and flagged["groups"] != "prefix":
        flagged["groups"] = load_groups(flagged["groups"], ())
    if "count_by" in flagged and "groups" not in (section | flagged):
        raise JaxselError("--count-by says what the count penalty counts of --groups: add --groups")
    kw = dict(section) | flagged
    return built("selection", SelectionConfig.from_section, kw, set(flagged))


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
    # A terminal hears from the run at once; a pipe or a test keeps its one-line errors.
    shown = STAGES if not args.no_progress and sys.stderr.isatty() else 0
    with stage("loading JAX and scikit-learn", shown):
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
    robot = args.data == "robot" and not args.signals
    with stage("simulating the robot" if robot else "reading the data", shown):
        dataset = dataset_from_args(args)
    try:
        doc = train_run(
            dataset, spec, out=out, resume=args.resume, progress=0 if args.no_progress else BARS
        )
    except jax.errors.JaxRuntimeError as exc:
        if cluster is None:
            raise
        # A collective fails as soon as a peer is gone; the rendezvous' watchdog names the
        # process that stopped (and exits) within moments: give it those before a vaguer line.
        time.sleep(2.0)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise JaxselError(f"a step across the processes failed: {first}") from None
    if doc is not None:  # process 0 writes the files and prints the summary
        print(summary_text(doc, out))


if __name__ == "__main__":
    main()
