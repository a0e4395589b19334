"""The size rule: one slack, the smaller of the paired standard errors and ``max_loss``, on a
curve of fresh verdicts (scores no search step chose on); drops held to the same null as adds;
the curve in ``mask.json``."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.datasets import load_breast_cancer

from jaxsel import data
from jaxsel.errors import JaxselError
from jaxsel.reward import RewardConfig
from jaxsel.reward.host import Reward
from jaxsel.search.config import SelectionConfig
from jaxsel.search.evidence import chosen_size
from jaxsel.search.size_curve import choose_size, head_index

# A hand-built curve by increasing size: the best fresh score at 9 columns.
FRESH = np.array([0.900, 0.950, 0.975, 0.978, 0.980, 0.982])
SIZES = [4, 5, 6, 7, 8, 9]


def test_the_slack_is_capped_by_max_loss_where_the_standard_errors_are_wide():
    wide = np.array([0.05, 0.04, 0.03, 0.03, 0.02, 0.0])  # one SE reaches size 5 (0.032 short)
    assert SIZES[chosen_size(FRESH, wide, 1.0, 1.0)[0]] == 5
    pick, slack = chosen_size(FRESH, wide, 1.0, 0.01)
    assert (SIZES[pick], slack) == (6, 0.01)  # 0.007 short; size 5's 0.032 is beyond the cap
    assert SIZES[chosen_size(FRESH, wide, 1.0, 0.0)[0]] == 9  # no loss allowed: the best


def test_the_slack_is_the_standard_error_where_it_is_narrower_than_max_loss():
    narrow = np.array([0.004, 0.004, 0.004, 0.004, 0.003, 0.0])
    pick, slack = chosen_size(FRESH, narrow, 1.0, 0.01)
    assert (SIZES[pick], slack) == (7, 0.004)  # 0.004 short; size 6's 0.007 exceeds its SE
    assert SIZES[chosen_size(FRESH, narrow, 2.0, 0.01)[0]] == 6  # two SEs: 0.007 ≤ 0.008
    assert SIZES[chosen_size(FRESH, narrow, 0.0, 0.01)[0]] == 9


def test_max_loss_is_refused_outside_zero_to_one():
    with pytest.raises(JaxselError, match="^max_loss must be a number in"):
        SelectionConfig(max_loss=1.5).validate()
    with pytest.raises(JaxselError, match="^max_loss must be a number in"):
        SelectionConfig(max_loss=-0.01).validate()


def test_a_drop_that_only_chance_would_take_is_refused():
    """A drop that gains 0.004 over the current subset is what the best of 9 null drops would
    gain by chance where verdicts err by 0.004 (1.49 SE): refused; with no noise it is taken."""
    from jaxsel.search.polish import PolishConfig, rf_polish

    from .test_reward import _TableJudge

    start = tuple([True] * 9 + [False])
    dropped = tuple([True] * 8 + [False, False])
    table = {start: 0.800, dropped: 0.804}
    quiet, noisy = _TableJudge(table), _TableJudge(table)
    noisy.rf_paired_standard_errors = lambda base, masks: np.full(len(masks), 0.004)
    cfg = PolishConfig(max_fits=20, recheck_adds=False, add_margin=1.0)  # no add can pass
    assert rf_polish(quiet, np.array(start), cfg)[0].tolist() == list(dropped)
    log: dict = {}
    assert rf_polish(noisy, np.array(start), cfg, log)[0].tolist() == list(start)
    assert log["null_refused"] >= 1


@pytest.fixture(scope="module")
def climbed():
    """A reward on breast cancer whose judge scored 24 random 6-column subsets: the best of them
    by the searched verdict is a search's pick."""
    X, y = load_breast_cancer(return_X_y=True)
    order = np.random.default_rng(0).permutation(len(y))
    ds = data.from_arrays(X[order], y[order], block=np.arange(len(y)), split="stratified")
    reward = Reward(ds, config=RewardConfig(rf_trees=30))
    rng = np.random.default_rng(1)
    masks = np.zeros((24, 30), bool)
    for m in masks:
        m[rng.choice(30, 6, replace=False)] = True
    head = head_index(reward.task)
    searched = reward.rf_metrics(masks)[:, head]
    return reward, masks, searched


