"""A subset of exactly k features (``--k``) and the accuracy–size front over a grid of count
penalties (``--front``): the fixed-size search, the per-penalty reward, each agent's own
penalty in the env, and the run's ``front`` end to end."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsel import bitmask
from jaxsel.agents.config import Hyperparams, expand_grid, front_lambdas
from jaxsel.agents.ppo import agent_env
from jaxsel.cli.parsers import parse_grid
from jaxsel.io.export import load_mask
from jaxsel.reward.host import Reward
from jaxsel.search.fixed_size import resize, swap_climb
from jaxsel.search.polish import PolishConfig, rf_polish

from .test_reward import table


@pytest.fixture(scope="module")
def wine_reward():
    from sklearn.datasets import load_wine

    X, y = load_wine(return_X_y=True)
    return Reward(table(X, y))


def _swaps(mask):
    """Every subset one swap (drop one chosen, add one other) from ``mask``."""
    out = []
    for i in np.flatnonzero(mask):
        for j in np.flatnonzero(~mask):
            m = mask.copy()
            m[i], m[j] = False, True
            out.append(m)
    return np.array(out)


def test_resize_brings_each_subset_to_k_by_the_proxys_best_add_or_drop(wine_reward):
    rw, d = wine_reward, wine_reward.n_features
    rng = np.random.default_rng(0)
    masks = rng.random((12, d)) < rng.uniform(0.0, 0.9, (12, 1))
    out = resize(rw, masks, 5)
    assert (out.sum(1) == 5).all()
    one_short = np.zeros(d, bool)
    one_short[[0, 3, 6, 9]] = True
    adds = one_short[None] | np.eye(d, dtype=bool)[~one_short]
    best = adds[np.argmax(rw.proxy(adds)["reward"])]
    np.testing.assert_array_equal(resize(rw, one_short[None], 5)[0], best)


def test_swap_climb_keeps_the_size_and_ends_where_no_swap_gains(wine_reward):
    rw, d = wine_reward, wine_reward.n_features
    rng = np.random.default_rng(1)
    masks = resize(rw, rng.random((6, d)) < 0.3, 4)
    out = swap_climb(rw, masks)
    np.testing.assert_array_equal(out.sum(1), masks.sum(1))
    before, after = rw.proxy(masks)["reward"], rw.proxy(out)["reward"]
    assert (after >= before - 1e-7).all() and (after > before + 1e-4).any()
    for m, r in zip(out, after, strict=True):
        assert rw.proxy(_swaps(m))["reward"].max() <= r + 1e-6


def test_a_count_penalty_view_shares_the_judge_and_moves_every_reward_by_its_penalty(
    wine_reward,
):
    rw = wine_reward
    view = rw.with_count_penalty(0.05)
    assert view.judge is rw.judge and rw.with_count_penalty(rw.weights.count_penalty) is rw
    masks = np.random.default_rng(2).random((5, rw.n_features)) < 0.4
    shift = (0.05 - float(rw.weights.count_penalty)) * masks.sum(1)
    for fn in ("proxy", "rf_reward"):
        a, b = getattr(rw, fn)(masks)["reward"], getattr(view, fn)(masks)["reward"]
        np.testing.assert_allclose(a - b, shift, atol=1e-5)
    a, b = rw.rf_screen(masks, 10), view.rf_screen(masks, 10)  # one cache of screens, too
    np.testing.assert_allclose(a - b, shift, atol=1e-9)
    assert float(rw.weights.count_penalty) != 0.05  # the view left the reward as it was


def test_the_fixed_size_polish_of_every_feature_has_nothing_to_swap(wine_reward):
    full = np.ones(wine_reward.n_features, bool)
    mask, _ = rf_polish(wine_reward, full, PolishConfig(max_fits=2, fixed_size=True))
    assert mask.all()


def test_the_fixed_size_polish_judges_and_takes_swaps_only():
    from sklearn.datasets import load_wine

    X, y = load_wine(return_X_y=True)
    rw = Reward(table(X, y))  # its own judge: every subset it judges is this polish's
    start = np.zeros(rw.n_features, bool)
    start[[1, 2, 7]] = True  # three weak columns: a swap gains
    mask, fits = rf_polish(rw, start, PolishConfig(max_fits=10, fixed_size=True))
    assert mask.sum() == 3 and (mask != start).any() and fits > 0
    assert (rw.rf_scored_masks().sum(1) == 3).all()


def test_each_agent_of_a_count_grid_sees_its_own_penalty(wine_reward):
    """An agent with no penalty of its own (NaN) keeps the reward's; a grid's agents theirs,
    in the env's scores, and so in the rescore after a refit of the map."""
    from jaxsel import env as E
    from jaxsel.reward import reward_of_words

    env = E.EnvParams(reward=wine_reward.params)
    own = float(wine_reward.weights.count_penalty)
    assert float(agent_env(env, Hyperparams()).reward.weights.count_penalty) == pytest.approx(own)
    hps, _, rows = expand_grid(Hyperparams(), parse_grid(["count=0,0.03"]), [0])
    assert [r["count_penalty"] for r in rows] == [0.0, 0.03]
    words = jnp.stack([bitmask.pack(jnp.arange(wine_reward.n_features) < n) for n in (3, 3)])

    def score(hp):
        return reward_of_words(agent_env(env, hp).reward, words[0])

    got = np.asarray(jax.vmap(score)(hps))
    np.testing.assert_allclose(got[0] - got[1], 0.03 * 3, atol=1e-5)
    assert front_lambdas(own)[3] == own and front_lambdas(0.0)[0] == 0.0


