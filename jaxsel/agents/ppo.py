"""Hand-written PPO in the PureJaxRL shape, over the vmapped bitmask environment.

``make_train(config)`` returns pure functions: ``init(key, hp, env_params, num_updates)`` and
``run_chunk(state, hp, env_params)`` (``updates_per_chunk`` updates as one ``lax.scan``). Both
vmap over a leading agent axis (seeds × hyperparameters); the host loop calls ``run_chunk``
between RF calibrations, which swap a new reward map into ``env_params``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxsel import bitmask
from jaxsel import env as E
from jaxsel.agents.config import Hyperparams, TrainConfig
from jaxsel.initializers import orthogonal
from jaxsel.reward import compact, reward_of_words

NEG = -1e9

jax.tree_util.register_dataclass(
    Hyperparams, data_fields=[f.name for f in dataclasses.fields(Hyperparams)], meta_fields=[]
)


class ActorCritic(nn.Module):
    n_actions: int
    hidden: tuple = (64, 64)

    @nn.compact
    def __call__(self, obs):
        x = obs
        for h in self.hidden:
            x = nn.tanh(nn.Dense(h, kernel_init=orthogonal(2.0**0.5))(x))
        logits = nn.Dense(self.n_actions, kernel_init=orthogonal(0.01))(x)
        v = obs
        for h in self.hidden:
            v = nn.tanh(nn.Dense(h, kernel_init=orthogonal(2.0**0.5))(v))
        value = nn.Dense(1, kernel_init=orthogonal(1.0))(v)
        return logits, value[..., 0]


def masked_logits(logits, mask):
    return jnp.where(mask, logits, NEG)


def log_softmax_masked(logits, mask):
    return jax.nn.log_softmax(masked_logits(logits, mask), axis=-1)


class RunnerState(struct.PyTreeNode):
    params: dict
    opt_state: optax.OptState
    env_state: E.EnvState
    obs: jnp.ndarray
    key: jnp.ndarray
    update: jnp.ndarray  # () int32, updates done
    num_updates: jnp.ndarray  # () int32, updates of the whole run (the schedules' horizon)
    feature_reward_sum: jnp.ndarray  # (d,) sum of step rewards when the feature was added
    feature_count: jnp.ndarray  # (d,)
    prev_final: jnp.ndarray  # (E, W) last finished subset per env (for Jaccard)
    has_prev: jnp.ndarray  # (E,) bool
    best_score: jnp.ndarray  # ()
    best_words: jnp.ndarray  # (W,)


class Transition(NamedTuple):
    obs: jnp.ndarray
    action: jnp.ndarray
    mask: jnp.ndarray
    logp: jnp.ndarray
    value: jnp.ndarray
    reward: jnp.ndarray
    done: jnp.ndarray


def _optimizer(config: TrainConfig, hp: Hyperparams, num_updates):
    minibatch_steps = config.update_epochs * config.num_minibatches
    total = num_updates * minibatch_steps

    def schedule(count):
        if not config.anneal_lr:
            return hp.lr
        return hp.lr * (1.0 - jnp.minimum(count, total) / total)

    return optax.chain(optax.clip_by_global_norm(hp.max_grad_norm), optax.adam(schedule, eps=1e-5))


def _jaccard(a_words, b_words):
    inter = jax.lax.population_count(a_words & b_words).sum(-1)
    union = jax.lax.population_count(a_words | b_words).sum(-1)
    return jnp.where(union > 0, inter / jnp.maximum(union, 1), 1.0)


def gae(rewards, values, dones, last_value, gamma, lam):
    """Generalized advantage estimates of a (T, E) rollout by a reverse scan: δ_t = r_t +
    γ V_{t+1} (1 − done_t) − V_t, A_t = δ_t + γλ (1 − done_t) A_{t+1}, V_T = ``last_value``."""

    def step(carry, t):
        adv, next_value = carry
        reward, value, done = t
        nonterminal = 1.0 - done
        delta = reward + gamma * next_value * nonterminal - value
        adv = delta + gamma * lam * nonterminal * adv
        return (adv, value), adv

    init = (jnp.zeros_like(last_value), last_value)
    _, adv = jax.lax.scan(step, init, (rewards, values, dones.astype(values.dtype)), reverse=True)
    return adv


def ppo_loss(logits, value, t: Transition, adv, targets, clip, hp: Hyperparams):
    """The clipped-surrogate PPO loss of one minibatch (advantages normalized within it), with
    the clipped value loss and the masked policy's entropy bonus. Returns (total, (value loss,
    policy loss, entropy, approximate KL, clip fraction))."""
    logp_all = log_softmax_masked(logits, t.mask)
    logp = jnp.take_along_axis(logp_all, t.action[:, None], axis=1)[:, 0]
    v_clipped = t.value + jnp.clip(value - t.value, -clip, clip)
    v_loss = 0.5 * jnp.maximum((value - targets) ** 2, (v_clipped - targets) ** 2).mean()
    a_norm = (adv - adv.mean()) / (adv.std() + 1e-8)
    ratio = jnp.exp(logp - t.logp)
    pg = -jnp.minimum(ratio * a_norm, jnp.clip(ratio, 1 - clip, 1 + clip) * a_norm).mean()
    probs = jnp.exp(logp_all)
    entropy = -(jnp.where(t.mask, probs * logp_all, 0.0)).sum(-1).mean()
    total = pg + hp.vf_coef * v_loss - hp.ent_coef * entropy
    approx_kl = ((ratio - 1) - (logp - t.logp)).mean()
    clip_frac = (jnp.abs(ratio - 1) > clip).mean()
    return total, (v_loss, pg, entropy, approx_kl, clip_frac)


def _collect(rs: RunnerState, net, env_params: E.EnvParams, num_steps: int):
    """``num_steps`` steps of every env under the current policy (one ``lax.scan``), with the
    per-feature step-reward sums and the best finished subset kept up to date. Returns the
    state, the transitions and per-step episode facts, both (T, E, ...)."""
    num_envs = rs.obs.shape[0]

    def env_step(rs, _):
        key, k_act, k_step = jax.random.split(rs.key, 3)
        mask = jax.vmap(E.action_mask, in_axes=(0, None))(rs.env_state, env_params)
        logits, value = net.apply(rs.params, rs.obs)
        logp_all = log_softmax_masked(logits, mask)
        action = jax.random.categorical(k_act, masked_logits(logits, mask))
        logp = jnp.take_along_axis(logp_all, action[:, None], axis=1)[:, 0]
        obs, env_state, reward, done, info = jax.vmap(E.step, in_axes=(0, 0, 0, None))(
            jax.random.split(k_step, num_envs), rs.env_state, action, env_params
        )
        onehot = info["added_features"].astype(jnp.float32)  # (E, d), a group's columns each
        score = jnp.where(done, info["final_score"], -jnp.inf)
        best_i = jnp.argmax(score)
        better = score[best_i] > rs.best_score
        ep = {
            "done": done,
            "episode_return": info["episode_return"],
            "n_features": jax.lax.population_count(info["final_words"]).sum(-1),
            "jaccard": _jaccard(rs.prev_final, info["final_words"]),
            "jaccard_valid": done & rs.has_prev,
            "final_words": info["final_words"],
            "final_score": info["final_score"],
        }
        tr = Transition(rs.obs, action, mask, logp, value, reward, done)
        rs = rs.replace(
            env_state=env_state,
            obs=obs,
            key=key,
            feature_reward_sum=rs.feature_reward_sum + (onehot * reward[:, None]).sum(0),
            feature_count=rs.feature_count + onehot.sum(0),
            prev_final=jnp.where(done[:, None], info["final_words"], rs.prev_final),
            has_prev=rs.has_prev | done,
            best_score=jnp.where(better, score[best_i], rs.best_score),
            best_words=jnp.where(better, info["final_words"][best_i], rs.best_words),
        )
        return rs, (tr, ep)

    rs, (traj, ep) = jax.lax.scan(env_step, rs, None, num_steps)
    return rs, traj, ep


def _learn(config: TrainConfig, net, tx, hp: Hyperparams, params, opt_state, key, batch, clip):
    """``update_epochs`` passes over the rollout ``batch`` = (transitions, advantages,
    targets), each in ``num_minibatches`` shuffled minibatches. Returns the new params and
    optimizer state and the per-minibatch loss parts."""

    def loss_fn(params, minibatch):
        t, adv, targets = minibatch
        logits, value = net.apply(params, t.obs)
        return ppo_loss(logits, value, t, adv, targets, clip, hp)

    def minibatch_step(carry, minibatch):
        params, opt_state = carry
        (_, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, minibatch)
        updates, opt_state = tx.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), aux

    def epoch(carry, _):
        params, opt_state, key = carry
        key, k_perm = jax.random.split(key)
        n = config.num_steps * config.num_envs
        flat = jax.tree_util.tree_map(lambda x: x.reshape(n, *x.shape[2:]), batch)
        perm = jax.random.permutation(k_perm, n)
        mbs = jax.tree_util.tree_map(
            lambda x: x[perm].reshape(config.num_minibatches, -1, *x.shape[1:]), flat
        )
        (params, opt_state), aux = jax.lax.scan(minibatch_step, (params, opt_state), mbs)
        return (params, opt_state, key), aux

    (params, opt_state, _), aux = jax.lax.scan(
        epoch, (params, opt_state, key), None, config.update_epochs
    )
    return params, opt_state, aux


def _update_metrics(traj: Transition, ep: dict, aux) -> dict:
    """One update's figures: episode means over the episodes that ended in it, loss parts."""
    v_loss, pg, entropy, kl, cf = (x.mean() for x in aux)
    n_done = jnp.maximum(ep["done"].sum(), 1)
    n_jac = ep["jaccard_valid"].sum()
    return {
        "episodes": ep["done"].sum(),
        "episode_return": (ep["episode_return"] * ep["done"]).sum() / n_done,
        "final_score": (ep["final_score"] * ep["done"]).sum() / n_done,
        "n_features": (ep["n_features"] * ep["done"]).sum() / n_done,
        "jaccard": jnp.where(
            n_jac > 0,
            (ep["jaccard"] * ep["jaccard_valid"]).sum() / jnp.maximum(n_jac, 1),
            jnp.nan,
        ),
        "value_loss": v_loss,
        "policy_loss": pg,
        "entropy": entropy,
        "approx_kl": kl,
        "clip_frac": cf,
        "step_reward": traj.reward.mean(),
    }


