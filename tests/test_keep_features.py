"""Forced features (``--keep-features``, ``PPOSelector(keep_features=)``): in every start of
the env, never an action, and never dropped by the host's searches."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from jaxsel import bitmask
from jaxsel import env as E
from jaxsel.errors import JaxselError
from jaxsel.reward.host import Reward
from jaxsel.search.candidates import hill_climb
from jaxsel.search.fixed_size import resize, swap_climb
from jaxsel.search.polish import PolishConfig, rf_polish

from .test_reward import table


@pytest.fixture(scope="module")
def wine_noise():
    """Wine with a pure-noise column appended (the last): a search drops it unless forced."""
    from sklearn.datasets import load_wine

    X, y = load_wine(return_X_y=True)
    noise = np.random.default_rng(0).standard_normal((len(X), 1))
    ds = table(np.concatenate([X, noise], axis=1), y)
    forced = np.zeros(ds.n_features, bool)
    forced[-1] = True
    return Reward(ds), Reward(ds, forced=forced)


def test_every_start_holds_the_forced_features_and_never_offers_them(wine_noise):
    free, _ = wine_noise
    params = E.EnvParams(reward=free.params, forced=(0, 5))
    keys = jax.random.split(jax.random.PRNGKey(0), 16)
    reset = jax.jit(E.reset)  # one program per params' static fields, not op-by-op dispatch
    for key in keys:
        _, state = reset(key, params)
        mask = np.asarray(bitmask.unpack(state.words, free.n_features))
        assert mask[[0, 5]].all()
        assert not np.asarray(E.action_mask(state, params))[[0, 5]].any()
    empty = dataclasses.replace(params, init_mode="empty", max_steps=4)
    _, state = reset(keys[0], empty)
    assert np.flatnonzero(np.asarray(bitmask.unpack(state.words, free.n_features))).tolist() == [
        0,
        5,
    ]
    pool = E.with_initial_pool(keys[1], params, 8)
    assert np.asarray(bitmask.unpack(pool.pool_words, free.n_features))[:, [0, 5]].all()
    # Unforced, Bernoulli(0.1) starts hold both in about 1 of 100 resets.
    unforced = [reset(k, params.replace(forced=()))[1].words for k in keys]
    held = [np.asarray(bitmask.unpack(w, free.n_features))[[0, 5]].all() for w in unforced]
    assert not all(held)


def test_the_host_searches_never_drop_a_forced_feature(wine_noise):
    free, forced = wine_noise
    d, noise = free.n_features, free.n_features - 1
    full = np.ones((1, d), bool)
    assert not hill_climb(free, full)[0, noise]  # the control: an unforced search drops it
    assert hill_climb(forced, full)[0, noise]
    some = np.zeros((1, d), bool)
    some[0, [0, 6, 9, noise]] = True
    assert not swap_climb(free, some)[0, noise]
    assert swap_climb(forced, some)[0, noise]
    assert resize(forced, full, 2)[0, noise] and resize(forced, full, 2).sum() == 2
    assert np.isneginf(forced.neighbour_rewards(some)[0, noise])
    mask, _ = rf_polish(forced, some[0], PolishConfig(max_fits=4))
    assert mask[noise]


def test_bad_forced_features_are_refused_before_a_run():
    from jaxsel.run.inputs import check_kept, forced_mask
    from jaxsel.sklearn import PPOSelector

    names = ["a", "b", "c"]
    for kept, dropped, message in (
        (["a", "a"], None, "keep_features repeats 'a'"),
        (["z"], None, "keep_features: 'z' is not a feature column"),
        (["c"], [{"name": "c", "constant_on": "the training rows"}], "'c' is constant on"),
    ):
        with pytest.raises(JaxselError, match=message):
            check_kept(kept, [n for n in names if not dropped or n != "c"], dropped)
    ds = table(np.random.default_rng(0).standard_normal((200, 3)), np.arange(200) % 2)
    for kept, k, message in (
        (("f0", "f1", "f2"), None, "nothing to select"),
        (("f0", "f1"), 1, "k 1 is fewer than the 2 features"),
    ):
        with pytest.raises(JaxselError, match=message):
            forced_mask(ds, kept, k)
    assert forced_mask(ds, ("f2",), 1).tolist() == [False, False, True]
    sel = PPOSelector(keep_features=[2, "x0"])
    assert sel.run_spec(["x0", "x1", "x2"]).selection.keep_features == ("x2", "x0")
    with pytest.raises(JaxselError, match="keep_features index 5 is out of range for 3"):
        PPOSelector(keep_features=[5]).run_spec(["x0", "x1", "x2"])
    with pytest.raises(JaxselError, match="column names or indices, got 1.5"):
        PPOSelector(keep_features=[1.5]).run_spec()
