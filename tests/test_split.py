"""The train/test split a table gets: stratified rows, blocks or groups, chosen by the data
(``split="auto"``) or by the user, recorded in the dataset's meta, refused in one line where a
class is too small for it."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.datasets import load_wine

from jaxsel import PPOSelector, data
from jaxsel.cli import train as train_cli
from jaxsel.errors import JaxselError
from jaxsel.io.export import load_mask as data_mask
from jaxsel.reward import RewardConfig
from jaxsel.reward.rows import reward_rows

from .conftest import in_process


def _wine_csv(path, order):
    """scikit-learn's wine table as a CSV with a ``label`` column, rows in ``order``."""
    X, y = load_wine(return_X_y=True)
    names = [f"c{j}" for j in range(X.shape[1])]
    rows = [",".join([*names, "label"])]
    rows += [",".join([*(f"{v:.6g}" for v in X[i]), str(y[i])]) for i in order]
    path.write_text("\n".join(rows) + "\n")
    return path, y


@pytest.mark.parametrize("order", ["sorted", "shuffled"])
def test_a_table_without_groups_is_split_by_stratified_rows(tmp_path, order):
    """Wine sorted by class used to be refused (whole classes fell into one block); by rows,
    every class lands on both sides in proportion, and on both sides of the reward's rows."""
    n = len(load_wine().target)
    idx = np.arange(n) if order == "sorted" else np.random.default_rng(0).permutation(n)
    path, _ = _wine_csv(tmp_path / "wine.csv", idx)
    ds = data.load_table(path)
    assert ds.meta["split"] == "stratified" and ds.meta["test_size"] == 0.3
    assert len(np.unique(ds.block)) == n  # every row its own unit
    per_class = np.bincount(ds.y)
    test = np.bincount(ds.y[ds.is_test], minlength=3)
    assert np.all(np.abs(test - 0.3 * per_class) <= 2), (test, per_class)
    rows = reward_rows(ds, RewardConfig())
    train = ds.train()
    for side in (rows.fit, rows.val):
        assert set(np.unique(train.y[side])) == {0, 1, 2}


def test_split_units_keep_what_they_name():
    groups = np.repeat([5, 7, 9], 4)
    assert np.array_equal(data.split_units("stratified", 6), np.arange(6))
    assert np.array_equal(data.split_units("group", 12, groups), np.repeat([0, 1, 2], 4))
    assert np.array_equal(data.split_units("auto", 12, groups), np.repeat([0, 1, 2], 4))
    # blocks of 3 consecutive rows, never across a group
    assert np.array_equal(data.split_units("block", 8, None, 3), [0, 0, 0, 1, 1, 1, 2, 2])
    blocks = data.split_units("block", 12, groups, 3)
    assert len(np.unique(blocks)) == 6
    for b in np.unique(blocks):
        assert len(np.unique(groups[blocks == b])) == 1


@pytest.mark.parametrize(
    ("split", "groups", "message"),
    [
        ("stratified", np.zeros(6), "split 'stratified' would put rows of one group"),
        ("group", None, "split 'group' needs groups"),
        ("rows", None, "split must be one of auto, stratified, block, group"),
    ],
)
def test_split_choices_are_checked(split, groups, message):
    with pytest.raises(JaxselError, match=message):
        data.split_units(split, 6, groups)


def test_a_class_too_small_for_the_split_is_named_with_the_counts(tmp_path):
    """5 rows × 2,000 columns: the message counts each class's rows and names the fewest."""
    rng = np.random.default_rng(0)
    names = [f"c{j}" for j in range(2000)]
    lines = [",".join([*names, "label"])]
    lines += [
        ",".join([*(f"{v:.3f}" for v in rng.standard_normal(2000)), str(c)])
        for c in (0, 1, 0, 1, 0)
    ]
    path = tmp_path / "tiny.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(JaxselError) as err:
        data.load_table(path)
    assert str(err.value) == (
        "too few rows for the split: class 1 has 2 (2 classes, the fewest rows: 1: 2, 0: 3); "
        "a split "
        "with test_size 0.3 needs at least 3 rows of every class"
    )
    assert data.dataset.fewest_units(0.5) == 4  # 2 test rows, 2 training rows


def test_the_selector_chooses_the_split_as_the_cli_does():
    X, y = load_wine(return_X_y=True)
    order = np.argsort(y, kind="stable")
    X, y = X[order], y[order]
    ds = PPOSelector().make_dataset(X, y)
    assert ds.meta["split"] == "stratified" and len(np.unique(ds.block)) == len(y)
    assert PPOSelector(block_rows=10).make_dataset(X, y).meta["split"] == "block"
    groups = np.arange(len(y)) // 6
    grouped = PPOSelector().make_dataset(X, y, groups)
    assert grouped.meta["split"] == "group"
    for g in np.unique(groups):
        assert len(np.unique(grouped.is_test[groups == g])) == 1
    with pytest.raises(JaxselError, match="split 'group' needs groups"):
        PPOSelector(split="group").make_dataset(X, y)


def test_cli_split_refusals(tmp_path):
    path, _ = _wine_csv(tmp_path / "wine.csv", np.arange(178))
    cases = [
        (["--data", str(path), "--split", "group"], "--split 'group' needs --group"),
        (["--split", "stratified"], "--split stratified would put slices"),
        (["--data", str(path), "--test-size", "0.97"], "too few rows for the split"),
    ]
    for args, message in cases:
        proc = in_process(train_cli.main, [*args, "--out", str(tmp_path / "run")])
        assert proc.returncode == 2, proc.stderr
        assert message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
        assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_wine_as_a_csv_selects_with_default_options(tmp_path):
    """The README's first table: the default command on a CSV in class order (the shuffled
    order's split is tested above, without the run)."""
    path, _ = _wine_csv(tmp_path / "wine.csv", np.arange(178))
    out = tmp_path / "run"
    proc = in_process(train_cli.main, ["--data", str(path), "--out", str(out)])
    assert proc.returncode == 0, proc.stderr
    doc = data_mask(out / "mask.json")
    assert doc["config"]["dataset_meta"]["split"] == "stratified"
    assert 1 <= sum(doc["mask"]) < 13
    assert doc["metrics"]["rf_test"]["f1"] > 0.8, doc["metrics"]["rf_test"]