def test_the_fresh_verdict_is_another_forests_out_of_bag_estimate(climbed):
    """On independent rows the fresh verdict is scikit-learn's own out-of-bag estimate of a
    forest with another seed and twice the trees, on the same judge rows: the searched
    forest's luck, which the search climbed, is drawn anew (the rows' own luck stays)."""
    from sklearn.ensemble import RandomForestClassifier

    from jaxsel.reward import fresh_judge
    from jaxsel.reward.judge_rows import verdict_rows
    from jaxsel.reward.metrics import classification_metrics_np

    reward, masks, searched = climbed
    fresh = reward.fresh_metrics(masks)
    assert (np.abs(fresh[:, head_index(reward.task)] - searched) > 1e-9).mean() > 0.5
    X, y, _, _ = verdict_rows(reward)
    m = masks[int(np.argmax(searched))]
    trees = fresh_judge.OOB_TREES_FACTOR * reward.config.rf_trees
    seed = reward.config.seed + fresh_judge.SEED_OFFSET
    rf = RandomForestClassifier(trees, random_state=seed, oob_score=True).fit(X[:, m], y)
    pred = rf.classes_[np.argmax(rf.oob_decision_function_, axis=1)]
    np.testing.assert_allclose(
        reward.fresh_metrics(m[None])[0], classification_metrics_np(y, pred, 2)
    )


def test_fresh_folds_are_whole_blocks_drawn_apart_from_the_searched_ones():
    X, y = load_breast_cancer(return_X_y=True)
    order = np.random.default_rng(0).permutation(len(y))
    reward = Reward(
        data.from_arrays(X[order], y[order], block_rows=10), config=RewardConfig(rf_trees=30)
    )
    from jaxsel.reward import fresh_judge
    from jaxsel.reward.judge_rows import verdict_rows

    fresh = fresh_judge.fresh_judge(reward)
    assert fresh.kind == "kfold" and fresh.n_folds == fresh_judge.FOLDS
    blocks = verdict_rows(reward)[3]
    for b in np.unique(blocks):
        assert len(np.unique(fresh.folds[blocks == b])) == 1
    searched = reward.judge.folds
    together = {(a, b) for a, b in zip(searched, fresh.folds, strict=True)}
    assert len(together) > fresh.n_folds  # not the searched folds renamed


def test_the_chosen_size_lies_on_a_curve_that_reaches_past_its_best(climbed):
    reward, masks, searched = climbed
    start = masks[int(np.argmax(searched))]
    mask, report = choose_size(reward, start, tolerance=1.0, max_loss=0.01)
    curve = report["curve"]
    ks = [p["k"] for p in curve]
    assert ks == sorted(ks) and len(set(ks)) == len(ks)
    best = [p for p in curve if p["best"]]
    chosen = [p for p in curve if p["chosen"]]
    assert len(best) == len(chosen) == 1
    assert chosen[0]["k"] == report["chosen_size"] == int(mask.sum())
    assert best[0]["fresh"] == max(p["fresh"] for p in curve)
    assert best[0]["fresh"] - chosen[0]["fresh"] <= report["slack"] + 1e-12 <= 0.01 + 1e-12
    past = [p for p in curve if p["k"] > best[0]["k"]]
    assert len(past) >= 2 or max(ks) == 30  # the curve went on past the best
    for p in curve:  # every smaller size falls short by more than its slack
        if p["k"] < chosen[0]["k"]:
            assert best[0]["fresh"] - p["fresh"] > min(p["standard_error"], 0.01)
