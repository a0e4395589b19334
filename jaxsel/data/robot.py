"""The embedded simulated robot's dataset (``jaxsel.data.sim``), by load."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxsel.data import sim
from jaxsel.data.dataset import Dataset
from jaxsel.data.signals import dataset_from_signals, signal_log_from_simulation
from jaxsel.errors import JaxselError

_ROBOT_CACHE: dict = {}


def parse_loads(spec: str | None) -> tuple | None:
    """'1+2+3' or '1,2,3' → (1.0, 2.0, 3.0); None → all loads."""
    if spec is None or spec == "all":
        return None
    try:
        return tuple(float(p) for p in spec.replace("+", ",").split(",") if p.strip())
    except ValueError:
        raise JaxselError(f"conditions must be loads in kg like '1+2+3', got '{spec}'") from None


def robot_dataset(
    loads=None, seed: int = 0, params=None, split_seed: int | None = None, **kwargs
) -> Dataset:
    """The simulated robot's 23-feature dataset, for the given loads (kg; None = all).
    ``seed`` draws the simulation and, unless ``split_seed`` is given, the train/test split:
    repeated splits of one simulation vary ``split_seed`` alone."""
    params = params or sim.RobotParams()
    key = (seed, params)
    if key not in _ROBOT_CACHE:
        _ROBOT_CACHE[key] = sim.simulate(seed, params)
    raw = _ROBOT_CACHE[key]
    keep = np.ones(len(raw["run"]), dtype=bool)
    if loads is not None:
        unknown = sorted(set(loads) - set(params.loads_kg))
        if unknown:
            raise JaxselError(
                f"no simulated load of {unknown} kg; loads are {list(params.loads_kg)}"
            )
        keep = np.isin(raw["load_kg"], np.asarray(loads, dtype=np.float32))
    per_run = ("signals", "labels", "run", "condition", "load_kg", "wall_angle_deg")
    sub = {k: (v[keep] if k in per_run else v) for k, v in raw.items()}
    split = seed if split_seed is None else split_seed
    ds = dataset_from_signals(signal_log_from_simulation(sub), seed=split, **kwargs)
    meta = dict(
        ds.meta,
        source="robot",
        loads_kg=list(loads or params.loads_kg),
        sim_seed=seed,
        split_seed=split,
    )
    return dataclasses.replace(ds, meta=meta)
