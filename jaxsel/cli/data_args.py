"""The data options shared by the CLIs (train, classify, baselines), and the dataset they name."""

from __future__ import annotations

import argparse

from jaxsel.agents.config import check_seed
from jaxsel.errors import JaxselError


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
        "--task",
        choices=["auto", "classification", "regression"],
        help="--data FILE's target: classes, a real value, or auto (regression for a numeric "
        "target of more than 20 distinct values, said on stderr; default auto)",
    )
    src.add_argument(
        "--group", help="run/recording id column of --data (split keeps each group on one side)"
    )
    src.add_argument("--run-column", help="recording id column of --signals (default: run)")
    src.add_argument("--sample-rate", type=float, help="sampling rate in Hz of --signals")
    src.add_argument(
        "--channels", help="comma-separated channel columns of --signals (default: all others)"
    )
    src.add_argument(
        "--axes",
        choices=["magnitude", "separate", "both"],
        help="robot/signals: one magnitude signal per 3-axis sensor, every axis its own "
        "signal (columns '<axis>_<feature>'), or both (default magnitude)",
    )
    src.add_argument(
        "--conditions", help="robot loads in kg, e.g. 1+2+3 (default: all of 1, 2, 3, 5)"
    )
    src.add_argument(
        "--split",
        choices=["auto", "stratified", "block", "group", "run"],
        help="what the train/test split keeps whole: single rows, stratified by class "
        "(--data FILE's default, a table of independent rows); consecutive blocks of rows "
        "(the robot's and --signals' default: a time series); whole groups (--group) or runs "
        "(the same choice: 'group' and 'run' are one); default auto",
    )
    src.add_argument("--test-size", type=float, default=0.3, help="held-out fraction")


# Data options and the sources they apply to: one given for another source is refused, not
# silently ignored.
_DATA_OPTIONS = {
    "target": ("table", "signals"),
    "task": ("table",),
    "group": ("table",),
    "run_column": ("signals",),
    "sample_rate": ("signals",),
    "channels": ("signals",),
    "conditions": ("robot",),
    "axes": ("robot", "signals"),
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


def _split_for(source: str, split: str | None) -> str:
    """``--split`` resolved for the data source: robot and signal slices are a time series
    (blocks or runs, never single rows); a table's split is the library's (``data.SPLITS``)."""
    split = split or "auto"
    if source == "table":
        return "group" if split == "run" else split
    if split == "stratified":
        raise JaxselError(
            f"--split stratified would put slices of one stretch of signal on both sides of "
            f"{_SOURCE_NAMES[source]}'s split; use --split block or run"
        )
    return {"auto": "block", "group": "run"}.get(split, split)


def dataset_from_args(args):
    from jaxsel import data

    if not 0 < args.test_size < 1:
        raise JaxselError(f"--test-size must lie in (0, 1), got {args.test_size}")
    check_seed(args.seed)
    source = _check_data_options(args)
    split = _split_for(source, getattr(args, "split", None))
    target = args.target if args.target is not None else "label"
    axes = getattr(args, "axes", None) or "magnitude"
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
            log, split=split, test_size=args.test_size, seed=args.seed, axes=axes
        )
    if source == "robot":
        return data.robot_dataset(
            data.parse_loads(args.conditions),
            seed=args.seed,
            split=split,
            test_size=args.test_size,
            axes=axes,
        )
    return data.load_table(
        args.data,
        target=target,
        group=args.group,
        test_size=args.test_size,
        seed=args.seed,
        task=getattr(args, "task", None) or "auto",
        split=split,
    )
