"""Every option of the typed configs (``jaxsel.options.option``), section by section: the
CLI's flags, the config file's keys, the estimator's parameter names and the table of differing
defaults in ``docs/usage.md`` are read from here (``tests/test_config_homes.py`` holds them to
it). Plain Python: ``--help`` reads it without JAX."""

from __future__ import annotations

import dataclasses
import functools

from jaxsel.agents.config import Hyperparams, TrainConfig
from jaxsel.options import SAME, shown
from jaxsel.reward.config import RewardConfig
from jaxsel.reward.weights import RewardWeights
from jaxsel.search.config import SelectionConfig


def sections() -> dict:
    """The config file's sections (and the resolved config's), each its class."""
    return {
        "train": TrainConfig,
        "ppo": Hyperparams,
        "reward": RewardWeights,
        "reward_rows": RewardConfig,
        "selection": SelectionConfig,
    }


@dataclasses.dataclass(frozen=True)
class Option:
    """One field of a section, as the CLI, the estimator and the docs see it."""

    section: str
    name: str
    default: object
    help: str
    flag: str | None
    estimator: str | None
    estimator_default: object  # PPOSelector's value (its parameter's default, or what it sets)
    differs: bool  # on purpose: the docs' table of defaults lists it
    choices: tuple | None
    metavar: str | None
    least: int | None
    shown_default: str | None


@functools.cache
def all_options() -> tuple[Option, ...]:
    """Every option of every section, in the sections' and fields' order (fields declared
    without ``option`` are not options: set by the run, not by a user)."""
    out = []
    for section, cls in sections().items():
        for f in dataclasses.fields(cls):
            if "help" not in f.metadata:
                continue
            if f.default is not dataclasses.MISSING:
                default = f.default
            elif f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            else:
                default = None  # a field with no default (the weights' metric vector)
            m = f.metadata
            differs = m["estimator_default"] is not SAME
            est_default = m["estimator_default"] if differs else m["estimator_spelling"]
            est_default = default if est_default is SAME else est_default
            out.append(
                Option(
                    section=section,
                    name=f.name,
                    default=default,
                    help=m["help"],
                    flag=m["flag"],
                    estimator=m["estimator"],
                    estimator_default=est_default,
                    differs=differs,
                    choices=m["choices"],
                    metavar=m["metavar"],
                    least=m["least"],
                    shown_default=m["shown_default"],
                )
            )
    return tuple(out)


def options_of(section: str) -> list[Option]:
    return [o for o in all_options() if o.section == section]


def flag_names(section: str | None = None) -> dict:
    """Field → the flag that sets it (of one section, or of all)."""
    opts = all_options() if section is None else options_of(section)
    return {o.name: o.flag for o in opts if o.flag is not None}


def estimator_names(section: str | None = None) -> dict:
    """Field → the ``PPOSelector`` parameter that sets it (of one section, or of all)."""
    opts = all_options() if section is None else options_of(section)
    return {o.name: o.estimator for o in opts if o.estimator is not None}


def estimator_default(param: str):
    """``PPOSelector``'s default for the parameter ``param``."""
    for o in all_options():
        if o.estimator == param:
            return o.estimator_default
    raise KeyError(param)


def differing_defaults() -> list[Option]:
    """The options whose ``PPOSelector`` default differs from the CLI's, on purpose."""
    return [o for o in all_options() if o.differs]


def defaults_table() -> str:
    """The Markdown table of ``differing_defaults`` that ``docs/usage.md`` holds."""
    rows = [
        "| option (flag / parameter) | CLI | `PPOSelector()` |",
        "|---|---|---|",
    ]
    for o in differing_defaults():
        name = " / ".join(f"`{n}`" for n in (o.flag, o.estimator) if n) or f"`{o.name}`"
        rows.append(f"| {name} | {shown(o.default)} | {shown(o.estimator_default)} |")
    return "\n".join(rows)
