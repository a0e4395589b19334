"""One calibration round during training: the map's target (the judge, or the masked-network
teacher) scores a sample of the subsets the agents visited that it has not scored yet, and
the agents' best ones; the proxy→target map is refitted on everything it has scored."""

from __future__ import annotations

import numpy as np

from jaxsel import bitmask
from jaxsel.reward.host import Reward
from jaxsel.reward.metrics import agreement

# Fewer scored subsets than this and the map stays as it is.
MIN_FIT_SUBSETS = 4
# Fewer new subsets than this and their agreement with the current map is not reported.
MIN_HOLDOUT_SUBSETS = 3


def calibrate(reward: Reward, visited, best, count: int, rng) -> dict:
    """Score new subsets and refit ``reward.params``'s map; returns what the round did.

    ``visited``: (S, d) bool distinct subsets the agents' episodes ended on
    (``visited_masks``); ``best``: (A, d) bool, the
    agents' best; ``count``: how many new visited subsets the judge scores (the teacher
    scores ``RewardConfig.teacher_subsets``); ``rng``: numpy Generator of that sample."""
    teacher = reward.target == "teacher"
    count = reward.config.teacher_subsets if teacher else count
    new = [m for m in np.asarray(visited, bool) if not reward.target_scored(m)]
    if len(new) > count:
        new = [new[i] for i in np.sort(rng.choice(len(new), count, replace=False))]
    new += [m for m in np.asarray(best, bool) if not reward.target_scored(m)]
    info = {"new_subsets": len(new)} | ({"target": "teacher"} if teacher else {})
    if len(new) >= MIN_HOLDOUT_SUBSETS:  # out of sample for the current map
        new_m = np.array(new)
        ag = agreement(reward.proxy(new_m)["reward"], reward.target_reward(new_m)["reward"])
        info.update({f"holdout_{k}": v for k, v in ag.items()})
    elif new:
        reward.target_reward(np.array(new))
    scored = np.unique(reward.target_scored_masks(), axis=0)
    if len(scored) >= MIN_FIT_SUBSETS:
        reward.params, stats = reward.fit_calibration(scored, reward.params, target=reward.target)
        info.update(stats)
    return info


def visited_masks(visited: dict, n_features: int) -> np.ndarray:
    """(S, d) bool: the distinct subsets of a chunk's ``visited`` record (packed words and
    ``done`` flags) that episodes ended on."""
    words = np.asarray(visited["words"])[np.asarray(visited["done"])]
    return bitmask.unpack_np(np.unique(words.reshape(-1, words.shape[-1]), axis=0), n_features)
