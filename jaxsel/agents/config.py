"""Typed training configuration: static fields (shapes, loop sizes) apart from the
hyperparameters that may differ between agents of one vmapped grid."""

from __future__ import annotations

import dataclasses
import itertools
import numbers

import numpy as np

from jaxsel.errors import JaxselError
from jaxsel.options import option
from jaxsel.reward.weights import RewardWeights

# ``checkpoint_every="auto"``: checkpoints once training has run this many seconds.
CHECKPOINT_AFTER_S = 30.0

# The fields of ``TrainConfig`` that shape the training program (``ppo.make_train``).
PROGRAM_FIELDS = (
    "num_envs",
    "num_steps",
    "update_epochs",
    "num_minibatches",
    "hidden",
    "updates_per_chunk",
    "anneal_lr",
    "reset_pool",
)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static settings: changing one recompiles."""

    num_envs: int = option(
        64,
        help="parallel envs per agent",
        flag="--num-envs",
        estimator="num_envs",
        estimator_default=32,
    )
    num_steps: int = option(
        16,
        help="rollout length per PPO update",
        flag="--num-steps",
        estimator="num_steps",
        estimator_default=8,
    )
    total_steps: int = option(
        81_920,
        help="env steps per agent (rounded up to whole chunks)",
        flag="--total-steps",
        estimator="total_steps",
        estimator_default=20_000,
    )
    update_epochs: int = option(4, help="PPO epochs over each rollout")
    num_minibatches: int = option(
        4,
        help="minibatches per PPO epoch",
        estimator_default=2,  # 1 where envs × steps is odd
    )
    hidden: tuple = option(
        (64, 64),
        help="the policy and value networks' hidden layer sizes",
        flag="--hidden",
        estimator="hidden",
        estimator_default=(64,),
        metavar="N,N,...",
    )
    updates_per_chunk: int = option(
        10,
        help="PPO updates per jitted call; calibrations and checkpoints come between calls",
        estimator_default=5,
    )
    anneal_lr: bool = option(True, help="anneal the learning rate linearly to 0")
    max_steps: int = option(0, help="an episode's step budget; 0: d + 1")
    init_mode: str = option(
        "bernoulli", help="an episode's first subset: empty, fixed (init_size) or bernoulli"
    )
    init_size: int = option(0, help="the first subset's size with init_mode fixed")
    start_features: int = option(
        8,
        help="a Bernoulli start holds init_p·d features on average, at most this many (init_p "
        "lowered to start_features / d on wide data: env.start_probability); 0: no limit",
    )
    reset_pool: bool = option(
        True,
        help="auto-resets draw from a per-update pool of max(num_envs, 64) scored first subsets",
    )
    calibrate_every: int = option(
        3,
        help="chunks between the judge's calibrations of the reward; 0: none",
        flag="--calibrate-every",
        estimator="calibrate_every",
    )
    calibration_subsets: int = option(
        5, help="new distinct visited subsets the judge scores per calibration"
    )
    patience: int = option(
        0,
        help="stop training once the best judged reward has not risen for this many "
        "calibrations (metrics.jsonl's last line says so); 0: train every step",
        flag="--patience",
        estimator="patience",
    )
    keep_checkpoints: int = option(3, help="checkpoints kept in the run folder")
    checkpoint_every: int | str = option(
        "auto",
        help="chunks between checkpoints (for --resume); 0: none; auto: after every chunk once "
        f"training has run {CHECKPOINT_AFTER_S:g} s, so that a run that trains in seconds "
        "writes none",
        flag="--checkpoint-every",
        estimator_default=0,  # a fit writes no file
        metavar="N|auto",
        least=0,
    )

    @property
    def num_chunks(self) -> int:
        """Jitted chunks of ``updates_per_chunk`` updates that cover ``total_steps`` (rounded up)."""
        per_chunk = self.num_envs * self.num_steps * self.updates_per_chunk
        return max(1, -(-self.total_steps // per_chunk))

    @property
    def num_updates(self) -> int:
        return self.num_chunks * self.updates_per_chunk

    def program_key(self) -> TrainConfig:
        """This config with every field the training program does not read at its default
        (``total_steps``: one chunk): configs with the same key share compiled programs."""
        shaping = {f: getattr(self, f) for f in PROGRAM_FIELDS}
        return TrainConfig(**shaping, total_steps=self.num_envs * self.num_steps)

    def validate(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "checkpoint_every" and v == "auto":
                continue
            if f.name == "hidden":
                ok = isinstance(v, tuple | list) and all(
                    isinstance(h, numbers.Integral) and not isinstance(h, bool) for h in v
                )
                kind = "a list of layer sizes"
            elif isinstance(f.default, bool):
                ok, kind = isinstance(v, bool), "true or false"
            elif isinstance(f.default, int) or f.name == "checkpoint_every":
                ok = isinstance(v, numbers.Integral) and not isinstance(v, bool)
                kind = "an integer" if f.name != "checkpoint_every" else "an integer or 'auto'"
            else:
                ok, kind = isinstance(v, str), "a string"
            if not ok:
                raise JaxselError(f"{f.name} must be {kind}, got {v!r}", f.name)
        for name in (
            "num_envs",
            "num_steps",
            "total_steps",
            "update_epochs",
            "num_minibatches",
            "updates_per_chunk",
        ):
            if getattr(self, name) < 1:
                raise JaxselError(f"{name} must be at least 1, got {getattr(self, name)}", name)
        if (self.num_envs * self.num_steps) % self.num_minibatches:
            raise JaxselError(
                f"num_minibatches ({self.num_minibatches}) must divide num_envs × num_steps "
                f"({self.num_envs * self.num_steps})",
                "num_minibatches",
                mentions=("num_envs", "num_steps"),
            )
        for name in (
            "calibrate_every",
            "calibration_subsets",
            "keep_checkpoints",
            "checkpoint_every",
            "max_steps",
            "init_size",
            "patience",
            "start_features",
        ):
            if getattr(self, name) != "auto" and getattr(self, name) < 0:
                raise JaxselError(f"{name} must not be negative, got {getattr(self, name)}", name)
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise JaxselError(f"hidden layer sizes must be positive, got {self.hidden}", "hidden")
        if self.patience and not self.calibrate_every:
            raise JaxselError(
                "patience counts calibrations: it needs calibrate_every > 0",
                "patience",
                mentions=("calibrate_every",),
            )
        if self.init_mode not in ("empty", "fixed", "bernoulli"):
            raise JaxselError(
                f"init_mode must be empty, fixed or bernoulli, got '{self.init_mode}'", "init_mode"
            )
        return self


@dataclasses.dataclass(frozen=True)
class Hyperparams:
    """Per-agent PPO hyperparameters (vmappable: ``agents.ppo`` registers the pytree). Defaults
    from the paper: lr 1e-3, clip 0.2, γ 0.95. A plain dataclass, read without JAX."""

    lr: float = option(1e-3, help="learning rate", flag="--lr", estimator="lr")
    clip_eps: float = option(0.2, help="PPO clip range", flag="--clip", estimator="clip")
    ent_coef: float = option(0.01, help="entropy bonus", flag="--ent-coef", estimator="ent_coef")
    vf_coef: float = option(0.5, help="value loss weight")
    gamma: float = option(0.95, help="discount factor", flag="--gamma", estimator="gamma")
    gae_lambda: float = option(0.95, help="GAE λ")
    max_grad_norm: float = option(0.5, help="gradient clipping by global norm")
    clip_final_frac: float = option(
        1.0, help="the clip range decays linearly to this fraction of clip_eps"
    )
    init_p: float = option(0.1, help="a Bernoulli first subset's probability per feature")
    # The agent's own count penalty λ, for a grid over λ (an accuracy–size front); NaN: the
    # reward's (``RewardWeights.count_penalty``). Set by the grid, not by [ppo].
    count_penalty: float = float("nan")

    def replace(self, **changes) -> Hyperparams:
        return dataclasses.replace(self, **changes)

    def as_dict(self):
        """The [ppo] section: every field but the reward's ``count_penalty``."""
        return {
            f.name: float(getattr(self, f.name))
            for f in dataclasses.fields(self)
            if f.name not in REWARD_FIELDS
        }

    def validate(self) -> Hyperparams:
        """One-line errors for values PPO cannot train with (a scalar agent's, host-side)."""
        for name, (lo, hi, lo_open, hi_open) in HYPERPARAM_RANGES.items():
            v = float(getattr(self, name))
            if name in REWARD_FIELDS and np.isnan(v):
                continue
            below = v <= lo if lo_open else v < lo
            above = v >= hi if hi_open else v > hi
            if not np.isfinite(v) or below or above:
                span = f"{'(' if lo_open else '['}{lo:g}, {'∞' if hi == np.inf else f'{hi:g}'}"
                span += ")" if hi_open else "]"
                raise JaxselError(f"{name} must lie in {span}, got {v:g}", name)
        return self


