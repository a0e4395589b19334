"""The judge's verdict store: a second judge on the same rows takes the first one's verdicts
instead of fitting forests, charges the polish's budget as if it had fitted them (so a search
ends where it ended), and shares nothing with a judge on other rows or another forest."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sklearn.datasets import load_wine

from jaxsel.errors import JaxselWarning
from jaxsel.reward import RewardConfig
from jaxsel.reward import verdict_store as VS
from jaxsel.reward.host import Reward
from jaxsel.search import heldout
from jaxsel.search.polish import PolishConfig, rf_polish

from .test_reward import table

RC = RewardConfig(rf_trees=30)
POLISH = PolishConfig(max_fits=6, swaps=4)


@pytest.fixture(scope="module")
def wine():
    X, y = load_wine(return_X_y=True)
    order = np.random.default_rng(0).permutation(len(y))
    return table(X[order], y[order])


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setenv(VS.ENV, str(tmp_path))
    return tmp_path


def _masks(d, n=6, seed=1):
    return np.random.default_rng(seed).random((n, d)) < 0.4


def _run(reward: Reward):
    """A polish and every kind of verdict: what a run asks of its judge."""
    masks = _masks(reward.n_features)
    first = reward.rf_metrics(masks)
    second = reward.rf_metrics(masks[:2], second_forest=True)
    screen = reward.rf_screen(masks, trees=5)
    polished, spent = rf_polish(reward, masks[0], POLISH)
    return first, second, screen, polished, spent, reward.rf_work()


def test_a_second_judge_takes_the_stored_verdicts_and_ends_the_same(wine, store):
    cold = Reward(wine, config=RC)
    before = _run(cold)
    assert cold.judge.fitted > 0
    cold.judge.save_store()
    assert len(list(store.glob("*.npz"))) == 1

    warm = Reward(wine, config=RC)
    after = _run(warm)
    assert warm.judge.fitted == 0  # every verdict from the store
    for a, b in zip(before[:3], after[:3], strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(before[3], after[3])  # the polish ends on the same subset
    assert before[4:] == after[4:]  # having spent the same budget, trees and forests


def test_a_verdict_the_store_lacks_is_fitted_and_added(wine, store, monkeypatch):
    old, new = _masks(wine.n_features, seed=2), _masks(wine.n_features, seed=3)
    cold = Reward(wine, config=RC)
    cold.rf_metrics(old)
    cold.judge.save_store()
    warm = Reward(wine, config=RC)
    got = warm.rf_metrics(np.concatenate([old, new]))
    assert warm.judge.fitted == len(np.unique(new[new.any(1)], axis=0))  # only the new ones
    warm.judge.save_store()
    again = Reward(wine, config=RC)
    again.rf_metrics(new)
    assert again.judge.fitted == 0  # the second run's verdicts were added to the store
    monkeypatch.setenv(VS.ENV, "off")
    np.testing.assert_array_equal(
        got, Reward(wine, config=RC).rf_metrics(np.concatenate([old, new]))
    )


def test_other_rows_or_another_forest_share_nothing(wine, store):
    cold = Reward(wine, config=RC)
    masks = _masks(wine.n_features)
    cold.rf_metrics(masks)
    cold.judge.save_store()
    for change in ({"seed": 1}, {"rf_trees": 31}, {"rf_max_fit_rows": 30}):
        other = dataclasses.replace(RC, **change)
        judge = Reward(wine, config=other).judge
        assert judge.store_path != cold.judge.store_path
        judge.metrics(masks)
        assert judge.fitted > 0


def test_an_unreadable_store_is_empty_and_off_means_off(wine, store, monkeypatch):
    cold = Reward(wine, config=RC)
    cold.judge.store_path.write_bytes(b"not a store")
    with pytest.warns(JaxselWarning, match="skipped damaged verdict store files"):
        assert VS.load(cold.judge.store_path) == {}
    cold.rf_metrics(_masks(wine.n_features))
    assert cold.judge.fitted > 0
    monkeypatch.setenv(VS.ENV, "0")
    off = Reward(wine, config=RC)
    assert off.judge.store_path is None
    off.judge.save_store()  # nothing to write to, nothing written
    assert list(store.glob("*.npz")) == [cold.judge.store_path]
    blocked = store / "a file"
    blocked.write_text("")
    cold.judge.store_path = blocked / "store.npz"
    cold.judge.save_store()  # an unwritable store is skipped, not an error
    assert not cold.judge.store_path.exists()


@pytest.mark.slow
def test_a_second_fit_on_the_same_rows_fits_no_forest_and_selects_the_same(
    wine, store, monkeypatch
):
    from jaxsel import PPOSelector

    from .test_selector import FAST

    X, y = wine.X, wine.y
    docs = [PPOSelector(**FAST, cache_dir=store).fit(X, y).mask_document_]
    test_fits = []
    fitted = heldout._fitted_metrics
    monkeypatch.setattr(heldout, "_fitted_metrics", lambda *a: test_fits.append(a) or fitted(*a))
    docs.append(PPOSelector(**FAST, cache_dir=store).fit(X, y).mask_document_)
    assert not test_fits  # nor the test split's forests
    assert docs[0]["provenance"]["rf_seconds"] > 0
    assert docs[1]["provenance"]["rf_seconds"] == 0  # every verdict from the first fit's store
    for key in ("mask", "reward", "metrics"):
        assert docs[0][key] == docs[1][key]


@pytest.mark.slow  # two selector fits
def test_damaged_store_files_are_skipped_once_and_rewritten(wine, tmp_path):
    """Every store file cut to 100 bytes (a full disk, a copy cut short): the next fit warns
    once, selects what it selected, and leaves readable files behind."""
    from jaxsel import PPOSelector
    from jaxsel.errors import JaxselWarning

    from .test_selector import FAST

    first = PPOSelector(**FAST, cache_dir=tmp_path).fit(wine.X, wine.y)
    files = sorted((tmp_path / "verdicts").glob("*.npz"))
    assert files
    for f in files:
        f.write_bytes(f.read_bytes()[:100])
    with pytest.warns(JaxselWarning, match="skipped damaged verdict store files") as caught:
        again = PPOSelector(**FAST, cache_dir=tmp_path).fit(wine.X, wine.y)
    assert sum(issubclass(w.category, JaxselWarning) for w in caught) == 1
    assert again.get_support().tolist() == first.get_support().tolist()
    assert all(VS.load(f) for f in files)  # rewritten whole


SHARED_FIT = """
import sys
import numpy as np
from sklearn.datasets import load_breast_cancer
from jaxsel import PPOSelector
X, y = load_breast_cancer(return_X_y=True)
sel = PPOSelector(
    teacher="rf", total_steps=1024, num_envs=16, num_steps=8, hidden=(16,), calibrate_every=2,
    selection_starts=3, verify_top=2, polish_fits=4, rf_trees=20, cache_dir=sys.argv[1],
).fit(X, y)
print("support", np.flatnonzero(sel.get_support()).tolist())
"""


@pytest.mark.slow  # two fits at once and a third, ~60 s on 2 cores; -m slow
def test_two_fits_sharing_a_cache_folder_at_once_both_finish_and_select_alike(tmp_path):
    """Two processes fill one cache folder (verdicts and compiled programs) together; both
    finish and select alike, and a third fit reads what they left without a warning."""
    import os
    import subprocess
    import sys

    shared = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "JAXSEL_"))}
    env["JAX_PLATFORMS"] = "cpu"
    cmd = [sys.executable, "-W", "error::jaxsel.errors.JaxselWarning", "-c", SHARED_FIT]
    procs = [
        subprocess.Popen([*cmd, str(shared)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env)
        for _ in range(2)
    ]  # fmt: skip
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err[-2000:]
    supports = [next(x for x in out.splitlines() if x.startswith("support")) for out, _ in outs]
    assert supports[0] == supports[1]
    assert list((shared / "verdicts").glob("*.npz")) and any((shared / "xla").iterdir())
    third = subprocess.run([*cmd, str(shared)], capture_output=True, text=True, env=env)
    assert third.returncode == 0, third.stderr[-2000:]
    assert supports[0] in third.stdout
