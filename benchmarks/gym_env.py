"""The feature-selection MDP for Gymnasium, in NumPy, with jaxsel's proxy reward math.

Same states, actions and rewards as ``jaxsel.env`` (add a feature or stop; a chosen feature is
a no-op with reward 0 that uses a step; d + 1 step budget; step reward R(F′) − R(F)) and the
same composite reward as ``jaxsel.reward.evaluate`` — the masked RDA proxy, calibration map,
count and correlation penalties — computed one mask at a time with NumPy, as a user would write
it for Stable-Baselines3. ``reward_fn="rf"`` uses the RandomForest judge instead (the paper's
pipeline), cached by subset.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from numpy_reward import NumpyProxy

from jaxsel.reward.host import Reward


class FeatureSelectionEnv(gym.Env):
    """Gymnasium twin of ``jaxsel.env`` (no action masking in the space: a masked action is
    the same defined no-op as in jaxsel)."""

    metadata = {"render_modes": []}

    def __init__(self, reward: Reward, init_p: float = 0.1, reward_fn: str = "proxy", params=None):
        self.reward = reward
        self.d = reward.n_features
        self.init_p = init_p
        self.proxy = NumpyProxy(params or reward.params)
        self.reward_fn = reward_fn
        self.observation_space = gym.spaces.Box(0.0, 1.0, (self.d + 1,), np.float32)
        self.action_space = gym.spaces.Discrete(self.d + 1)

    def score(self, mask) -> float:
        if self.reward_fn == "rf":
            return float(self.reward.rf_reward(mask[None])["reward"][0])
        return self.proxy(mask)

    def _obs(self):
        return np.concatenate([self.mask, [self.steps / (self.d + 1)]]).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.mask = self.np_random.random(self.d) < self.init_p
        self.steps = 0
        self.current = self.score(self.mask)
        return self._obs(), {}

    def step(self, action):
        action = int(action)
        self.steps += 1
        reward = 0.0
        if action < self.d and not self.mask[action]:
            self.mask = self.mask.copy()
            self.mask[action] = True
            new = self.score(self.mask)
            reward, self.current = new - self.current, new
        done = action == self.d or self.mask.all() or self.steps >= self.d + 1
        return self._obs(), float(reward), bool(done), False, {"n_features": int(self.mask.sum())}
