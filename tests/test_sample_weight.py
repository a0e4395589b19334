"""Row weights (``PPOSelector.fit(sample_weight=)``): the proxy's statistics and metrics, the
judge and the test split are weighted, a weight of 0 counts as a row that is not there, and
weights of 1 change nothing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sklearn.datasets import load_wine
from sklearn.ensemble import RandomForestClassifier
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from jaxsel import PPOSelector
from jaxsel.errors import JaxselError
from jaxsel.reward import RewardConfig
from jaxsel.reward.calibration import Calibration
from jaxsel.reward.composite import RewardParams, RewardWeights, evaluate_jit
from jaxsel.reward.host import Reward
from jaxsel.reward.metrics import classification_metrics_np
from jaxsel.reward.proxy_fit import fit_proxy
from jaxsel.search.heldout import heldout_metrics

from .test_reward import table


@pytest.fixture(scope="module")
def wine():
    X, y = load_wine(return_X_y=True)
    order = np.random.default_rng(0).permutation(len(y))  # the rows come sorted by class
    return table(X[order], y[order])


def _rewards(proxy, masks):
    d = masks.shape[1]
    params = RewardParams(RewardWeights.default(), proxy, Calibration.identity(d, 8))
    return {k: np.asarray(v) for k, v in evaluate_jit(params, masks, with_soft=True).items()}


def test_a_zero_weight_proxy_row_counts_as_absent(wine):
    X, y = wine.X, wine.y
    fit, val = np.arange(0, 120), np.arange(120, len(y))
    rng = np.random.default_rng(1)
    w_fit = np.where(rng.random(len(fit)) < 0.3, 0.0, 1.0)
    w_val = np.where(rng.random(len(val)) < 0.3, 0.0, 1.0)
    cfg = RewardConfig()
    weighted = fit_proxy(X[fit], y[fit], X[val], y[val], 3, cfg, w_fit, w_val)
    kf, kv = fit[w_fit > 0], val[w_val > 0]
    dropped = fit_proxy(X[kf], y[kf], X[kv], y[kv], 3, cfg)
    masks = rng.random((32, X.shape[1])) < 0.4
    a, b = _rewards(weighted, masks), _rewards(dropped, masks)
    for key in ("reward", "metrics", "soft_accuracy", "correlation"):
        np.testing.assert_allclose(a[key], b[key], atol=2e-5, err_msg=key)
    # Unequal weights do move it: the same rows at weight 3 for class 0 score otherwise.
    heavy = fit_proxy(X[fit], y[fit], X[val], y[val], 3, cfg, 1 + 2.0 * (y[fit] == 0), None)
    assert not np.allclose(_rewards(heavy, masks)["reward"], b["reward"])


def test_equal_weights_change_nothing(wine):
    X, y = load_wine(return_X_y=True)
    assert PPOSelector().make_dataset(X, y, sample_weight=np.full(len(y), 2.5)).weight is None
    # Held as weights, weights of 1 leave the proxy unweighted (the forest would draw its
    # bootstrap otherwise, which is why equal weights are dropped above).
    ones = dataclasses.replace(wine, weight=np.ones(len(wine.y)))
    a, b = Reward(wine), Reward(ones)
    masks = np.random.default_rng(2).random((8, wine.n_features)) < 0.5
    np.testing.assert_allclose(a.proxy(masks)["reward"], b.proxy(masks)["reward"], atol=1e-6)


def test_the_judge_and_the_test_split_are_weighted(wine):
    w = np.random.default_rng(3).choice([0.2, 1.0, 4.0], len(wine.y))
    ds = dataclasses.replace(wine, weight=w)
    reward = Reward(ds, config=RewardConfig(rf_trees=20, seed=5, verdict="holdout"))
    mask = np.zeros(wine.n_features, bool)
    mask[[0, 6, 9, 12]] = True
    rf = RandomForestClassifier(n_estimators=20, random_state=5, n_jobs=-1)
    rf.fit(reward.X_rf_fit[:, mask], reward.y_rf_fit, sample_weight=reward.w_rf_fit)
    want = classification_metrics_np(
        reward.y_rf_val, rf.predict(reward.X_rf_val[:, mask]), 3, reward.w_rf_val
    )
    np.testing.assert_allclose(reward.rf_metrics(mask[None])[0], want)
    tr, te = ds.train(), ds.test()
    rf = RandomForestClassifier(n_estimators=20, random_state=5, n_jobs=-1)
    rf.fit(tr.X[:, mask], tr.y, sample_weight=tr.weight)
    test = classification_metrics_np(te.y, rf.predict(te.X[:, mask]), 3, te.weight)
    got = heldout_metrics(ds, mask, seed=5, trees=20)
    assert [got[k] for k in ("accuracy", "precision", "recall", "f1")] == pytest.approx(test)
    assert got != pytest.approx(heldout_metrics(wine, mask, seed=5, trees=20))


@pytest.mark.parametrize(
    ("weight", "message"),
    [
        (np.ones(5), "one weight per row"),
        (-np.ones(178), "finite and non-negative"),
        (np.full(178, np.nan), "finite and non-negative"),
        (np.zeros(178), "zero for every row"),
        (3.0, "one weight per row"),
    ],
)
def test_bad_weights_are_refused(weight, message):
    X, y = load_wine(return_X_y=True)
    with pytest.raises(JaxselError, match=message):
        PPOSelector().make_dataset(X, y, sample_weight=weight)


def test_weights_that_no_judge_or_class_can_take_are_refused(wine):
    no_class = dataclasses.replace(wine, weight=(wine.y != 2).astype(float))
    with pytest.raises(JaxselError, match="gives class 2 no weight on the reward's fit rows"):
        Reward(no_class)
    weighted = dataclasses.replace(wine, weight=np.ones(len(wine.y)))
    pipe = make_pipeline(StandardScaler(), LogisticRegression())
    with pytest.raises(JaxselError, match="fit takes no sample_weight"):
        Reward(weighted, config=RewardConfig(judge=pipe))
    with pytest.raises(JaxselError, match="not supported with teacher"):
        Reward(weighted, config=RewardConfig(teacher="masked_net"))
