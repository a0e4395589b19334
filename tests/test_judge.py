"""Any classifier as the judge (``--judge``, ``PPOSelector(estimator=)``): its verdicts are its own
fits, seeded, and a run's verification and test metrics come from it, not the forest."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.datasets import load_wine
from sklearn.linear_model import Ridge
from sklearn.tree import DecisionTreeClassifier

from jaxsel import PPOSelector
from jaxsel.reward import RewardConfig
from jaxsel.reward.host import Reward
from jaxsel.reward.metrics import classification_metrics_np
from jaxsel.search.heldout import heldout_metrics

from .test_reward import table
from .test_selector import FAST, xor_data

TREE = DecisionTreeClassifier(max_depth=3, max_features=2)  # random: the seed matters


@pytest.fixture(scope="module")
def wine():
    X, y = load_wine(return_X_y=True)
    order = np.random.default_rng(0).permutation(len(y))  # the rows come sorted by class
    return table(X[order], y[order])


def _direct(reward: Reward, mask, seed: int) -> np.ndarray:
    tree = DecisionTreeClassifier(max_depth=3, max_features=2, random_state=seed)
    tree.fit(reward.X_rf_fit[:, mask], reward.y_rf_fit)
    pred = tree.predict(reward.X_rf_val[:, mask])
    return classification_metrics_np(reward.y_rf_val, pred, reward.n_classes)


def test_verdicts_are_the_classifiers_own_fits_seeded(wine):
    reward = Reward(wine, config=RewardConfig(judge=TREE, seed=4, verdict="holdout"))
    forest = Reward(wine, config=RewardConfig(seed=4, verdict="holdout"))
    masks = np.random.default_rng(0).random((6, wine.n_features)) < 0.4
    masks[:, 0] = True
    got = reward.rf_metrics(masks)
    for m, g in zip(masks, got, strict=True):
        np.testing.assert_allclose(g, _direct(reward, m, seed=4))
    second = reward.rf_metrics(masks, second_forest=True)
    for m, g in zip(masks, second, strict=True):
        np.testing.assert_allclose(g, _direct(reward, m, seed=5))
    assert not np.allclose(got, forest.rf_metrics(masks))  # the forest would judge otherwise
    assert not np.allclose(got, second)  # a random judge's second opinion is a second fit


def test_a_screen_is_a_full_verdict_and_costs_one_fit(wine):
    reward = Reward(wine, config=RewardConfig(judge=TREE))
    masks = np.eye(wine.n_features, dtype=bool)[:4] | np.eye(wine.n_features, dtype=bool)[5]
    trees0, fits0 = reward.rf_work()
    screened = reward.judge.screen(masks, trees=10)
    trees, fits = reward.rf_work()
    assert fits - fits0 == 4 and trees - trees0 == 4 * reward.config.rf_trees
    np.testing.assert_array_equal(screened, reward.rf_metrics(masks))  # cached: no new fit
    assert reward.rf_work() == (trees, fits)


@pytest.mark.slow  # a fit of its own; test_selector's JSON round trip runs a judge by default
def test_a_run_is_verified_and_tested_by_the_judge(tmp_path):
    X, y = xor_data(400)
    sel = PPOSelector(**FAST, estimator=TREE, random_state=2).fit(X, y)
    doc = sel.mask_document_
    assert doc["config"]["reward_rows"]["judge"].startswith("sklearn.tree.")
    assert (
        "DecisionTreeClassifier(max_depth=3, max_features=2)"
        in doc["config"]["reward_rows"]["judge"]
    )
    ds = sel.make_dataset(X, y)
    want = heldout_metrics(ds, sel.get_support(), seed=2, judge=TREE)
    assert doc["metrics"]["rf_test"] == pytest.approx(want)
    forest = heldout_metrics(ds, sel.get_support(), seed=2)
    assert forest != pytest.approx(want)
    sel.to_json(tmp_path / "mask.json")  # the estimator is written by its name
    back = json.loads((tmp_path / "mask.json").read_text())
    assert (
        back["config"]["estimator"]["params"]["estimator"] == doc["config"]["reward_rows"]["judge"]
    )


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"estimator": Ridge()}, "^estimator Ridge is not a classifier"),
        ({"estimator": object()}, "^The 'estimator' parameter of PPOSelector must be"),
        ({"estimator": "sklearn.tree:DecisionTreeRegressor"}, "is not a classifier"),
        ({"estimator": "sklearn.tree"}, "^estimator must be 'rf' or module:Class"),
    ],
)
def test_what_cannot_judge_is_refused_before_a_fit(params, message):
    with pytest.raises(ValueError, match=message):
        PPOSelector(**params).run_spec()
