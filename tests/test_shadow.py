"""The shadow screen: on a wide table the columns no better than permuted copies of the
columns are left out before the search, the informative ones and the kept ones stay, and the
run says what it left out."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sklearn.datasets import make_classification

from jaxsel import PPOSelector, data
from jaxsel.errors import JaxselError
from jaxsel.reward import RewardConfig
from jaxsel.run.inputs import resolve
from jaxsel.search import shadow
from jaxsel.search.config import SelectionConfig


@pytest.fixture(scope="module")
def wide():
    """4 informative columns (the first 4) among 240, 2 classes, independent rows."""
    X, y = make_classification(
        n_samples=600, n_features=240, n_informative=4, n_redundant=0, n_repeated=0,
        shuffle=False, class_sep=2.0, random_state=0,
    )  # fmt: skip
    return data.from_arrays(X, y, block=np.arange(len(y)), split="stratified")


@pytest.fixture(scope="module")
def spec(wide):
    return PPOSelector().run_spec(wide.feature_names)


def test_a_run_screens_a_wide_table_and_records_what_it_left_out(wide, spec):
    inputs = resolve(wide, spec)  # screen "auto", 240 columns ≥ AUTO_MIN_FEATURES
    names = inputs.dataset.feature_names
    assert {"f0", "f1", "f2", "f3"} <= set(names) and len(names) <= 7, names
    assert inputs.screen["kept"] == len(names)
    assert inputs.screen["left_out"] == 240 - len(names)
    left = {x["name"] for x in inputs.dropped if "screened_out" in x}
    assert left == set(wide.feature_names) - set(names)


def test_off_or_narrow_tables_skip_it(wide, spec):
    off = resolve(wide, dataclasses.replace(spec, selection=SelectionConfig(screen="off")))
    assert off.dataset.n_features == 240 and off.screen is None
    narrow = wide.columns(wide.feature_names[:40])  # under AUTO_MIN_FEATURES
    assert not shadow.applies(spec.selection.screen, narrow.n_features, False)


def test_forced_columns_and_the_asked_number_stay():
    """On pure noise: a column the user keeps stays, and at least ``least`` do."""
    rng = np.random.default_rng(0)
    noise = data.from_arrays(
        rng.standard_normal((150, 10)), np.arange(150) % 2, block=np.arange(150)
    )
    forced = np.arange(10) == 7
    verdict = shadow.shadow_screen(noise, RewardConfig(), forced, least=5)
    assert verdict.kept[7] and verdict.kept.sum() >= 5 and verdict.votes.shape == (10,)


def test_the_screen_choice_is_checked():
    with pytest.raises(JaxselError, match="screen must be one of auto, shadow, off"):
        SelectionConfig(screen="boruta").validate()
    assert shadow.applies("shadow", 10, False) and not shadow.applies("auto", 10, False)
    assert not shadow.applies("shadow", 500, True)  # groups are selected whole