@pytest.fixture(scope="module")
def front_run(tmp_path_factory):
    """One ``--front`` run (four penalties) and one ``--k 3`` run on the XOR table, with the
    training config of ``test_cli.py`` (whose compiled programs the test run's XLA cache holds)."""
    from jaxsel.cli import train as train_cli

    from .conftest import tiny_config
    from .test_cli import write_table

    d = tmp_path_factory.mktemp("front")
    data = write_table(d / "table.csv")
    cfg = tiny_config(d / "tiny.toml", 6)
    common = ["--data", data, "--target", "label", "--group", "run", "--config", cfg]
    common += ["--polish-fits", "4", "--no-progress"]
    train_cli.main([*map(str, common), "--out", str(d / "front"), "--front-lambdas",
                    "0,0.004,0.02,0.4"])  # fmt: skip
    train_cli.main([*map(str, common), "--out", str(d / "k3"), "--k", "3"])
    return d


@pytest.mark.slow  # a 4-agent and a 1-agent CLI run, ~130 s on 2 cores; -m slow
def test_a_front_run_lists_a_subset_per_penalty_and_keeps_its_own_as_selected(front_run):
    doc = load_mask(front_run / "front" / "mask.json")
    assert doc["schema_version"] == 2 and (front_run / "front" / "front.png").exists()
    front = doc["front"]
    lams = [x for p in front for x in p["count_penalty"]]
    assert sorted(lams) == lams == [0.0, 0.004, 0.02, 0.4]  # every λ once, duplicates merged
    assert len({tuple(p["selected"]) for p in front}) == len(front)
    sizes = [p["k"] for p in front]
    assert sizes == sorted(sizes, reverse=True)  # a larger penalty keeps no more features
    # The XOR pair pays (macro-F1 ~1 against ~0.5 without it) up to λ = 0.25 a feature.
    assert {"f0", "f1"} <= set(front[0]["selected"]) and front[-1]["k"] == 0
    own = [p for p in front if doc["config"]["reward"]["count_penalty"] in p["count_penalty"]]
    assert own[0]["selected"] == doc["selected"]
    for p in front:
        assert p["k"] == len(p["selected"]) and set(p["rf_test"]) == set(p["rf_validation"])
    assert {a["hyperparams"]["count_penalty"] for a in doc["agents"]} == set(lams)
    # Only the own penalty's point is polished (front_polish_fits = 0 by default).
    assert doc["config"]["selection"]["front_polish_fits"] == 0
    assert [p["polish_rf_fits"] > 0 for p in front] == [p is own[0] for p in front]


@pytest.mark.slow  # a 4-agent and a 1-agent CLI run, ~130 s on 2 cores; -m slow
def test_apply_takes_a_front_point_by_its_size(front_run, tmp_path, capsys):
    from jaxsel.cli import apply as apply_cli

    doc = load_mask(front_run / "front" / "mask.json")
    point = doc["front"][0]
    out = tmp_path / "picked.csv"
    apply_cli.main(
        ["--mask", str(front_run / "front" / "mask.json"), "--data",
         str(front_run / "table.csv"), "--out", str(out), "--k", str(point["k"])]
    )  # fmt: skip
    header = out.read_text().splitlines()[0].split(",")
    assert [c for c in header if c.startswith("f")] == point["selected"]
    with pytest.raises(SystemExit) as exc:
        apply_cli.main(
            ["--mask", str(front_run / "front" / "mask.json"), "--data",
             str(front_run / "table.csv"), "--out", str(out), "--k", "99"]
        )  # fmt: skip
    assert exc.value.code == 2
    assert "front has no point with k = 99 (its sizes: " in capsys.readouterr().err


