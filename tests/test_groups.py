"""Feature groups (``--groups``, ``PPOSelector(feature_groups=)``): the env adds whole groups,
the host searches flip them, the count penalty counts them, and bad groups are refused."""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsel import bitmask
from jaxsel import env as E
from jaxsel import groups as G
from jaxsel.errors import JaxselError
from jaxsel.reward import RewardConfig
from jaxsel.reward.composite import evaluate_jit
from jaxsel.reward.host import Reward
from jaxsel.search.candidates import hill_climb
from jaxsel.search.config import SelectionConfig
from jaxsel.search.fixed_size import swap_climb
from jaxsel.search.group_space import GroupSpace
from jaxsel.search.polish import PolishConfig, rf_polish

from .conftest import tiny_config
from .test_reward import table

NAMES = [f"f{i}" for i in range(16)]
# The judge's forests fitted beside the polish warn once a tree (scikit-learn issue #32631).
pytestmark = pytest.mark.filterwarnings("ignore:`sklearn.utils.parallel.delayed` should be used")


@pytest.fixture(scope="module")
def wine_blocks():
    """Wine (13 columns) with a block of 3 pure-noise columns (13–15): grouped as 'noise',
    and the first three columns as 'head'."""
    from sklearn.datasets import load_wine

    X, y = load_wine(return_X_y=True)
    noise = np.random.default_rng(0).standard_normal((len(X), 3))
    ds = table(np.concatenate([X, noise], axis=1), y)
    groups = G.from_named({"noise": ["f13", "f14", "f15"], "head": ["f0", "f1", "f2"]}, NAMES)
    return ds, groups


def test_groups_partition_the_columns_and_map_masks_both_ways(wine_blocks):
    _, groups = wine_blocks
    assert groups.n_groups == 16 - 4  # two groups of 3, ten columns alone
    assert groups.names[:2] == ("head", "f3") and groups.names[-1] == "noise"
    assert sorted(j for cols in groups.members for j in cols) == list(range(16))
    g = np.zeros(groups.n_groups, bool)
    g[[0, 11]] = True
    cols = groups.expand(g)
    assert np.flatnonzero(cols).tolist() == [0, 1, 2, 13, 14, 15]
    assert (groups.project(cols) == g).all() and groups.whole(cols)
    part = cols.copy()
    part[14] = False
    assert not groups.whole(part) and not groups.project(part)[11]
    w = groups.count_weights("groups")
    assert w[[0, 1, 2]] == pytest.approx([1 / 3] * 3) and w[5] == 1
    assert groups.count_weights("features") is None
    assert groups.section(NAMES, cols, "groups") == {
        "count_by": "groups",
        "groups": [
            {"name": "head", "features": ["f0", "f1", "f2"]},
            {"name": "noise", "features": ["f13", "f14", "f15"]},
        ],
        "selected": ["head", "noise"],
    }


@pytest.fixture(scope="module")
def grouped_env(wine_blocks):
    ds, groups = wine_blocks
    reward = Reward(ds)
    params = E.EnvParams(reward=reward.params, groups=jnp.asarray(groups.padded()))
    return reward, groups, params


def test_a_group_action_adds_every_column_and_scores_as_the_batch_proxy(grouped_env):
    reward, groups, params = grouped_env
    assert params.n_actions == groups.n_groups + 1 and params.horizon == groups.n_groups + 1
    _, state = E.reset(jax.random.PRNGKey(0), params.replace(init_mode="empty"))
    key = jax.random.PRNGKey(1)
    step = jax.jit(E.step)
    for action, expect in ((11, [13, 14, 15]), (4, [6]), (0, [0, 1, 2])):
        before = np.asarray(bitmask.unpack(state.words, 16))
        _, state, r, done, info = step(key, state, jnp.asarray(action), params)
        mask = np.asarray(bitmask.unpack(state.words, 16))
        assert np.flatnonzero(mask & ~before).tolist() == expect
        assert np.flatnonzero(np.asarray(info["added_features"])).tolist() == expect
        batch = np.asarray(
            evaluate_jit(reward.params, jnp.asarray(np.stack([before, mask])))["reward"]
        )
        assert float(r) == pytest.approx(batch[1] - batch[0], abs=2e-4)
        assert float(state.score) == pytest.approx(batch[1], abs=2e-4)
        assert not done
    valid = np.asarray(E.action_mask(state, params))
    assert valid.shape == (groups.n_groups + 1,)
    assert not valid[[0, 4, 11]].any() and valid[[1, 2, 3, 5, groups.n_groups]].all()
    # A masked group is a no-op; the last action stops.
    _, same, r, done, _ = step(key, state, jnp.asarray(11), params)
    assert (np.asarray(same.words) == np.asarray(state.words)).all() and float(r) == 0
    assert not done
    _, _, _, done, _ = step(key, state, jnp.asarray(groups.n_groups), params)
    assert bool(done)