# (low, high, low excluded, high excluded) per Hyperparams field.
HYPERPARAM_RANGES = {
    "lr": (0.0, np.inf, True, True),
    "clip_eps": (0.0, 1.0, True, True),
    "ent_coef": (0.0, np.inf, False, True),
    "vf_coef": (0.0, np.inf, False, True),
    "gamma": (0.0, 1.0, True, False),
    "gae_lambda": (0.0, 1.0, False, False),
    "max_grad_norm": (0.0, np.inf, True, True),
    "clip_final_frac": (0.0, 1.0, False, False),
    "init_p": (0.0, 1.0, False, False),
    "count_penalty": (0.0, np.inf, False, True),
}
# Hyperparams fields that override the reward's weights for one agent (NaN: they do not).
REWARD_FIELDS = ("count_penalty",)


def check_seed(seed: int, param: str = "seed") -> int:
    """A seed must be a non-negative integer (numpy's generators take no other)."""
    if seed < 0:
        raise JaxselError(f"{param} must be a non-negative integer, got {seed}", param)
    return seed


def expand_grid(base: Hyperparams, grid: dict[str, list[float]], seeds: list[int]):
    """Cartesian product: returns (stacked Hyperparams with a leading agent axis, seeds, rows)."""
    names = list(grid)
    rows = []
    for seed in seeds:
        for combo in itertools.product(*(grid[n] for n in names)) if names else [()]:
            rows.append((seed, dict(zip(names, combo, strict=True))))
    hps = [base.replace(**kw).validate() for _, kw in rows]
    stacked = _stack(hps)
    return stacked, [s for s, _ in rows], [kw for _, kw in rows]


