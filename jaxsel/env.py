"""The feature-selection MDP of paper §3.3.1 as a pure, jittable, gymnax-style environment.

State: the chosen subset as packed uint32 words, the step count and the current score R(F).
Actions 0..d-1 add that feature; action d stops. Chosen features are masked invalid; taking
one anyway is a defined no-op: the subset is unchanged, the reward is 0, and the step still
counts (so an episode always ends within ``max_steps``). The step reward is R(F′) − R(F), so
an episode's return telescopes to R(final) − R(initial). Episodes end on stop, when every
feature is chosen, or at ``max_steps``, and reset automatically; ``info`` carries the
finished episode's subset and score.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxsel import bitmask
from jaxsel.reward import RewardParams, reward_of_words

INIT_MODES = ("empty", "fixed", "bernoulli")


class EnvParams(struct.PyTreeNode):
    reward: RewardParams
    init_p: float = 0.1  # Bernoulli(p) initial subset
    max_steps: int = struct.field(pytree_node=False, default=0)  # 0 → d + 1
    init_mode: str = struct.field(pytree_node=False, default="bernoulli")
    init_size: int = struct.field(pytree_node=False, default=0)  # for init_mode="fixed"
    # Optional pool of scored initial subsets (``with_initial_pool``): reset draws from it
    # instead of scoring a fresh subset, so an auto-resetting step costs one reward call.
    pool_words: jnp.ndarray | None = None  # (P, W) uint32
    pool_scores: jnp.ndarray | None = None  # (P,)

    @property
    def n_features(self) -> int:
        return self.reward.n_features

    @property
    def horizon(self) -> int:
        return self.max_steps or self.n_features + 1


class EnvState(struct.PyTreeNode):
    words: jnp.ndarray  # (W,) uint32
    initial_words: jnp.ndarray  # (W,) uint32, the episode's starting subset
    score: jnp.ndarray  # () float32, R(current subset)
    initial_score: jnp.ndarray  # ()
    steps: jnp.ndarray  # () int32
    episode_return: jnp.ndarray  # ()


def _initial_mask(key, params: EnvParams):
    d = params.n_features
    if params.init_mode == "empty":
        return jnp.zeros(d, dtype=bool)
    if params.init_mode == "fixed":
        chosen = jax.random.permutation(key, d)[: params.init_size]
        return jnp.zeros(d, dtype=bool).at[chosen].set(True)
    return jax.random.bernoulli(key, params.init_p, (d,))


def observation(state: EnvState, params: EnvParams):
    """Float vector: the subset's bits, then the fraction of the step budget used."""
    bits = bitmask.unpack(state.words, params.n_features).astype(jnp.float32)
    frac = state.steps.astype(jnp.float32) / params.horizon
    return jnp.concatenate([bits, frac[None]])


def action_mask(state: EnvState, params: EnvParams):
    """(d+1,) bool: unchosen features and the stop action are valid."""
    chosen = bitmask.unpack(state.words, params.n_features)
    return jnp.concatenate([~chosen, jnp.ones(1, dtype=bool)])


def with_initial_pool(key, params: EnvParams, size: int) -> EnvParams:
    """``params`` with ``size`` initial subsets drawn and scored in one batch. Resets then
    draw uniformly from the pool: the same initial-state distribution (up to the pool's
    finite sample) at one reward call per ``size`` resets instead of one per env step."""
    masks = jax.vmap(_initial_mask, in_axes=(0, None))(jax.random.split(key, size), params)
    words = jax.vmap(bitmask.pack)(masks)
    scores = jax.vmap(reward_of_words, in_axes=(None, 0))(params.reward, words)
    return params.replace(pool_words=words, pool_scores=scores)


def reset(key, params: EnvParams):
    if params.pool_words is None:
        words = bitmask.pack(_initial_mask(key, params))
        score = reward_of_words(params.reward, words)
    else:
        i = jax.random.randint(key, (), 0, params.pool_words.shape[0])
        words, score = params.pool_words[i], params.pool_scores[i]
    state = EnvState(
        words=words,
        initial_words=words,
        score=score,
        initial_score=score,
        steps=jnp.zeros((), jnp.int32),
        episode_return=jnp.zeros((), jnp.float32),
    )
    return observation(state, params), state


def step_env(key, state: EnvState, action, params: EnvParams):
    """One transition without auto-reset."""
    del key
    d = params.n_features
    chosen = bitmask.unpack(state.words, d)
    is_stop = action == d
    already = jnp.where(is_stop, False, chosen[jnp.clip(action, 0, d - 1)])
    adds = ~is_stop & ~already
    new_mask = chosen | (jax.nn.one_hot(action, d, dtype=bool) & adds)
    words = bitmask.pack(new_mask)
    new_score = jnp.where(adds, reward_of_words(params.reward, words), state.score)
    reward = new_score - state.score
    steps = state.steps + 1
    done = is_stop | new_mask.all() | (steps >= params.horizon)
    new_state = state.replace(
        words=words, score=new_score, steps=steps, episode_return=state.episode_return + reward
    )
    return new_state, reward, done


def step(key, state: EnvState, action, params: EnvParams):
    """gymnax-style step with auto-reset: (obs, state, reward, done, info)."""
    key_reset, key_step = jax.random.split(key)
    d = params.n_features
    was_chosen = bitmask.unpack(state.words, d)[jnp.clip(action, 0, d - 1)]
    after, reward, done = step_env(key_step, state, action, params)
    _, fresh = reset(key_reset, params)
    next_state = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), fresh, after)
    info = {
        "final_words": after.words,
        "final_score": after.score,
        "initial_score": after.initial_score,
        "episode_return": after.episode_return,
        "episode_length": after.steps,
        "added": jnp.where((action < d) & ~was_chosen, action, -1),  # -1: stop or no-op
    }
    return observation(next_state, params), next_state, reward, done, info