def agent_env(env_params: E.EnvParams, hp: Hyperparams) -> E.EnvParams:
    """The env as one agent of a grid sees it: its own initial-subset probability and, where
    it has one (a front over λ), its own count penalty."""
    w = env_params.reward.weights
    lam = jnp.where(jnp.isnan(hp.count_penalty), w.count_penalty, hp.count_penalty)
    reward = env_params.reward.replace(weights=w.replace(count_penalty=lam))
    return env_params.replace(init_p=hp.init_p, reward=reward)


def make_train(config: TrainConfig):
    """``(init, run_chunk)`` for a static config: pure functions of (state or key,
    hyperparameters, env params), to be vmapped over agents and jitted. The run's length is
    a value (``init``'s ``num_updates``, carried by the state), not a constant of the program:
    runs that differ only in ``total_steps`` share it."""
    config.validate()

    def setup(env_params, hp):
        p = agent_env(env_params, hp)
        return p, ActorCritic(p.n_actions, tuple(config.hidden))

    def init(key, hp: Hyperparams, env_params: E.EnvParams, num_updates) -> RunnerState:
        env_params, net = setup(env_params, hp)
        d = env_params.n_features
        k_net, k_env, k_run = jax.random.split(key, 3)
        params = net.init(k_net, jnp.zeros(d + 1))
        obs, env_state = jax.vmap(E.reset, in_axes=(0, None))(
            jax.random.split(k_env, config.num_envs), env_params
        )
        w = bitmask.n_words(d)
        return RunnerState(
            params=params,
            opt_state=_optimizer(config, hp, num_updates).init(params),
            env_state=env_state,
            obs=obs,
            key=k_run,
            update=jnp.zeros((), jnp.int32),
            num_updates=jnp.asarray(num_updates, jnp.int32),
            feature_reward_sum=jnp.zeros(d, jnp.float32),
            feature_count=jnp.zeros(d, jnp.float32),
            prev_final=jnp.zeros((config.num_envs, w), jnp.uint32),
            has_prev=jnp.zeros(config.num_envs, bool),
            best_score=jnp.asarray(-jnp.inf, jnp.float32),
            best_words=jnp.zeros(w, jnp.uint32),
        )

    def update_step(rs: RunnerState, hp: Hyperparams, env_params: E.EnvParams):
        """Collect a rollout, then learn from it: one PPO update."""
        env_params, net = setup(env_params, hp)
        if config.reset_pool and env_params.init_mode != "empty":  # empty resets cost nothing
            key, k_pool = jax.random.split(rs.key)
            rs = rs.replace(key=key)
            env_params = E.with_initial_pool(k_pool, env_params, max(config.num_envs, 64))
        rs, traj, ep = _collect(rs, net, env_params, config.num_steps)
        _, last_value = net.apply(rs.params, rs.obs)
        adv = gae(traj.reward, traj.value, traj.done, last_value, hp.gamma, hp.gae_lambda)
        progress = rs.update.astype(jnp.float32) / rs.num_updates
        clip = hp.clip_eps * (1.0 - (1.0 - hp.clip_final_frac) * progress)
        key, k_epochs = jax.random.split(rs.key)
        tx = _optimizer(config, hp, rs.num_updates)
        batch = (traj, adv, adv + traj.value)
        params, opt_state, aux = _learn(
            config, net, tx, hp, rs.params, rs.opt_state, k_epochs, batch, clip
        )
        rs = rs.replace(params=params, opt_state=opt_state, key=key, update=rs.update + 1)
        visited = {"done": ep["done"], "words": ep["final_words"]}
        return rs, (_update_metrics(traj, ep, aux), visited)

    def run_chunk(rs: RunnerState, hp: Hyperparams, env_params: E.EnvParams):
        """``updates_per_chunk`` updates; returns state, per-update metrics and visited subsets."""
        return jax.lax.scan(
            lambda s, _: update_step(s, hp, env_params), rs, None, config.updates_per_chunk
        )

    return init, run_chunk


