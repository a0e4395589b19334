"""The feature-selection MDP of paper §3.3.1 as a pure, jittable, gymnax-style environment.

State: the chosen subset as packed uint32 words, the step count and the current score R(F).
Actions 0..d-1 add that feature; action d stops (with feature groups, ``EnvParams.groups``,
actions 0..G-1 add a whole group and G stops). Chosen features are masked invalid; taking
one anyway is a defined no-op: the subset is unchanged, the reward is 0, and the step still
counts (so an episode always ends within ``max_steps``). The step reward is R(F′) − R(F), so
an episode's return telescopes to R(final) − R(initial). The state carries the proxy's cache of
the current subset (``jaxsel.reward.incremental``), so a step's reward is a rank-1 update, O(d²), not
a fresh masked inverse, O(d³). Episodes end on stop, when every
feature is chosen, or at ``max_steps``, and reset automatically; ``info`` carries the
finished episode's subset and score.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxsel import bitmask
from jaxsel.reward import RewardParams, compact
from jaxsel.reward import incremental as inc

INIT_MODES = ("empty", "fixed", "bernoulli")


class EnvParams(struct.PyTreeNode):
    reward: RewardParams
    init_p: float = 0.1  # Bernoulli(p) initial subset
    max_steps: int = struct.field(pytree_node=False, default=0)  # 0 → d + 1
    init_mode: str = struct.field(pytree_node=False, default="bernoulli")
    init_size: int = struct.field(pytree_node=False, default=0)  # for init_mode="fixed"
    # A Bernoulli start's mean size at most (``start_probability``); 0: init_p·d.
    start_features: int = struct.field(pytree_node=False, default=0)
    # Features every subset holds (``--keep-features``): in each start, so never an action.
    forced: tuple = struct.field(pytree_node=False, default=())
    # Optional pool of scored initial subsets with their proxy caches (``with_initial_pool``):
    # reset draws from it instead of building a fresh subset's cache by the batch proxy.
    pool_words: jnp.ndarray | None = None  # (P, W) uint32
    pool_scores: jnp.ndarray | None = None  # (P,)
    pool_cache: inc.ProxyCache | None = None  # leading P axis
    # Feature groups (``jaxsel.groups``): (G, m) int32 columns of each group, −1 padded. The
    # actions then add a whole group; None: every feature is its own action.
    groups: jnp.ndarray | None = None

    @property
    def n_features(self) -> int:
        return self.reward.n_features

    @property
    def n_choices(self) -> int:
        """Actions that add: the groups, or the features."""
        return self.n_features if self.groups is None else self.groups.shape[0]

    @property
    def n_actions(self) -> int:
        return self.n_choices + 1  # and stop

    @property
    def horizon(self) -> int:
        return self.max_steps or self.n_choices + 1

    @property
    def cache_kind(self) -> str:
        """``factor`` when episodes grow the empty set by at most half of d features (the
        precision as K = max_steps rank-1 rows, K·d floats instead of d²), else ``dense``."""
        d = self.n_features
        short = 0 < self.max_steps <= d // 2
        empty = self.init_mode == "empty" and not self.forced
        return "factor" if empty and short and self.groups is None else "dense"

    @property
    def start_cap(self) -> int:
        """Most features a random start holds: on wide data ``compact.block_size(d)`` (a
        Bernoulli start with more keeps a random that many), so that its cache is built from
        its block alone (``compact``); else d."""
        K = compact.block_size(self.n_features)
        if not K or (self.init_mode == "fixed" and self.init_size > K):
            return self.n_features
        return K

    @property
    def start_p(self):
        """The Bernoulli start's probability: ``init_p``, lowered on wide data to
        ``start_features / d`` (``start_probability``)."""
        return start_probability(self.init_p, self.n_features, self.start_features)

    @property
    def forced_mask(self):
        """(d,) bool: the features every subset holds."""
        return jnp.zeros(self.n_features, bool).at[jnp.asarray(self.forced, int)].set(True)

    def with_forced(self, mask):
        """(..., d) bool ``mask`` with the forced features added."""
        if not self.forced:
            return mask
        return mask | self.forced_mask


def start_probability(init_p, d: int, start_features: int):
    """``init_p``, or ``start_features / d`` where that is smaller (``start_features`` > 0):
    a Bernoulli(0.1) start on 500 columns holds 50, most of them noise, and an add-only
    episode cannot drop them; 8 leaves every table of up to 80 columns at ``init_p`` = 0.1."""
    if not start_features:
        return init_p
    return jnp.minimum(init_p, start_features / d)


class EnvState(struct.PyTreeNode):
    words: jnp.ndarray  # (W,) uint32
    initial_words: jnp.ndarray  # (W,) uint32, the episode's starting subset
    score: jnp.ndarray  # () float32, R(current subset)
    initial_score: jnp.ndarray  # ()
    steps: jnp.ndarray  # () int32
    episode_return: jnp.ndarray  # ()
    cache: inc.ProxyCache | inc.FactorCache  # the proxy's state of the current subset


def expand_groups(chosen, params: EnvParams):
    """(G,) bool chosen groups → (d,) bool, their columns (``chosen`` itself without groups)."""
    if params.groups is None:
        return chosen
    g = params.groups
    cols = jnp.where(g >= 0, g, params.n_features)  # padding → dropped
    on = jnp.broadcast_to(chosen[:, None], g.shape).astype(jnp.int32)
    return jnp.zeros(params.n_features, jnp.int32).at[cols].max(on, mode="drop") > 0


def _initial_mask(key, params: EnvParams):
    d, n = params.n_features, params.n_choices
    if params.init_mode == "empty":
        return params.with_forced(jnp.zeros(d, dtype=bool))
    if params.init_mode == "fixed":  # init_size features, or groups where there are groups
        chosen = jax.random.permutation(key, n)[: params.init_size]
        return params.with_forced(expand_groups(jnp.zeros(n, bool).at[chosen].set(True), params))
    return random_start(key, params)


def random_start(key, params: EnvParams):
    """A Bernoulli(``params.start_p``) subset of the features (or of the groups) with the
    forced features, capped to ``params.start_cap`` features (the forced ones always kept)."""
    draw = jax.random.bernoulli(key, params.start_p, (params.n_choices,))
    return cap_start(jax.random.fold_in(key, 1), expand_groups(draw, params), params)


def cap_start(key, mask, params: EnvParams):
    """The (d,) bool start ``mask`` with the forced features and, on wide data, at most
    ``params.start_cap`` features: the forced ones and a random rest (whole groups)."""
    d, n_forced = params.n_features, len(params.forced)
    if params.start_cap < d:
        free = mask & ~params.forced_mask if n_forced else mask
        if params.groups is None:
            mask = compact.cap_features(key, free, params.start_cap - n_forced)
        else:
            mask = _cap_groups(key, free, params, params.start_cap - n_forced)
    return params.with_forced(mask)


def _cap_groups(key, mask, params: EnvParams, K: int):
    """The whole groups of the (d,) ``mask``, a random order of them kept while their columns
    number at most ``K``."""
    g = params.groups
    member = g >= 0
    whole = jnp.where(member, mask[jnp.clip(g, 0)], True).all(1) & member.any(1)
    size = member.sum(1)
    order = jnp.argsort(jnp.where(whole, jax.random.uniform(key, whole.shape), 2.0))
    total = jnp.cumsum(jnp.where(whole, size, 0)[order])
    keep = jnp.zeros_like(whole).at[order].set(whole[order] & (total <= K))
    return expand_groups(keep, params)


def observation(state: EnvState, params: EnvParams):
    """Float vector: the subset's bits, then the fraction of the step budget used."""
    bits = bitmask.unpack(state.words, params.n_features).astype(jnp.float32)
    frac = state.steps.astype(jnp.float32) / params.horizon
    return jnp.concatenate([bits, frac[None]])


