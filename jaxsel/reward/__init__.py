"""The reward: the composite score of a feature subset by a jitted proxy classifier,
calibrated against a random-forest judge.

The JAX side (``composite``, ``proxy``, ``incremental``, ``calibration``, ``metrics``) is what
the environment and the agents import; the host side (``host.Reward``, ``judge``,
``proxy_fit``, ``calibration_fit``) fits the proxy, runs the forest and refits the map, and is
the only part that needs scikit-learn.
"""

from jaxsel.reward.composite import RewardParams, RewardWeights, evaluate, reward_of_words
from jaxsel.reward.config import RewardConfig
from jaxsel.reward.metrics import METRICS, agreement

__all__ = [
    "METRICS",
    "RewardConfig",
    "RewardParams",
    "RewardWeights",
    "agreement",
    "evaluate",
    "reward_of_words",
]
