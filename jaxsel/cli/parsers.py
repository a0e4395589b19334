"""The command line's own parsers: comma-separated seeds and count penalties, the
hyperparameter grid's ``name=v1,v2`` tokens, and the ``--config`` TOML file, whose sections
are the resolved config's (``RunSpec.resolved``)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from jaxsel.agents.config import REWARD_FIELDS, Hyperparams, check_lambdas
from jaxsel.errors import JaxselError
from jaxsel.run.options import sections
from jaxsel.search.config import FORMER_KEYS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

GRID_KEYS = {
    "lr": "lr",
    "clip": "clip_eps",
    "ent": "ent_coef",
    "ent_coef": "ent_coef",
    "clip_eps": "clip_eps",
    "gamma": "gamma",
    "count": "count_penalty",
    "count_penalty": "count_penalty",
}

# Fields a section's class has that the file does not set: --seed sets the reward's seed, the
# data its task; a grid (or --front) sets an agent's own count penalty.
NOT_IN_TOML = {"reward_rows": {"seed", "task"}, "ppo": set(REWARD_FIELDS)}


def parse_grid(tokens: list[str] | None) -> dict[str, list[float]]:
    """['lr=1e-4,1e-3', 'clip=0.2,0.3'] → {'lr': [...], 'clip_eps': [...]}."""
    grid: dict[str, list[float]] = {}
    for tok in tokens or []:
        if "=" not in tok:
            raise JaxselError(
                f"grid entry '{tok}' must look like name=v1,v2 (names: lr, clip, ent, gamma, count)"
            )
        name, values = tok.split("=", 1)
        field = GRID_KEYS.get(name.strip())
        if field is None:
            raise JaxselError(
                f"unknown grid parameter '{name}' (use lr, clip, ent, gamma or count)"
            )
        try:
            vals = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            raise JaxselError(f"grid values for '{name}' must be numbers, got '{values}'") from None
        if not vals:
            raise JaxselError(f"grid parameter '{name}' has no values")
        if field in grid:
            raise JaxselError(f"grid parameter '{name}' is given twice")
        if len(set(vals)) < len(vals):
            raise JaxselError(f"grid values for '{name}' repeat a value: '{values}'")
        for v in vals:
            Hyperparams(**{field: v}).validate()
        grid[field] = vals
    return grid


def parse_seeds(text: str, flag: str = "--seeds") -> list[int]:
    """'0,1,2' → [0, 1, 2]: non-negative, each once (a repeated seed repeats an agent)."""
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise JaxselError(f"{flag} must be comma-separated integers, got '{text}'") from None
    if not seeds:
        raise JaxselError(f"{flag} is empty")
    negative = [s for s in seeds if s < 0]
    if negative:
        raise JaxselError(f"{flag} must be non-negative integers, got {negative[0]}")
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise JaxselError(f"{flag} repeats {', '.join(map(str, repeated))}: each run needs its own")
    return seeds


def parse_lambdas(text: str, flag: str = "--front-lambdas") -> list[float]:
    """'0,0.002,0.004' → [0.0, 0.002, 0.004]: at least two distinct non-negative numbers."""
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise JaxselError(f"{flag} must be comma-separated numbers, got '{text}'") from None
    return check_lambdas(vals, flag, shown=f"'{text}'")


def toml_keys() -> dict[str, set]:
    """The keys each section of a config file may hold: its class's fields."""
    return {
        section: {f.name for f in dataclasses.fields(cls)} - NOT_IN_TOML.get(section, set())
        for section, cls in sections().items()
    }


def load_toml(path) -> dict:
    """Read a config TOML with optional sections [train] (TrainConfig), [ppo] (Hyperparams),
    [reward] (RewardWeights), [reward_rows] (RewardConfig, less its seed: --seed sets it) and
    [selection] (SelectionConfig): the sections of the resolved config in mask.json, so a
    run's config can be copied into a file. Unknown sections or keys are errors."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise JaxselError(f"config file not found: {path}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise JaxselError(f"config file {path} is not valid TOML: {exc}") from None
    known = toml_keys()
    for section, values in doc.items():
        if section not in known or not isinstance(values, dict):
            raise JaxselError(
                f"config file {path}: unknown section [{section}] (use {', '.join(known)})"
            )
        former = set(FORMER_KEYS) if section == "selection" else set()
        unknown = sorted(set(values) - known[section] - former)
        if unknown:
            raise JaxselError(
                f"config file {path}: unknown key(s) in [{section}]: {', '.join(unknown)}"
            )
    return doc