def action_mask(state: EnvState, params: EnvParams):
    """(n_actions,) bool: unchosen features (groups with an unchosen column) and the stop
    action are valid."""
    chosen = bitmask.unpack(state.words, params.n_features)
    if params.groups is not None:
        g = params.groups
        chosen = jnp.where(g >= 0, chosen[jnp.clip(g, 0)], True).all(1)
    return jnp.concatenate([~chosen, jnp.ones(1, dtype=bool)])


def with_initial_pool(key, params: EnvParams, size: int) -> EnvParams:
    """``params`` with ``size`` initial subsets drawn and scored in one batch. Resets then
    draw uniformly from the pool: the same initial-state distribution (up to the pool's
    finite sample) at one batch evaluation per ``size`` resets instead of one per env step."""
    masks = jax.vmap(_initial_mask, in_axes=(0, None))(jax.random.split(key, size), params)
    cache = inc.caches_of_masks(params.reward, masks, params.start_cap)
    scores = jax.vmap(inc.score, in_axes=(None, 0, 0))(params.reward, cache, masks)
    return params.replace(
        pool_words=jax.vmap(bitmask.pack)(masks), pool_scores=scores, pool_cache=cache
    )


def state_of_mask(mask, params: EnvParams) -> EnvState:
    """A fresh episode's state at the (d,) bool ``mask`` of at most ``params.start_cap``
    features, its cache built from scratch (``incremental.caches_of_masks``)."""
    cache = inc.caches_of_masks(params.reward, mask[None], params.start_cap)
    cache = jax.tree_util.tree_map(lambda a: a[0], cache)
    return _fresh_state(bitmask.pack(mask), inc.score(params.reward, cache, mask), cache)


