"""Property tests of the bitmask environment (hypothesis)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxsel import bitmask
from jaxsel import env as E
from jaxsel.reward import reward_of_words
from jaxsel.reward.composite import evaluate_jit, reward_of_subset
from jaxsel.reward.host import Reward

from .conftest import xor_table
from .test_reward import table


@pytest.fixture(scope="module")
def params():
    X, y = xor_table(600)
    rng = np.random.default_rng(0)
    X = np.concatenate(
        [X, rng.standard_normal((600, 36)).astype(np.float32)], axis=1
    )  # d = 40: two words
    return E.EnvParams(reward=Reward(table(X, y)).params, init_p=0.2)


step_jit = jax.jit(E.step)
step_env_jit = jax.jit(E.step_env)
reset_jit = jax.jit(E.reset)
reward_of_words_jit = jax.jit(reward_of_words)


def rollout(params, seed, actions):
    """Run actions from a reset (no auto-reset); returns states, rewards, dones."""
    _, s = reset_jit(jax.random.PRNGKey(seed), params)
    states, rewards, dones = [s], [], []
    for a in actions:
        s, r, d = step_env_jit(jax.random.PRNGKey(0), s, jnp.int32(a), params)
        states.append(s)
        rewards.append(float(r))
        dones.append(bool(d))
        if d:
            break
    return states, rewards, dones


# Derandomized: the env's rank-1 scores equal the batch proxy's to float32 rounding, so a
# validation row tied within rounding could flip; fixed examples keep the test deterministic.
@settings(max_examples=15, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**16), actions=st.lists(st.integers(0, 40), min_size=1, max_size=45))
def test_step_never_removes_and_rewards_telescope(params, seed, actions):
    d = params.n_features
    states, rewards, dones = rollout(params, seed, actions)
    for before, after in zip(states, states[1:], strict=False):
        b = bitmask.unpack_np(np.asarray(before.words), d)
        a = bitmask.unpack_np(np.asarray(after.words), d)
        assert (a >= b).all()
        assert a.sum() - b.sum() <= 1
    final, first = states[-1], states[0]
    r_final = float(reward_of_words_jit(params.reward, final.words))
    r_first = float(reward_of_words_jit(params.reward, first.words))
    assert sum(rewards) == pytest.approx(r_final - r_first, abs=1e-5)
    assert float(final.episode_return) == pytest.approx(r_final - r_first, abs=1e-5)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**16))
def test_masked_action_is_a_noop(params, seed):
    d = params.n_features
    _, s = reset_jit(jax.random.PRNGKey(seed), params)
    s, _, _ = step_env_jit(jax.random.PRNGKey(0), s, jnp.int32(seed % d), params)  # now chosen
    mask = np.asarray(E.action_mask(s, params))
    assert not mask[seed % d] and mask[d]
    after, r, done = step_env_jit(jax.random.PRNGKey(0), s, jnp.int32(seed % d), params)
    np.testing.assert_array_equal(np.asarray(after.words), np.asarray(s.words))
    assert float(r) == 0.0
    assert int(after.steps) == int(s.steps) + 1


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**16))
def test_episode_ends_within_d_plus_1_steps(params, seed):
    """Even a policy that only ever repeats masked actions is stopped by the step budget."""
    d = params.n_features
    rng = np.random.default_rng(seed)
    _, s = reset_jit(jax.random.PRNGKey(seed), params)
    for t in range(d + 1):
        chosen = np.flatnonzero(bitmask.unpack_np(np.asarray(s.words), d))
        a = (
            int(rng.choice(chosen))
            if len(chosen) and rng.random() < 0.5
            else int(rng.integers(0, d))
        )
        s, _, done = step_env_jit(jax.random.PRNGKey(t), s, jnp.int32(a), params)
        if done:
            break
    assert bool(done)


def test_policy_respecting_mask_never_picks_chosen(params):
    from jaxsel.agents.ppo import masked_logits

    _, s = reset_jit(jax.random.PRNGKey(3), params)
    mask = E.action_mask(s, params)
    logits = jnp.zeros(params.n_features + 1)
    samples = jax.random.categorical(
        jax.random.PRNGKey(0), masked_logits(logits, mask), shape=(4000,)
    )
    assert np.asarray(mask)[np.asarray(samples)].all()


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**16), action=st.integers(0, 40))
def test_jit_and_eager_agree(params, seed, action):
    key = jax.random.PRNGKey(seed)
    o1, s1 = E.reset(key, params)
    o2, s2 = reset_jit(key, params)
    np.testing.assert_array_equal(np.asarray(o1), np.asarray(o2))
    out1 = E.step(key, s1, jnp.int32(action), params)
    out2 = step_jit(key, s2, jnp.int32(action), params)
    for a, b in zip(jax.tree_util.tree_leaves(out1), jax.tree_util.tree_leaves(out2), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-6)


def test_vmap_over_envs_and_auto_reset(params):
    n = 16
    obs, s = jax.vmap(E.reset, in_axes=(0, None))(
        jax.random.split(jax.random.PRNGKey(0), n), params
    )
    assert obs.shape == (n, params.n_features + 1)
    stop = jnp.full(n, params.n_features)
    obs2, s2, r, done, info = jax.jit(jax.vmap(E.step, in_axes=(0, 0, 0, None)))(
        jax.random.split(jax.random.PRNGKey(1), n), s, stop, params
    )
    assert np.asarray(done).all() and np.asarray(r).tolist() == [0.0] * n
    assert (np.asarray(s2.steps) == 0).all()  # reset after the stop
    np.testing.assert_array_equal(np.asarray(info["final_words"]), np.asarray(s.words))
    assert (np.asarray(info["added"]) == -1).all()


@pytest.mark.parametrize("mode,size", [("empty", 0), ("fixed", 5)])
def test_initial_subset_modes(params, mode, size):
    p = params.replace(init_mode=mode, init_size=size)
    _, s = E.reset(jax.random.PRNGKey(0), p)
    assert bitmask.unpack_np(np.asarray(s.words), p.n_features).sum() == size


def test_reset_pool_draws_scored_subsets_from_the_pool(params):
    pooled = E.with_initial_pool(jax.random.PRNGKey(3), params, 8)
    pool = {bytes(np.asarray(w).tobytes()) for w in np.asarray(pooled.pool_words)}
    for seed in range(6):
        _, s = jax.jit(E.reset)(jax.random.PRNGKey(seed), pooled)
        assert bytes(np.asarray(s.words).tobytes()) in pool
        direct = evaluate_jit(
            params.reward, bitmask.unpack_np(np.asarray(s.words), params.n_features)[None]
        )["reward"][0]
        np.testing.assert_allclose(float(s.score), float(direct), rtol=1e-5, atol=1e-6)


def test_batched_reward_rule_equals_one_subset_program(params):
    """reward_of_words' custom vmap rule (one batched evaluate) == the one-subset program,
    also nested as in a grid (agents × envs)."""
    d = params.n_features
    masks = jnp.asarray(np.random.default_rng(2).random((3, 5, d)) < 0.4)
    words = jax.vmap(jax.vmap(bitmask.pack))(masks)
    inner = jax.vmap(reward_of_words, in_axes=(None, 0))
    batched = jax.jit(jax.vmap(inner, in_axes=(None, 0)))(params.reward, words)
    one = jax.jit(reward_of_subset)
    single = np.array(
        [[float(one(params.reward, words[i, j])) for j in range(5)] for i in range(3)]
    )
    np.testing.assert_allclose(np.asarray(batched), single, rtol=1e-5, atol=1e-6)


def test_the_env_and_the_agents_import_without_scikit_learn():
    """The JAX side (env, reward, PPO) stands alone; only the host side fits with sklearn."""
    import subprocess
    import sys

    code = "import sys, jaxsel.env, jaxsel.agents.ppo; print(sorted(m for m in sys.modules if m.split('.')[0] == 'sklearn'))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "[]"


def test_a_bernoulli_start_holds_at_most_start_features_on_average(params):
    """d = 40 at init_p = 0.2: 8 features a start; ``start_features`` = 2 lowers it to 2, in
    the resets and the initial pool alike."""
    assert E.start_probability(0.1, 23, 8) == 0.1  # up to 80 columns, the default is untouched
    assert float(E.start_probability(0.1, 500, 8)) == pytest.approx(0.016)
    assert E.start_probability(0.3, 500, 0) == 0.3
    keys = jax.random.split(jax.random.PRNGKey(1), 400)

    def mean_size(p):
        masks = jax.vmap(E.random_start, in_axes=(0, None))(keys, p)
        return float(masks.sum(1).mean())

    assert mean_size(params) == pytest.approx(8, abs=0.6)
    lowered = params.replace(start_features=2)
    assert mean_size(lowered) == pytest.approx(2, abs=0.3)
    pool = E.with_initial_pool(keys[0], lowered, 256)
    sizes = np.asarray(bitmask.unpack(pool.pool_words, 40)).sum(1)
    assert sizes.mean() == pytest.approx(2, abs=0.4)
