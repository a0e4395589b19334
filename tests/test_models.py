"""Sequences, the CNN-LSTM, the classic selectors, salt-and-pepper and `jaxsel.classify`."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from sklearn.ensemble import RandomForestClassifier
from sklearn.feature_selection import SelectKBest, f_classif

from jaxsel import data
from jaxsel.cli import baselines, classify
from jaxsel.errors import JaxselError
from jaxsel.io.export import load_mask, save_mask
from jaxsel.models import sequences
from jaxsel.models.cnn_lstm import ClassifierConfig, fit_classifier, fscore_report
from jaxsel.reward.host import Reward
from jaxsel.search import classic as B

TINY = ClassifierConfig(
    seq_len=4,
    conv_features=4,
    lstm_hidden=8,
    dense=8,
    batch_size=32,
    lr=1e-2,
    max_epochs=10,
    patience=4,
    train_stride=1,
)


def temporal_dataset(n_runs=8, per_run=240, seed=0):
    """Three classes told apart by the temporal pattern of feature 0 (its sign alternates
    for class 1, drifts up for class 2), plus two noise columns; classes in runs of 40 rows."""
    rng = np.random.default_rng(seed)
    X, y, run = [], [], []
    for r in range(n_runs):
        labels = np.repeat(rng.permutation(np.tile([0, 1, 2], per_run // 120)), 40)
        t = np.arange(per_run)
        base = np.where(labels == 1, (-1.0) ** t, 0.0) + np.where(labels == 2, (t % 40) / 20, 0)
        X.append(np.stack([base, rng.standard_normal(per_run), rng.standard_normal(per_run)], 1))
        X[-1][:, 0] += 0.3 * rng.standard_normal(per_run)
        y.append(labels)
        run.append(np.full(per_run, r))
    X, y, run = np.concatenate(X), np.concatenate(y), np.concatenate(run)
    block = run * 100 + np.arange(len(y)) % per_run // 40
    ds = data.from_arrays(X, y, block=block, class_names=("Safe", "Potential Hazard", "Hazard"))
    return dataclasses.replace(ds, run=run.astype(np.int64))


@pytest.fixture(scope="module")
def temporal():
    return temporal_dataset()


def test_windows_stay_inside_one_block_and_one_side(temporal):
    tr, te = sequences.split_windows(temporal, 5)
    for idx, side in ((tr, False), (te, True)):
        assert (np.diff(idx, axis=1) == 1).all()  # consecutive rows
        assert (temporal.block[idx] == temporal.block[idx[:, :1]]).all()
        assert (temporal.is_test[idx] == side).all()
    assert len(tr) + len(te) == sum(
        max(0, (temporal.block == b).sum() - 4) for b in np.unique(temporal.block)
    )


def test_too_long_sequences_are_refused(temporal):
    with pytest.raises(JaxselError, match="longer than any run"):
        sequences.check_length(temporal, 241)
    with pytest.raises(JaxselError, match="longer than any split block"):
        sequences.check_length(temporal, 41)


@pytest.mark.slow  # two CNN-LSTM fits, ~12 s; -m slow
def test_cnn_lstm_learns_a_temporal_pattern_and_is_deterministic(temporal):
    a = fit_classifier(temporal, ["f0", "f1"], TINY)
    ra = a.evaluate(temporal)
    again = fit_classifier(temporal, ["f0", "f1"], dataclasses.replace(TINY, max_epochs=3))
    assert again.history == a.history[:3]  # same seed: the same first three epochs
    assert again.evaluate(temporal) == again.evaluate(temporal)  # no randomness at prediction
    assert ra["macro_f"] > 0.8  # chance is 1/3
    assert set(ra["per_label_f"]) == {"Safe", "Potential Hazard", "Hazard"}
    assert np.asarray(ra["confusion"]).sum() == ra["n"]
    noise_only = fit_classifier(
        temporal, ["f1", "f2"], dataclasses.replace(TINY, max_epochs=3)
    ).evaluate(temporal)
    assert noise_only["macro_f"] < ra["macro_f"] - 0.3


def test_fscore_is_the_papers_2tp_over_2tp_fp_fn():
    y = np.array([0, 0, 1, 1, 2, 2, 2])
    p = np.array([0, 1, 1, 1, 2, 0, 2])
    rep = fscore_report(y, p, ("a", "b", "c"))
    per = []
    for c in range(3):
        tp = ((p == c) & (y == c)).sum()
        fp = ((p == c) & (y != c)).sum()
        fn = ((p != c) & (y == c)).sum()
        per.append(2 * tp / (2 * tp + fp + fn))
    assert rep["macro_f"] == pytest.approx(np.mean(per))
    assert rep["confusion"][2] == [1, 0, 2]


def test_saved_classifier_loads_back_and_predicts_the_same(temporal, tmp_path):
    """``save`` keeps everything a prediction needs (weights, normalization, config, names):
    the loaded classifier gives the same report as the fitted one."""
    from jaxsel.models.cnn_lstm import FittedClassifier

    fitted = fit_classifier(temporal, ["f1", "f0"], dataclasses.replace(TINY, max_epochs=1))
    fitted.save(tmp_path / "ckpt")
    back = FittedClassifier.load(tmp_path / "ckpt")
    assert back.feature_names == ("f1", "f0") and back.config == fitted.config
    np.testing.assert_array_equal(back.mean, fitted.mean)
    assert back.evaluate(temporal) == fitted.evaluate(temporal)
    with pytest.raises(JaxselError, match="no saved classifier"):
        FittedClassifier.load(tmp_path)


# --------------------------------------------------------------------------- selectors


@pytest.fixture(scope="module")
def informative():
    rng = np.random.default_rng(0)
    n = 600
    y = rng.integers(0, 3, n)
    X = rng.standard_normal((n, 6))
    X[:, 1] += 1.5 * y
    X[:, 4] += 1.4 * y  # as relevant as f1, but with its own noise
    X[:, 5] = X[:, 1] + 0.05 * rng.standard_normal(n)  # redundant with f1
    return data.from_arrays(X, y, block_rows=20)


@pytest.fixture(scope="module")
def informative_reward(informative):
    return Reward(informative)


def test_skb_and_rffi_equal_scikit_learn(informative):
    train = informative.train()
    want = SelectKBest(f_classif, k=2).fit(train.X, train.y).get_support()
    assert (B.top_k(B.ranking("skb", train), 2, 6) == want).all()
    imp = RandomForestClassifier(100, random_state=0, n_jobs=-1).fit(train.X, train.y)
    assert list(B.ranking("rffi", train)[:3]) == list(np.argsort(-imp.feature_importances_)[:3])


def test_mrmr_skips_the_redundant_copy(informative):
    order = B.ranking("mrmr", informative.train())
    assert set(order[:2].tolist()) in ({1, 4}, {5, 4})


def test_sfs_path_is_scikit_learns_forward_selection_at_each_size(informative):
    """One forward pass gives the subset scikit-learn's SequentialFeatureSelector picks at a
    size along it (the benchmark's front of SFS)."""
    train = informative.train()
    order = B.sfs_order(train, 2)
    np.testing.assert_array_equal(B.top_k(order, 2, 6), B.sfs_mask(train, 2))


def test_greedy_forward_climbs_the_judged_reward(informative_reward):
    mask, best = B.greedy_forward(informative_reward)
    assert mask[1] or mask[5]
    assert best == pytest.approx(float(informative_reward.rf_reward(mask[None])["reward"][0]))
    adds = np.array([mask | (np.arange(6) == j) for j in np.flatnonzero(~mask)])
    assert (informative_reward.rf_reward(adds)["reward"] <= best).all()  # it stopped at a top


# SFS fits a forest per candidate column and size (~10 s on 2 cores): with -m slow.
@pytest.mark.parametrize(
    "method", [pytest.param(m, marks=pytest.mark.slow) if m == "sfs" else m for m in B.METHODS]
)
def test_every_selector_finds_the_informative_features(method, informative, informative_reward):
    mask = B.selector_mask(method, informative, informative_reward, k=2)
    assert mask.sum() == 2 and (mask[1] or mask[5])
    own = B.selector_mask(method, informative, informative_reward)
    assert own[1] or own[5]
    if method in ("skb", "rfe", "rffi", "mrmr"):  # its own size: the judge's best prefix
        order = B.ranking(method, informative.train())
        prefixes = np.stack([B.top_k(order, k, 6) for k in range(1, 7)])
        best = prefixes[np.argmax(informative_reward.rf_reward(prefixes)["reward"])]
        np.testing.assert_array_equal(own, best)


def test_selector_mask_json_is_valid_and_refuses_bad_k(informative, informative_reward, tmp_path):
    mask = B.selector_mask("skb", informative, informative_reward, k=2)
    doc = B.mask_doc("skb", informative, informative_reward, mask, 2, 0, 0.1)
    save_mask(tmp_path / "m.json", doc)
    assert load_mask(tmp_path / "m.json")["selected"] == [
        n for n, m in zip(informative.feature_names, mask, strict=True) if m
    ]
    with pytest.raises(JaxselError, match="k must lie in 1..6"):
        B.selector_mask("skb", informative, informative_reward, k=7)
    with pytest.raises(JaxselError, match="unknown selector"):
        B.selector_mask("lasso", informative, informative_reward, k=2)


# --------------------------------------------------------------------------- salt and pepper


def test_salt_and_pepper_sets_the_fraction_to_the_extremes():
    sig = np.random.default_rng(0).standard_normal((20_000, 2))
    out = data.salt_and_pepper(sig, 0.1, np.random.default_rng(1))
    changed = out != sig
    assert changed.mean() == pytest.approx(0.1, abs=0.01)
    for c in range(2):
        hit = out[changed[:, c], c]
        assert set(np.unique(hit)) <= {sig[:, c].max(), sig[:, c].min()}
        assert (hit == sig[:, c].max()).mean() == pytest.approx(0.5, abs=0.05)


def test_test_time_noise_leaves_the_training_rows_alone(small_sim):
    log = data.signal_log_from_simulation(small_sim)
    clean = data.dataset_from_signals(log, seed=0)
    noisy = data.dataset_from_signals(log, seed=0, test_salt_pepper=0.06)
    np.testing.assert_array_equal(clean.is_test, noisy.is_test)
    np.testing.assert_array_equal(clean.X[~clean.is_test], noisy.X[~noisy.is_test])
    assert not np.allclose(clean.X[clean.is_test], noisy.X[noisy.is_test])
    with pytest.raises(JaxselError, match="salt-and-pepper fraction"):
        data.dataset_from_signals(log, test_salt_pepper=1.5)


# --------------------------------------------------------------------------- CLI


def _write_table(path, ds, drop=()):
    cols = [n for n in ds.feature_names if n not in drop]
    idx = [ds.feature_names.index(n) for n in cols]
    rows = ["run,label," + ",".join(cols)]
    for r, lab, x in zip(ds.block, ds.y, ds.X[:, idx], strict=True):
        rows.append(f"{r},{lab}," + ",".join(f"{v:.6f}" for v in x))
    path.write_text("\n".join(rows) + "\n")


def test_classify_cli_reports_and_refuses(temporal, tmp_path, capsys):
    table = tmp_path / "t.csv"
    _write_table(table, temporal)
    src = ["--data", str(table), "--target", "label", "--group", "run"]
    baselines.main(["--method", "skb", "--k", "1", "--out", str(tmp_path / "m.json"), *src])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        classify.main(["--mask", str(tmp_path / "m.json"), "--seq-len", "500", *src])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: sequence length 500 is longer than any run") and "\n" not in err
    other = tmp_path / "o.csv"
    _write_table(other, temporal, drop=("f2",))
    with pytest.raises(SystemExit) as exc:
        classify.main(["--mask", str(tmp_path / "m.json"), "--data", str(other), "--group", "run"])
    assert exc.value.code == 2
    assert "mask features do not match the data: the data lack f2" in capsys.readouterr().err
    out = tmp_path / "r.json"
    classify.main(
        [
            "--mask",
            str(tmp_path / "m.json"),
            "--seq-len",
            "4",
            "--epochs",
            "2",
            "--json",
            str(out),
            *src,
        ]
    )
    rep = json.loads(out.read_text())
    assert rep["selected"] == ["f0"]
    run = rep["runs"][0]
    cm = np.array(run["confusion"])  # the F-score is the confusion matrix's 2TP/(2TP+FP+FN)
    tp, fp, fn = np.diag(cm), cm.sum(0) - np.diag(cm), cm.sum(1) - np.diag(cm)
    assert run["macro_f"] == pytest.approx(np.mean(2 * tp / np.maximum(2 * tp + fp + fn, 1)))
    assert rep["macro_f_mean"] == pytest.approx(run["macro_f"])
    assert set(rep["runs"][0]) >= {"macro_f", "per_label_f", "accuracy", "confusion"}
