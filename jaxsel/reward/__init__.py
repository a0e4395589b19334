"""The reward: the composite score of a feature subset by a jitted proxy classifier,
calibrated against a random-forest judge.

The JAX side (``composite``, ``proxy``, ``incremental``, ``calibration``, ``metrics``) is what
the environment and the agents import; the host side (``host.Reward``, ``judge``,
``proxy_fit``, ``calibration_fit``) fits the proxy, runs the forest and refits the map, and is
the only part that needs scikit-learn.
"""

import importlib

from jaxsel.reward.config import RewardConfig
from jaxsel.reward.weights import RewardWeights

# The JAX side, imported on first use so that reading the configuration needs no JAX.
_LAZY = {
    "RewardParams": "composite",
    "evaluate": "composite",
    "reward_of_words": "composite",
    "METRICS": "metrics",
    "agreement": "metrics",
}

__all__ = [
    "METRICS",
    "RewardConfig",
    "RewardParams",
    "RewardWeights",
    "agreement",
    "evaluate",
    "reward_of_words",
]


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f"jaxsel.reward.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'jaxsel.reward' has no attribute {name!r}")
