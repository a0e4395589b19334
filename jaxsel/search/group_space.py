"""The reward seen over feature groups: the host searches (hill-climb, swaps, the polish,
verification) flip whole groups when they run on a ``GroupSpace``.

A subset is a (G,) bool of groups; every call expands it to its columns and asks the
feature-level ``Reward``, whose judge and caches it shares. Only the attributes the searches
read are offered.
"""

from __future__ import annotations

import numpy as np

from jaxsel.groups import FeatureGroups
from jaxsel.reward.host import Reward, check_masks


class GroupSpace:
    """``reward`` over the groups of ``groups``: the searches' ``Reward`` with G 'features'."""

    def __init__(self, reward: Reward, groups: FeatureGroups):
        self.features = reward
        self.groups = groups
        self.n_features = groups.n_groups
        self.forced = groups.project(reward.forced)  # groups wholly kept
        self.config = reward.config
        self.weights = reward.weights
        self.dataset = reward.dataset
        self.task = reward.task

    def _cols(self, masks) -> np.ndarray:
        return self.groups.expand(check_masks(masks, self.n_features))

    def with_count_penalty(self, count_penalty: float) -> GroupSpace:
        return GroupSpace(self.features.with_count_penalty(count_penalty), self.groups)

    def proxy(self, masks, params=None, with_soft: bool = False) -> dict:
        return self.features.proxy(self._cols(masks), params, with_soft)

    def neighbour_rewards(self, masks) -> np.ndarray:
        """(B, G): the calibrated proxy's reward of every one-group flip; −inf for a forced
        group."""
        masks = check_masks(masks, self.n_features)
        n, G = masks.shape
        flips = (masks[:, None, :] ^ np.eye(G, dtype=bool)[None]).reshape(-1, G)
        out = self.proxy(flips)["reward"].reshape(n, G).astype(np.float32)
        out[:, self.forced] = -np.inf
        return out

    @property
    def teacher(self):
        return self.features.teacher

    def teacher_reward(self, masks) -> dict:
        return self.features.teacher_reward(self._cols(masks))

    def rf_cached(self, mask) -> bool:
        return self.features.rf_cached(self._cols(np.asarray(mask, bool)[None])[0])

    def rf_scored_masks(self) -> np.ndarray:
        """(S, G): the judged subsets that are unions of whole groups."""
        masks = self.features.rf_scored_masks()
        return self.groups.project(masks[self.groups.whole(masks)])

    def rf_metrics(self, masks, second_forest: bool = False) -> np.ndarray:
        return self.features.rf_metrics(self._cols(masks), second_forest)

    def rf_screen(self, masks, trees: int) -> np.ndarray:
        return self.features.rf_screen(self._cols(masks), trees)

    def rf_work(self) -> tuple[int, int]:
        return self.features.rf_work()

    def rf_subsets_tried(self) -> int:
        return self.features.rf_subsets_tried()

    def rf_paired_standard_errors(self, base, masks, balanced: bool = False) -> np.ndarray:
        base = self._cols(np.asarray(base, bool)[None])[0]
        return self.features.rf_paired_standard_errors(base, self._cols(masks), balanced)

    def fresh_metrics(self, masks) -> np.ndarray:
        return self.features.fresh_metrics(self._cols(masks))

    def fresh_paired_standard_errors(self, base, masks) -> np.ndarray:
        base = self._cols(np.asarray(base, bool)[None])[0]
        return self.features.fresh_paired_standard_errors(base, self._cols(masks))

    def rf_reward(self, masks, second_forest: bool = False) -> dict:
        return self.features.rf_reward(self._cols(masks), second_forest)

    def compose_metrics(self, metrics, masks) -> dict:
        return self.features.compose_metrics(metrics, self._cols(masks))
