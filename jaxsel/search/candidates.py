"""Candidate subsets from trained policies: deterministic (argmax) rollouts from the empty set
and from random starts, each also hill-climbed by single-feature flips on the calibrated proxy
(batched calls); and the per-feature score, the mean step reward when the policy added that
feature (the paper's feature score)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxsel import bitmask
from jaxsel import env as E
from jaxsel.agents.ppo import greedy_rollout
from jaxsel.reward.host import Reward


def feature_scores(reward_sum, count) -> np.ndarray:
    """Mean step reward when each feature was added; NaN for features never added."""
    reward_sum = np.asarray(reward_sum, dtype=np.float64)
    count = np.asarray(count, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, reward_sum / np.maximum(count, 1), np.nan)


def candidate_words(policy, net_params, env_params: E.EnvParams, key, n_starts: int):
    """Greedy final subsets of ``policy`` (``apply(params, obs, n_actions)`` → logits) from
    the empty set and ``n_starts`` Bernoulli(``start_p``) starts (each with the forced
    features; on wide data capped, ``EnvParams.start_cap``)."""
    d = env_params.n_features
    starts = jax.random.bernoulli(key, env_params.start_p, (n_starts, d))
    keys = jax.random.split(jax.random.fold_in(key, 1), n_starts)
    starts = jax.vmap(E.cap_start, in_axes=(0, 0, None))(keys, starts, env_params)
    starts = jnp.concatenate([env_params.with_forced(jnp.zeros((1, d), bool)), starts])
    words = bitmask.pack(starts)
    roll = jax.vmap(lambda w: greedy_rollout(policy, net_params, env_params, w)[0])
    return roll(words)


@functools.lru_cache(maxsize=8)
def candidates_fn(policy, n_starts: int):
    """Jitted candidate rollouts of ``policy`` for all agents, built once per policy."""
    return jax.jit(
        jax.vmap(
            lambda p, k, env_params: candidate_words(policy, p, env_params, k, n_starts),
            in_axes=(0, 0, None),
        )
    )


def hill_climb(reward: Reward, masks, max_rounds: int | None = None) -> np.ndarray:
    """Polish subsets by single-feature flips (add or drop) while the calibrated proxy reward
    rises (``Reward.neighbour_rewards`` scores every flip of a subset in one call)."""
    return climb(masks, lambda m: reward.proxy(m)["reward"], reward.neighbour_rewards, max_rounds)


def climb(masks, score, neighbour_scores, max_rounds: int | None = None) -> np.ndarray:
    """Move each subset to its best single flip while that gains: ``score`` (S, d) → (S,),
    ``neighbour_scores`` (S, d) → (S, d), flip j's score in column j (−inf: not a move). Each
    round scores the neighbours of the subsets that moved in the last one only."""
    masks = np.array(masks, dtype=bool)
    n, d = masks.shape
    current = np.asarray(score(masks), np.float64)
    active = np.ones(n, bool)  # a subset that did not move would score the same again
    for _ in range(max_rounds or 2 * d):
        rows = np.flatnonzero(active)
        scores = neighbour_scores(masks[rows])
        best = scores.argmax(axis=1)
        top = scores[np.arange(len(rows)), best]
        gain = top > current[rows] + 1e-7
        active[:] = False
        active[rows[gain]] = True
        if not gain.any():
            break
        moved = rows[gain]
        masks[moved, best[gain]] ^= True
        current[moved] = top[gain]
    return masks
