"""Selection stability (``--stability B``): block bootstrap resamples that keep the reward's
split clean, Nogueira's index, and the section a run writes."""

from __future__ import annotations

import numpy as np
import pytest

from jaxsel import PPOSelector
from jaxsel.data import block_split
from jaxsel.errors import JaxselError
from jaxsel.io.export import validate_document
from jaxsel.run import stability as run_stability
from jaxsel.run.stability import stability_section
from jaxsel.stability import nogueira, resample_blocks

from .test_reward import table
from .test_selector import FAST, xor_data


def test_nogueira_index_on_known_cases_and_by_its_definition():
    two = lambda a, b: np.array([[i in a for i in range(4)], [i in b for i in range(4)]])  # noqa: E731
    assert nogueira(two({0, 1}, {0, 1}))["index"] == pytest.approx(1.0)
    assert nogueira(two({0, 1}, {0, 2}))["index"] == pytest.approx(0.0)
    assert nogueira(two({0, 1}, {2, 3}))["index"] == pytest.approx(-1.0)
    masks = np.random.default_rng(0).random((12, 30)) < 0.3
    M, d = masks.shape
    s2 = masks.var(0, ddof=1)  # the unbiased per-feature variance of the selection indicator
    k_bar = masks.sum(1).mean()
    want = 1 - s2.mean() / (k_bar / d * (1 - k_bar / d))
    est = nogueira(masks)
    assert est["index"] == pytest.approx(want)
    assert est["variance"] > 0 and est["ci"][0] < est["index"] < est["ci"][1]
    same = nogueira(np.repeat(masks[:1], 5, axis=0))
    assert same["index"] == pytest.approx(1.0) and same["variance"] == pytest.approx(0.0)
    assert np.isnan(nogueira(np.zeros((3, 4), bool))["index"])
    with pytest.raises(JaxselError, match="at least 2 selections"):
        nogueira(masks[:1])


def test_a_resample_draws_whole_training_blocks_and_keeps_the_test_split():
    X, y = xor_data(400)
    ds = table(X, y)
    a, b = resample_blocks(ds, 0), resample_blocks(ds, 0)
    np.testing.assert_array_equal(a.X, b.X)  # deterministic in its seed
    assert not np.array_equal(a.X, resample_blocks(ds, 1).X)
    np.testing.assert_array_equal(a.test().X, ds.test().X)
    train, whole = a.train(), ds.train()
    assert len(np.unique(train.block)) < len(np.unique(whole.block))  # some drawn twice
    for blk in np.unique(train.block):
        rows = whole.X[whole.block == blk]
        copies = train.X[train.block == blk]
        assert len(copies) % len(rows) == 0  # whole copies of the block, never a part
        np.testing.assert_array_equal(np.unique(copies, axis=0), np.unique(rows, axis=0))
    # Copies share their id, so the reward's inner split keeps a block on one side.
    inner = block_split(train.y, train.block, 0.3, 0)
    for blk in np.unique(train.block):
        assert len(set(inner[train.block == blk].tolist())) == 1


def test_the_section_repeats_the_run_on_each_resample(monkeypatch):
    X, y = xor_data(400)
    ds = table(X, y)
    seen = []

    def fake_selection(dataset, spec):
        seen.append((dataset, spec))
        first = int(dataset.train().block[0]) % 3  # a selection that depends on the resample
        return [ds.feature_names[first], ds.feature_names[5]]

    monkeypatch.setattr(run_stability, "select_subset", fake_selection)
    spec = PPOSelector(**FAST, stability=4).run_spec()
    section = stability_section(ds, spec)
    assert len(seen) == 4 and all(s.selection.stability == 0 for _, s in seen)  # no nesting
    firsts = [int(d.train().block[0]) % 3 for d, _ in seen]
    assert len({d.train().X.tobytes() for d, _ in seen}) == 4
    assert section["sizes"] == [2] * 4 and section["resamples"] == 4
    assert section["frequency"][ds.feature_names[5]] == 1.0
    for j in range(3):
        assert section["frequency"][ds.feature_names[j]] == firsts.count(j) / 4
    masks = np.array([[n in s for n in ds.feature_names] for s in section["selected"]])
    assert section["index"] == pytest.approx(nogueira(masks)["index"])


def test_stability_settings_are_refused_below_two():
    for bad in (1, -2, 2.5, True):
        with pytest.raises(ValueError, match="'stability' parameter of PPOSelector must be"):
            PPOSelector(stability=bad).run_spec()


@pytest.mark.slow  # three fits, ~3 min on 2 cores; -m slow
def test_a_fit_with_stability_writes_a_valid_section(tmp_path):
    X, y = xor_data(400)
    sel = PPOSelector(**FAST, stability=2).fit(X, y)
    st = sel.stability_
    assert st["resamples"] == 2 and len(st["selected"]) == 2
    assert list(st["frequency"]) == sel.mask_document_["feature_names"]
    validate_document(sel.mask_document_, "test")
    sel.to_json(tmp_path / "mask.json")
    back = PPOSelector.from_json(tmp_path / "mask.json")
    assert back.stability == 2 and back.stability_ == st
