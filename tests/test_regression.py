"""Regression targets: R² and the MAE skill against scikit-learn, the proxy as masked ridge
regression against a direct solve (batch and rank-1 paths), the forest regressor as judge,
the task chosen automatically, and the refusals."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.datasets import load_diabetes
from sklearn.ensemble import RandomForestRegressor
from sklearn.feature_selection import f_regression
from sklearn.metrics import mean_absolute_error, r2_score

from jaxsel import bitmask, data
from jaxsel import env as E
from jaxsel.errors import JaxselError, JaxselWarning
from jaxsel.reward.host import Reward
from jaxsel.reward.metrics import regression_metrics, regression_metrics_np
from jaxsel.search import classic

from .conftest import tiny_config


@pytest.fixture(scope="module")
def diabetes():
    """Diabetes (10 columns, shuffled: its rows are independent) with 2 noise columns."""
    X, y = load_diabetes(return_X_y=True)
    rng = np.random.default_rng(0)
    order = rng.permutation(len(y))
    X = np.concatenate([X, rng.standard_normal((len(y), 2))], axis=1)[order]
    return X, y[order]


@pytest.fixture(scope="module")
def reward(diabetes):
    X, y = diabetes
    return Reward(data.from_arrays(X, y, block_rows=10, task="regression"))


def test_regression_metrics_equal_scikit_learn():
    rng = np.random.default_rng(1)
    y, pred, w = rng.normal(size=50), rng.normal(size=50), rng.uniform(0.5, 2, 50)
    for weight in (None, w):
        r2 = r2_score(y, pred, sample_weight=weight)
        mean = np.average(y, weights=weight)
        mae = mean_absolute_error(y, pred, sample_weight=weight)
        skill = 1 - mae / np.average(np.abs(y - mean), weights=weight)
        np.testing.assert_allclose(regression_metrics_np(y, pred, weight), [r2, skill])
    # The jitted twin, with padding rows of weight 0 and a leading batch axis.
    padded_w = np.concatenate([w, np.zeros(14)])
    y_pad = np.concatenate([y, np.full(14, 99.0)])
    preds = np.stack([np.concatenate([pred, np.zeros(14)]), np.concatenate([y, np.zeros(14)])])
    got = np.asarray(
        regression_metrics(jnp.asarray(y_pad), jnp.asarray(preds), jnp.asarray(padded_w))
    )
    np.testing.assert_allclose(got[0], regression_metrics_np(y, pred, w), rtol=1e-5)
    np.testing.assert_allclose(got[1], [1.0, 1.0], atol=1e-6)


def _ridge_r2(reward, masks):
    """R² and MAE skill of the ridge solve Σ_SS⁻¹ c_S on the proxy's own held-out rows."""
    p = reward.params.proxy
    means, cov = np.asarray(p.means, np.float64), np.asarray(p.covs[0], np.float64)
    c, xbar = (means[1] - means[0]) / 2, means.mean(0)
    w = np.asarray(p.w_val, np.float64)
    real = w > 0
    z = np.asarray(p.x_val, np.float64)[real] - xbar
    t = np.asarray(p.y_val, np.float64)[real]
    out = []
    for m in masks:
        pred = z[:, m] @ np.linalg.solve(cov[np.ix_(m, m)], c[m]) if m.any() else 0 * t
        out.append(regression_metrics_np(t, pred, w[real]))
    return np.array(out)


def test_the_proxy_is_masked_ridge_regression(reward):
    """R² of the proxy's prediction equals that of the ridge solve on the same
    (rank-Gaussianized) rows, for random subsets: by the batch path, by the env's rank-1
    steps, and on a wide table by the block path."""
    from sklearn.datasets import make_regression

    assert reward.params.proxy.task == "regression" and reward.judge.task == "regression"
    rng = np.random.default_rng(2)
    masks = rng.random((24, reward.n_features)) < 0.5
    masks[0], masks[1] = True, False
    np.testing.assert_allclose(reward.proxy(masks)["metrics"], _ridge_r2(reward, masks), atol=2e-4)
    # The env's rank-1 steps: adding features one by one lands on the batch reward.
    params = E.EnvParams(reward=reward.params, init_mode="empty")
    _, state = E.reset(jax.random.PRNGKey(0), params)
    step = jax.jit(E.step_env)
    for j in (2, 8, 3):
        state, _, _ = step(jax.random.PRNGKey(0), state, jnp.asarray(j), params)
    mask = bitmask.unpack_np(np.asarray(state.words), reward.n_features)
    assert float(state.score) == pytest.approx(float(reward.proxy(mask)["reward"][0]), abs=2e-4)
    # A wide table (d > compact.MIN_D): subsets are scored by their blocks.
    X, y = make_regression(400, 90, n_informative=6, noise=5.0, random_state=0)
    wide = Reward(data.from_arrays(X, y, block_rows=10, task="regression"))
    few = np.zeros((6, 90), bool)
    for i, m in enumerate(few):
        m[rng.choice(90, 3 + i, replace=False)] = True
    np.testing.assert_allclose(wide.proxy(few)["metrics"], _ridge_r2(wide, few), atol=2e-4)


