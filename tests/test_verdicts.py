"""A verdict from every judge row: out-of-bag on independent rows, out-of-fold by blocks
otherwise, each equal to scikit-learn's own estimate, with standard errors from the same
per-row predictions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sklearn.datasets import load_breast_cancer
from sklearn.ensemble import RandomForestClassifier
from sklearn.model_selection import PredefinedSplit, cross_val_predict
from sklearn.tree import DecisionTreeClassifier

from jaxsel import data
from jaxsel.errors import JaxselError
from jaxsel.reward import RewardConfig
from jaxsel.reward.host import Reward
from jaxsel.reward.judge_rows import verdict_rows
from jaxsel.reward.metrics import classification_metrics_np
from jaxsel.reward.verdict_noise import expected_best_null, standard_error


@pytest.fixture(scope="module")
def cancer():
    X, y = load_breast_cancer(return_X_y=True)
    order = np.random.default_rng(0).permutation(len(y))
    return X[order], y[order]


def _independent(X, y):
    return data.from_arrays(X, y, block=np.arange(len(y)), split="stratified")


def _mask(d, cols):
    m = np.zeros(d, bool)
    m[cols] = True
    return m


def test_independent_rows_get_the_forests_out_of_bag_verdict(cancer):
    reward = Reward(_independent(*cancer), config=RewardConfig(rf_trees=40, seed=3))
    assert reward.judge.kind == "oob"
    X, y, _, _ = verdict_rows(reward)
    assert len(y) == len(reward.y_rf_fit) + len(reward.y_rf_val)  # every judge row scored
    m = _mask(reward.n_features, [0, 7, 21])
    rf = RandomForestClassifier(40, random_state=3, oob_score=True, n_jobs=-1).fit(X[:, m], y)
    pred = rf.classes_[np.argmax(rf.oob_decision_function_, axis=1)]
    want = classification_metrics_np(y, pred, 2)
    np.testing.assert_allclose(reward.rf_metrics(m[None])[0], want)
    np.testing.assert_array_equal(reward.judge.prediction(m), pred)


def test_a_screen_grown_on_is_the_full_out_of_bag_verdict(cancer):
    cfg = RewardConfig(rf_trees=40, seed=3)
    screened, direct = (
        Reward(_independent(*cancer), config=cfg),
        Reward(_independent(*cancer), config=cfg),
    )
    masks = np.stack([_mask(30, [0, 7]), _mask(30, [1, 2, 20])])
    screened.rf_screen(masks, 8)
    np.testing.assert_array_equal(screened.rf_metrics(masks), direct.rf_metrics(masks))


def test_rows_in_blocks_get_out_of_fold_verdicts_by_block(cancer):
    X, y = cancer
    reward = Reward(data.from_arrays(X, y, block_rows=10), config=RewardConfig(rf_trees=30))
    judge = reward.judge
    assert judge.kind == "kfold" and judge.n_folds == 3
    Xj, yj, _, blocks = verdict_rows(reward)
    for b in np.unique(blocks):  # a block never straddles two folds
        assert len(np.unique(judge.folds[blocks == b])) == 1
    for f in range(3):  # every class on both sides of every fold
        assert set(yj[judge.folds == f]) == set(yj[judge.folds != f]) == {0, 1}
    m = _mask(reward.n_features, [3, 13, 27])
    forest = RandomForestClassifier(10, random_state=0, n_jobs=-1)  # 30 trees over 3 folds
    pred = cross_val_predict(forest, Xj[:, m], yj, cv=PredefinedSplit(judge.folds))
    np.testing.assert_allclose(
        reward.rf_metrics(m[None])[0], classification_metrics_np(yj, pred, 2)
    )


def test_any_estimator_is_judged_out_of_fold(cancer):
    tree = DecisionTreeClassifier(max_depth=3, random_state=0)
    reward = Reward(_independent(*cancer), config=RewardConfig(judge=tree))
    assert reward.judge.kind == "kfold"  # no out-of-bag estimate
    Xj, yj, _, _ = verdict_rows(reward)
    m = _mask(reward.n_features, [0, 1, 2])
    pred = cross_val_predict(tree, Xj[:, m], yj, cv=PredefinedSplit(reward.judge.folds))
    np.testing.assert_allclose(
        reward.rf_metrics(m[None])[0], classification_metrics_np(yj, pred, 2)
    )
    with pytest.raises(JaxselError, match="verdict 'oob' needs the forest"):
        Reward(_independent(*cancer), config=RewardConfig(judge=tree, verdict="oob"))


def test_standard_errors_are_the_per_row_losses_clustered_by_block(cancer):
    X, y = cancer
    reward = Reward(data.from_arrays(X, y, block_rows=10), config=RewardConfig(rf_trees=20))
    judge = reward.judge
    a, b = _mask(30, [0, 1]), _mask(30, [0, 1, 22])
    wrong_a = (judge.prediction(a) != judge.y_val).astype(float)
    wrong_b = (judge.prediction(b) != judge.y_val).astype(float)
    se = reward.rf_standard_errors(np.stack([a, b]))
    # the plain standard error of a mean when every row is its own cluster
    n = len(wrong_a)
    plain = wrong_a.std(ddof=1) / np.sqrt(n)
    assert standard_error(wrong_a, np.arange(n)) == pytest.approx(plain)
    # by blocks: the cluster-robust one, from the blocks' sums of residuals
    sums = np.array(
        [(wrong_a - wrong_a.mean())[judge.clusters == c].sum() for c in np.unique(judge.clusters)]
    )
    g = len(sums)
    assert se[0] == pytest.approx(np.sqrt(g / (g - 1) * (sums**2).sum()) / n)
    paired = reward.rf_paired_standard_errors(a, b[None])[0]
    assert paired == pytest.approx(standard_error(wrong_b - wrong_a, judge.clusters))
    assert reward.rf_paired_standard_errors(a, a[None])[0] == 0.0


def test_the_best_of_many_nulls_grows_with_their_number():
    from scipy.stats import norm

    draws = np.random.default_rng(0).standard_normal((20000, 10)).max(1).mean()
    assert expected_best_null(10) == pytest.approx(draws, abs=0.02)
    assert expected_best_null(1) == 0.0
    assert expected_best_null(2) < expected_best_null(10) < expected_best_null(100)
    assert expected_best_null(100) < norm.ppf(1 - 1 / 200) + 0.1


def test_bad_verdict_settings_are_one_line_errors(cancer):
    with pytest.raises(JaxselError, match="^verdict must be one of"):
        RewardConfig(verdict="loo").validate()
    with pytest.raises(JaxselError, match="^verdict_folds must be an integer"):
        RewardConfig(verdict_folds=1).validate()
    X, y = cancer
    order = np.argsort(y[:240], kind="stable")  # 12 blocks, 6 of each class
    few = data.from_arrays(X[:240][order], y[:240][order], block_rows=20)
    blocks = len(np.unique(verdict_rows(Reward(few, config=RewardConfig(verdict="holdout")))[3]))
    assert Reward(few, config=RewardConfig(verdict_folds=12)).judge.n_folds == blocks < 12


def test_an_add_that_a_null_would_match_is_refused():
    """A gain of 0.005 clears the fixed margin; with verdicts of standard error 0.004 it is
    less than the best of 9 null adds would gain by chance (1.49 SE), so it is refused."""
    from jaxsel.search.polish import PolishConfig, rf_polish

    from .test_reward import _TableJudge

    d = 10
    start = tuple([True] + [False] * (d - 1))
    better = tuple([True, True] + [False] * (d - 2))
    table = {start: 0.80, better: 0.805}
    quiet, noisy = _TableJudge(table), _TableJudge(table)
    noisy.rf_paired_standard_errors = lambda base, masks: np.full(len(masks), 0.004)
    cfg = PolishConfig(max_fits=20, recheck_adds=False)
    assert rf_polish(quiet, np.array(start), cfg)[0].tolist() == list(better)
    log: dict = {}
    assert rf_polish(noisy, np.array(start), cfg, log)[0].tolist() == list(start)
    assert log["null_refused"] >= 1 and log["null_margin"] >= 0.004 * expected_best_null(9)
    no_null = dataclasses.replace(cfg, null=False)
    assert rf_polish(noisy, np.array(start), no_null)[0].tolist() == list(better)


@pytest.mark.slow  # six tables' selections, ~35 s
def test_a_pure_noise_table_selects_one_column_and_says_nothing_beats_chance():
    """Ten normal columns, a random label: after a calibration's worth of judged subsets and
    the polish, the best seen rarely clears the null (a false alarm on at most 1 of 6
    tables), and where it does not the selection is one column."""
    from jaxsel.search.polish import PolishConfig, polish
    from jaxsel.search.size_curve import choose_size

    quiet = 0
    for seed in range(7, 13):
        rng = np.random.default_rng(seed)
        X, y = rng.normal(size=(400, 10)), rng.integers(0, 2, 400)
        reward = Reward(_independent(X, y), config=RewardConfig(rf_trees=50))
        reward.rf_metrics(rng.random((24, 10)) < 0.5)  # as calibration judges visited subsets
        start = reward.rf_scored_masks()[0]
        polished = polish(reward, start, PolishConfig())[0]
        mask, report = choose_size(reward, polished, tolerance=1.0, max_loss=0.01)
        if not report["beats_chance"]:
            quiet += 1
            assert mask.sum() == 1
    assert quiet >= 5