@pytest.mark.slow  # a 4-agent and a 1-agent CLI run, ~130 s on 2 cores; -m slow
def test_k_selects_exactly_k_features(front_run):
    doc = load_mask(front_run / "k3" / "mask.json")
    assert len(doc["selected"]) == 3 and doc["config"]["selection"]["k"] == 3
    assert "front" not in doc
    assert {"f0", "f1"} <= set(doc["selected"])  # the XOR pair, which only pays together
    before = doc["reward"]["polish"]["selected_before"]
    assert len(before) == 3  # the search held the size before the polish, too


def test_a_front_polishes_the_own_penalty_first_in_full_and_the_others_on_their_budget():
    from jaxsel.search.select import polish_plan

    full = PolishConfig(max_fits=20)
    plan = polish_plan([0.016, 0.0, 0.004, 0.001], 0.004, full)
    assert [lam for lam, _ in plan] == [0.004, 0.0, 0.001, 0.016]
    assert [c.max_fits for _, c in plan] == [20, 0, 0, 0]
    plan = polish_plan([0.0, 0.002, 0.01], 0.004, full, front_polish_fits=3)
    assert plan[0] == (0.002, full)  # the own λ is not in the grid: the nearest stands for it
    assert [(lam, c.max_fits) for lam, c in plan[1:]] == [(0.0, 3), (0.01, 3)]
    fixed = polish_plan([0.0, 0.004], 0.004, PolishConfig(fixed_size=True), 2)
    assert all(c.fixed_size for _, c in fixed)


def test_the_selector_takes_k_and_a_front_and_refuses_bad_ones():
    from sklearn.utils._param_validation import InvalidParameterError

    from jaxsel import PPOSelector
    from jaxsel.errors import JaxselError

    grid = PPOSelector(front=True).run_spec().grid
    assert grid == {"count_penalty": front_lambdas(0.004)} and len(grid["count_penalty"]) == 8
    assert PPOSelector(front_lambdas=(0.01, 0)).run_spec().grid["count_penalty"] == [0.0, 0.01]
    assert PPOSelector(n_features_to_select=3).run_spec().selection.k == 3
    assert PPOSelector(front=True, front_polish_fits=5).run_spec().selection.front_polish_fits == 5
    for params, message in (
        ({"n_features_to_select": 2, "front": True}, "n_features_to_select selects one subset"),
        ({"front_lambdas": (0.01,)}, "front_lambdas needs at least two distinct values"),
    ):
        with pytest.raises(JaxselError, match=message):
            PPOSelector(**params).run_spec()
    for name, bad in (
        *(("n_features_to_select", v) for v in (0, 2.5, -1, "all")),
        ("front_polish_fits", -1),
    ):
        with pytest.raises(InvalidParameterError, match=f"'{name}' parameter of PPOSelector"):
            PPOSelector(**{name: bad}).run_spec()


def test_each_front_point_is_the_best_of_all_points_under_its_own_penalty(wine_reward):
    """Two searches that ended the wrong way round (the larger λ on the larger subset): each
    point takes the subset its λ's judge prefers among both, so sizes fall as λ grows."""
    from jaxsel.search.select import Selection, best_of_front

    d = wine_reward.n_features
    small, large = np.zeros(d, bool), np.zeros(d, bool)
    small[[6]] = True
    large[[0, 6, 9, 11, 12]] = True

    def point(lam, mask):
        return Selection(mask, 0, np.zeros(d), {}, {}, [], 0, mask, {}, count_penalty=lam)

    views = {lam: wine_reward.with_count_penalty(lam) for lam in (0.0, 0.5)}
    got = best_of_front([point(0.0, small), point(0.5, large)], views)
    assert [int(p.mask.sum()) for p in got] == [5, 1]
    assert got[1].polish["taken_from"] == 0.0
    assert got[1].rf["reward"] == pytest.approx(views[0.5].rf_reward(small[None])["reward"][0])