def test_random_starts_hold_whole_groups(grouped_env):
    reward, groups, params = grouped_env
    dense = params.replace(init_p=0.5)
    keys = jax.random.split(jax.random.PRNGKey(3), 32)
    words = jax.jit(jax.vmap(E.reset, in_axes=(0, None)))(keys, dense)[1].words
    starts = bitmask.unpack_np(np.asarray(words), 16)
    assert groups.whole(starts).all()
    assert starts[:, 13].any() and not starts[:, 13].all()  # the noise group drawn, sometimes
    full = np.ones(16, bool)
    cap = jax.jit(jax.vmap(E._cap_groups, in_axes=(0, None, None, None)), static_argnums=3)
    for capped in np.asarray(cap(keys[:8], jnp.asarray(full), params, 7)):
        assert groups.whole(capped) and 5 <= capped.sum() <= 7  # a group of 3 may not fit


def test_the_host_searches_flip_whole_groups(wine_blocks):
    ds, groups = wine_blocks
    reward = Reward(ds)
    space = GroupSpace(reward, groups)
    full = np.ones((1, groups.n_groups), bool)
    flips = full ^ np.eye(groups.n_groups, dtype=bool)
    assert space.neighbour_rewards(full)[0] == pytest.approx(
        reward.proxy(groups.expand(flips))["reward"], abs=1e-6
    )
    climbed = hill_climb(space, full)
    assert climbed.shape == full.shape
    assert not climbed[0, -1]  # the noise block goes, as one group
    feature_level = hill_climb(reward, groups.expand(full))
    assert not groups.whole(feature_level)[0]  # the control: column flips split a group
    swapped = swap_climb(space, climbed)
    assert swapped.sum() == climbed.sum()
    polished, _ = rf_polish(space, climbed[0], PolishConfig(max_fits=3))
    assert polished.shape == (groups.n_groups,)
    assert groups.whole(groups.expand(polished))
    judged = space.rf_scored_masks()
    assert len(judged) and judged.shape[1] == groups.n_groups


@pytest.mark.slow  # the group polish's forests and programs, ~9 s; -m slow
def test_a_group_polish_judges_every_move_before_taking_one(wine_blocks):
    """With a handful of moves (groups) each round judges all of them and takes the best; the
    default takes a judged move that gains at once (the others may stay unjudged)."""
    ds, groups = wine_blocks
    start = np.ones(groups.n_groups, bool)
    flips = start[None] ^ np.eye(groups.n_groups, dtype=bool)
    for every in (True, False):
        space = GroupSpace(Reward(ds, config=RewardConfig(rf_trees=20)), groups)
        best = flips[2]  # one move judged before the polish, as calibration may have
        space.rf_reward(best[None])
        first = float(space.rf_reward(start[None])["reward"][0])
        # no null: this is about which moves are judged, not whether chance could match them
        cfg = PolishConfig(max_fits=40, judge_every_move=every, recheck_adds=False, null=False)
        end, _ = rf_polish(space, start, cfg)
        judged = [space.rf_cached(m) for m in flips]
        if every:
            assert all(judged)
            r = space.rf_reward(flips)["reward"]
            assert float(space.rf_reward(end[None])["reward"][0]) >= max(r.max(), first) - 1e-12
        else:
            assert float(space.rf_reward(best[None])["reward"][0]) > first  # it gains, so:
            assert not all(judged)  # taken before the rest were judged


def test_the_count_penalty_counts_a_group_once(wine_blocks):
    ds, groups = wine_blocks
    by_features = Reward(ds)
    by_groups = Reward(ds, count_weights=groups.count_weights("groups"))
    mask = groups.expand(np.eye(groups.n_groups, dtype=bool)[[0, 5]].any(0))[None]  # 4 columns
    lam = float(by_features.weights.count_penalty)
    for how in ("proxy", "rf_reward"):
        a, b = getattr(by_features, how)(mask), getattr(by_groups, how)(mask)
        assert b["reward"][0] - a["reward"][0] == pytest.approx(lam * (4 - 2), abs=1e-5)
        assert a["n_features"][0] == b["n_features"][0] == 4