def _fresh_state(words, score, cache) -> EnvState:
    return EnvState(
        words=words,
        initial_words=words,
        score=score,
        initial_score=score,
        steps=jnp.zeros((), jnp.int32),
        episode_return=jnp.zeros((), jnp.float32),
        cache=cache,
    )


def rescore(state: EnvState, params: EnvParams) -> EnvState:
    """``state`` with its subset's score under ``params``' reward: after the calibration map
    is refitted, an episode in progress must earn its next step reward, and end, on the new
    map (its proxy cache does not depend on the map)."""
    mask = bitmask.unpack(state.words, params.n_features)
    return state.replace(score=inc.score(params.reward, state.cache, mask))


def reset(key, params: EnvParams):
    if params.pool_words is not None:
        i = jax.random.randint(key, (), 0, params.pool_words.shape[0])
        cache = jax.tree_util.tree_map(lambda a: a[i], params.pool_cache)
        state = _fresh_state(params.pool_words[i], params.pool_scores[i], cache)
    elif params.init_mode == "empty" and not params.forced:  # R(∅) from the empty cache
        mask = jnp.zeros(params.n_features, bool)
        if params.cache_kind == "factor":
            cache = inc.empty_factor_cache(params.reward, params.horizon)
        else:
            cache = inc.empty_cache(params.reward)
        state = _fresh_state(bitmask.pack(mask), inc.score(params.reward, cache, mask), cache)
    else:
        state = state_of_mask(_initial_mask(key, params), params)
    return observation(state, params), state


def _columns_of(action, params: EnvParams):
    """(m,) the columns an add action brings (−1: none; m = 1 without groups)."""
    a = jnp.clip(action, 0, params.n_choices - 1)
    return a[None] if params.groups is None else params.groups[a]


def step_env(key, state: EnvState, action, params: EnvParams):
    """One transition without auto-reset. With groups an add brings every unchosen column of
    its group, one rank-1 update each."""
    del key
    d = params.n_features
    chosen = bitmask.unpack(state.words, d)
    is_stop = action == params.n_choices
    cols = _columns_of(action, params)
    new = (cols >= 0) & ~chosen[jnp.clip(cols, 0)] & ~is_stop  # (m,)
    adds = new.any()
    new_mask = chosen.at[jnp.clip(cols, 0)].max(new)
    grow = inc.add_feature_factored if isinstance(state.cache, inc.FactorCache) else inc.add_feature
    if cols.shape[0] == 1:
        cache = grow(params.reward, state.cache, jnp.clip(cols[0], 0), active=new[0])
    else:
        cache, _ = jax.lax.scan(
            lambda c, x: (grow(params.reward, c, x[0], active=x[1]), None),
            state.cache,
            (jnp.clip(cols, 0), new),
        )
    new_score = jnp.where(adds, inc.score(params.reward, cache, new_mask), state.score)
    reward = new_score - state.score
    steps = state.steps + 1
    done = is_stop | new_mask.all() | (steps >= params.horizon)
    new_state = state.replace(
        words=bitmask.pack(new_mask),
        score=new_score,
        steps=steps,
        episode_return=state.episode_return + reward,
        cache=cache,
    )
    return new_state, reward, done


def step(key, state: EnvState, action, params: EnvParams):
    """gymnax-style step with auto-reset: (obs, state, reward, done, info)."""
    key_reset, key_step = jax.random.split(key)
    d = params.n_features
    was_chosen = bitmask.unpack(state.words, d)
    after, reward, done = step_env(key_step, state, action, params)
    added = bitmask.unpack(after.words, d) & ~was_chosen
    _, fresh = reset(key_reset, params)
    next_state = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), fresh, after)
    info = {
        "final_words": after.words,
        "final_score": after.score,
        "initial_score": after.initial_score,
        "episode_return": after.episode_return,
        "episode_length": after.steps,
        "added": jnp.where(added.any(), action, -1),  # -1: stop or no-op
        "added_features": added,  # (d,) bool, the columns this step brought in
    }
    return observation(next_state, params), next_state, reward, done, info