def rescore(rs: RunnerState, hp: Hyperparams, env_params: E.EnvParams) -> RunnerState:
    """The episodes in progress and the best subset so far scored under ``env_params``'
    reward (with the agent's own count penalty, ``agent_env``). After the calibration map is refitted, an episode's next step reward and the best
    subset's comparisons must be the new map's, not a mix of two maps (the proxy caches do not
    depend on the map). The best subset is scored afresh, O(d³): once per refit, not per
    chunk."""
    env_params = agent_env(env_params, hp)
    d = env_params.n_features
    if compact.block_size(d):  # wide data: one Cholesky, not the batch proxy's sweep
        mask = bitmask.unpack(rs.best_words, d)[None]
        rescored = compact.evaluate(env_params.reward, mask, K=d)["reward"][0]
    else:
        rescored = reward_of_words(env_params.reward, rs.best_words)
    return rs.replace(
        env_state=jax.vmap(E.rescore, in_axes=(0, None))(rs.env_state, env_params),
        best_score=jnp.where(jnp.isfinite(rs.best_score), rescored, -jnp.inf),
    )


@functools.lru_cache(maxsize=8)
def policy_logits(hidden: tuple):
    """The trained network's action logits, ``apply(params, obs, n_actions)``: what the
    searches over the policy's rollouts are handed. One function per network shape, so that
    their compiled programs are reused."""

    def apply(params, obs, n_actions: int):
        return ActorCritic(n_actions, tuple(hidden)).apply(params, obs)[0]

    return apply


def greedy_rollout(policy, params, env_params: E.EnvParams, start_words):
    """Deterministic (argmax) episode of ``policy`` (``policy_logits``) from ``start_words``;
    returns final words and the per-step (action, reward) trace. Pure; vmap over starts."""
    d = env_params.n_features
    state = E.state_of_mask(bitmask.unpack(start_words, d), env_params)

    def body(carry, _):
        state, done = carry
        obs = E.observation(state, env_params)
        logits = policy(params, obs, env_params.n_actions)
        action = jnp.argmax(masked_logits(logits, E.action_mask(state, env_params)))
        nxt, reward, d_now = E.step_env(jax.random.PRNGKey(0), state, action, env_params)
        nxt = jax.tree_util.tree_map(lambda a, b: jnp.where(done, b, a), nxt, state)
        reward = jnp.where(done, 0.0, reward)
        return (nxt, done | d_now), (jnp.where(done, -1, action), reward)

    (final, _), trace = jax.lax.scan(body, (state, jnp.zeros((), bool)), None, env_params.horizon)
    return final.words, final.score, trace