def test_the_judge_is_a_forest_regressor(reward):
    """Rows in blocks: the verdict is the out-of-fold R² of scikit-learn's
    ``cross_val_predict`` over the judge's folds, a forest of a third of the trees a fold."""
    from sklearn.model_selection import PredefinedSplit, cross_val_predict

    from jaxsel.reward.judge_rows import verdict_rows

    assert reward.judge.kind == "kfold"
    m = np.zeros(reward.n_features, bool)
    m[[2, 8]] = True
    X, y, _, _ = verdict_rows(reward)
    forest = RandomForestRegressor(34, random_state=0, n_jobs=-1)
    pred = cross_val_predict(forest, X[:, m], y, cv=PredefinedSplit(reward.judge.folds))
    assert reward.rf_metrics(m[None])[0, 0] == pytest.approx(r2_score(y, pred))
    empty = reward.rf_metrics(np.zeros((1, reward.n_features), bool))[0]
    assert empty[0] < 0.05  # the fit rows' mean: R² about 0
    assert np.asarray(reward.weights.metric_weights).tolist() == [1.0, 0.0]
    ranked = classic.ranking("skb", reward.dataset.train())
    f = f_regression(reward.dataset.train().X, reward.dataset.train().y)[0]
    assert ranked[0] == int(np.argmax(f))


@pytest.mark.slow  # a CLI run on programs of its own shape, ~20 s on 2 cores; -m slow
def test_a_float_target_is_selected_for_regression_and_said_so(diabetes, tmp_path, capsys):
    from jaxsel.cli import train as train_cli

    X, y = diabetes
    path = tmp_path / "t.csv"
    cols = [f"c{i}" for i in range(X.shape[1])]
    rows = [",".join(f"{v:.6f}" for v in x) + f",{t}" for x, t in zip(X, y, strict=True)]
    path.write_text(",".join(cols) + ",target\n" + "\n".join(rows) + "\n")
    out = tmp_path / "run"
    with pytest.warns(JaxselWarning, match="214 distinct values: selecting for regression"):
        train_cli.main(
            ["--data", str(path), "--target", "target", "--regression-metric", "mae",
             "--config", str(tiny_config(tmp_path / "tiny.toml", 2)), "--polish-fits", "2",
             "--out", str(out), "--no-progress"]
        )  # fmt: skip
    assert "test R²" in capsys.readouterr().out
    doc = json.loads((out / "mask.json").read_text())
    assert doc["dataset"]["task"] == "regression" and doc["dataset"]["classes"] == []
    assert set(doc["metrics"]["rf_test"]) == {"r2", "mae_skill", "mae", "rmse"}
    assert doc["reward"]["weights"]["metric_weights"] == [0.0, 1.0]  # the MAE skill
    assert doc["config"]["reward_rows"]["regression_metric"] == "mae"
    assert "rf_r2" in doc["agents"][0]


def test_the_selector_takes_a_continuous_target_for_regression(diabetes):
    """``PPOSelector(task="auto")``: a continuous y is a regression target (its run is the
    CLI's, above), an integer-valued one of many values too, said in a warning; a few
    classes stay classes."""
    from jaxsel.sklearn import PPOSelector

    X, y = diabetes
    sel = PPOSelector()
    ds = sel.make_dataset(X, y + 0.5)
    assert ds.task == "regression" and ds.y.dtype == np.float64 and not hasattr(sel, "classes_")
    with pytest.warns(JaxselWarning, match="task='classification' treats its values as classes"):
        assert sel.make_dataset(X, y).task == "regression"  # 214 integer values
    assert PPOSelector().make_dataset(X, (y > 140).astype(int)).task == "classification"


def test_regression_refusals(diabetes, tmp_path):
    from jaxsel.reward import RewardConfig

    X, y = diabetes
    ds = data.from_arrays(X, y, block_rows=10, task="regression")
    for cfg, message in (
        (RewardConfig(judge="sklearn.ensemble:RandomForestClassifier"), "is not a regressor"),
        (RewardConfig(teacher="masked_net"), "teacher 'masked_net' scores classes"),
        (RewardConfig(soft_map=True), "soft_map reads class probabilities"),
        (RewardConfig(components=2), "components are per class"),
    ):
        with pytest.raises(JaxselError, match=message):
            Reward(ds, config=cfg)
    with pytest.raises(JaxselError, match="regression_metric must be one of r2, mae"):
        RewardConfig(regression_metric="rmse").validate()
    path = tmp_path / "t.csv"
    path.write_text("a,b,target\n" + "".join(f"{i},{i % 3},x{i % 2}\n" for i in range(60)))
    with pytest.raises(JaxselError, match="a regression target must be numeric; 'target' holds"):
        data.load_table(path, target="target", task="regression")
    assert data.load_table(path, target="target").task == "classification"