def test_bad_groups_are_refused():
    names = ["a", "b", "c", "d"]
    for groups, message in (
        ({"x": ["a", "b"], "y": ["b", "c"]}, "'b' is in 'x' and 'y'"),
        ({"x": ["a", "a"]}, "'a' is twice"),
        ({"x": ["a", "zz"]}, "'zz' is not a feature column"),
        ({"x": []}, "non-empty list"),
    ):
        with pytest.raises(JaxselError, match=message):
            G.from_named(groups, names)
    with pytest.raises(JaxselError, match="needs columns named '<signal>_"):
        G.load_groups("prefix", names, signals=None)
    with pytest.raises(JaxselError, match="neither 'prefix' nor a JSON file"):
        G.load_groups("nowhere.json", names)
    assert G.by_prefix(["gyro_a_mean", "gyro_mean", "a_mean"], ["gyro", "gyro_a", "a"]) == {
        "gyro": ["gyro_mean"],
        "gyro_a": ["gyro_a_mean"],
        "a": ["a_mean"],
    }
    with pytest.raises(JaxselError, match="keeps part of feature group 'x'"):
        G.check_forced(G.from_named({"x": ["a", "b"]}, names), [True, False, False, False])


def test_run_refusals_and_a_constant_column_left_out_of_its_group():
    from jaxsel.run.inputs import feature_groups
    from jaxsel.sklearn import PPOSelector

    rng = np.random.default_rng(0)
    X = rng.standard_normal((200, 4))
    X[:, 3] = 1.0  # constant: screened out, not "missing" from its group
    ds = table(X, np.arange(200) % 2)
    spec = SelectionConfig(groups={"g": ["f2", "f3"]})
    screened = table(X[:, :3], np.arange(200) % 2)
    got = feature_groups(ds, screened, spec, np.zeros(3, bool))
    assert got.names == ("f0", "f1", "g") and got.members[-1] == (2,)
    everything = dataclasses.replace(spec, groups={"g": ["f0", "f1", "f2"]})
    with pytest.raises(JaxselError, match="fewer than 2 groups"):
        feature_groups(ds, screened, everything, np.zeros(3, bool))
    with pytest.raises(JaxselError, match="count_by must be one of groups, features"):
        dataclasses.replace(spec, count_by="columns").validate()
    sel = PPOSelector(feature_groups=[[0, 1], ["x3"]])
    assert sel.run_spec(["x0", "x1", "x2", "x3"]).selection.groups == {
        "group_1": ["x0", "x1"],
        "group_2": ["x3"],
    }
    with pytest.raises(JaxselError, match="index 7 is out of range for 4 columns"):
        PPOSelector(feature_groups=[[7]]).run_spec(["x0", "x1", "x2", "x3"])
    with pytest.raises(JaxselError, match="must be a list of columns"):
        PPOSelector(feature_groups={"g": "x0"}).run_spec()


@pytest.mark.slow  # a CLI run on programs of its own shape, ~25 s on 2 cores; -m slow
def test_a_grouped_run_selects_whole_groups_and_says_which(tmp_path, capsys):
    """The CLI on a table with a groups file: mask.json's selection is a union of whole
    groups and its ``groups`` section names them; ``PPOSelector`` reads them back."""
    from sklearn.datasets import load_wine

    from jaxsel.cli import train as train_cli
    from jaxsel.sklearn import PPOSelector

    X, y = load_wine(return_X_y=True)  # sorted by class: shuffled, so blocks mix the classes
    rng = np.random.default_rng(0)
    order = rng.permutation(len(y))
    X = np.concatenate([X, rng.standard_normal((len(X), 3))], axis=1)[order]
    y = y[order]
    path = tmp_path / "t.csv"
    cols = [f"c{i}" for i in range(16)]
    rows = [
        ",".join(f"{v:.5f}" for v in x) + f",{t},{i // 6}"
        for i, (x, t) in enumerate(zip(X, y, strict=True))
    ]
    path.write_text(",".join(cols) + ",label,run\n" + "\n".join(rows) + "\n")
    groups = {"noise": ["c13", "c14", "c15"], "head": ["c0", "c1", "c2"]}
    (tmp_path / "g.json").write_text(json.dumps(groups))
    out = tmp_path / "run"
    train_cli.main(
        ["--data", str(path), "--group", "run", "--groups", str(tmp_path / "g.json"), "--count-by", "features",
         "--config", str(tiny_config(tmp_path / "tiny.toml", 2)), "--polish-fits", "3",
         "--out", str(out), "--no-progress"]
    )  # fmt: skip
    assert "groups selected:" in capsys.readouterr().out
    doc = json.loads((out / "mask.json").read_text())
    fg = G.from_named(groups, cols)
    assert fg.whole(np.asarray(doc["mask"]))
    assert doc["groups"]["count_by"] == "features"
    assert (
        doc["groups"]["selected"]
        == fg.section(cols, np.asarray(doc["mask"]), "features")["selected"]
    )
    assert doc["config"]["selection"]["groups"] == groups
    for agent in doc["agents"]:
        assert fg.whole(np.isin(cols, agent["selected"]))
    sel = PPOSelector.from_json(out / "mask.json")
    assert sel.feature_groups == groups and sel.count_by == "features"
    assert sel.selected_groups_ == doc["groups"]["selected"]