def _stack(hps):
    import jax.numpy as jnp

    fields = [f.name for f in dataclasses.fields(Hyperparams)]
    return Hyperparams(
        **{f: jnp.asarray([float(getattr(h, f)) for h in hps], jnp.float32) for f in fields}
    )


# A front's default count penalties, as multiples of the reward's own λ: from none (nearly
# every feature that helps at all) to 16× (one or two features on the robot data), the own λ
# among them so that the front holds the default run's point.
FRONT_SCALES = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)
# The λ the scales multiply when the reward's own is 0: the default reward's.
FRONT_BASE = float(RewardWeights.count_penalty)


def front_lambdas(count_penalty: float) -> list[float]:
    """The default count-penalty grid of a front around the reward's ``count_penalty``."""
    base = float(count_penalty) or FRONT_BASE
    return [base * s for s in FRONT_SCALES]


def check_lambdas(values, param: str = "front_lambdas", shown: str | None = None) -> list[float]:
    """A front's count penalties, sorted: at least two distinct non-negative numbers.
    ``shown``: how a refusal quotes the values (default their repr)."""
    shown = repr(values) if shown is None else shown
    try:
        vals = [float(v) for v in values]
    except (TypeError, ValueError):
        raise JaxselError(f"{param} must be numbers, got {values!r}", param) from None
    bad = [v for v in vals if not (np.isfinite(v) and v >= 0)]
    if bad:
        raise JaxselError(f"{param} must be non-negative numbers, got {bad[0]:g}", param)
    if len(set(vals)) < 2:
        raise JaxselError(f"{param} needs at least two distinct values, got {shown}", param)
    if len(set(vals)) < len(vals):
        raise JaxselError(f"{param} repeats a value: {shown}", param)
    return sorted(vals)
