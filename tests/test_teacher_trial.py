"""``teacher="auto"``: the masked network is kept where its climb's best beats the proxy's by
the judge (a three-column parity among noise), dropped where it does not, and the verdict is
in ``mask.json``'s provenance."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from sklearn.datasets import make_classification

from jaxsel import data
from jaxsel.cli import train as train_cli
from jaxsel.reward.config import RewardConfig
from jaxsel.reward.host import Reward
from jaxsel.search.teacher_trial import MARGIN, teacher_climb, teacher_trial

from .conftest import in_process, tiny_config
from .test_cli import write_table


def parity_with_noise(n: int, noise_columns: int = 17, seed: int = 0):
    """bench_quality's parity design: the class is the parity of the signs of columns 0–2."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2, (n, 3))
    X = np.concatenate(
        [
            (2 * bits - 1) + 0.35 * rng.standard_normal((n, 3)),
            rng.standard_normal((n, noise_columns)),
        ],
        axis=1,
    )
    return X.astype(np.float32), bits.sum(1) % 2


def test_a_teacher_that_loses_the_trial_is_dropped_and_the_map_follows_the_judge():
    # One training step: the network has learnt nothing, and its climb ends where chance takes it.
    X, y = make_classification(400, 6, n_informative=3, n_redundant=0, random_state=0)
    rw = Reward(
        data.from_arrays(X.astype(np.float32), y, seed=0),
        config=RewardConfig(teacher="auto", teacher_steps=1, rf_trees=20),
    )
    # Before its trial the network is on trial only: the map follows the judge.
    assert rw.teacher is None and rw.target == "rf" and rw.teacher_mode == "auto"
    assert rw.masked_network() is not None and rw.teacher_seconds > 0
    got = teacher_trial(rw, seed=0)
    assert got["chosen"] == "rf"
    assert got["rf_reward_teacher_best"] <= got["rf_reward_proxy_best"] + MARGIN
    assert rw.teacher is None and rw.target == "rf" and not rw.teacher_cache
    assert rw.rf_work()[1] >= 2  # both sides' best were judged …
    assert not rw.judge.cache  # … and no later search starts from those verdicts


def test_the_crossed_verdict_is_a_forest_fitted_on_the_held_out_rows_and_scored_on_the_fit_rows():
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.metrics import accuracy_score, f1_score, precision_score, recall_score

    X, y = make_classification(300, 6, n_informative=3, n_redundant=0, random_state=1)
    rw = Reward(data.from_arrays(X.astype(np.float32), y, seed=0), config=RewardConfig(rf_trees=20))
    m = np.array([1, 1, 0, 1, 0, 0], bool)
    got = rw.rf_reward_crossed(m[None])
    rf = RandomForestClassifier(n_estimators=20, random_state=rw.config.seed)
    pred = rf.fit(rw.X_rf_val[:, m], rw.y_rf_val).predict(rw.X_fit[:, m])
    yt = rw.y_fit
    metrics = np.array(
        [
            accuracy_score(yt, pred),
            precision_score(yt, pred, average="macro", zero_division=0),
            recall_score(yt, pred, average="macro", zero_division=0),
            f1_score(yt, pred, average="macro", zero_division=0),
        ]
    )
    np.testing.assert_allclose(got["reward"], rw.compose_metrics(metrics[None], m[None])["reward"])
    assert not rw.judge.cache and rw.rf_work()[1] == 1  # counted as judge work, not cached
    usual = rw.rf_reward(m[None])["reward"]
    assert not np.isclose(got["reward"], usual).all()  # other rows than the judge's own


def test_the_teacher_climb_moves_each_subset_to_a_local_best_of_the_network():
    X, y = make_classification(400, 6, n_informative=3, n_redundant=0, random_state=0)
    rw = Reward(
        data.from_arrays(X.astype(np.float32), y, seed=0),
        config=RewardConfig(teacher="masked_net", teacher_steps=200, rf_trees=20),
    )
    starts = np.eye(6, dtype=bool)[:3]
    climbed = teacher_climb(rw, starts, max_rounds=20)
    before = rw.teacher_reward(starts)["reward"]
    after = rw.teacher_reward(climbed)["reward"]
    assert (after >= before).all() and (after > before).any()
    for m, r in zip(climbed, after, strict=True):  # no single flip gains any more
        flips = np.repeat(m[None], 6, 0) ^ np.eye(6, dtype=bool)
        assert rw.teacher_reward(flips)["reward"].max() <= r + 1e-7


@pytest.mark.slow  # a CLI run with the network trained, ~9 s; -m slow
@pytest.mark.xdist_group("tiny_xor")  # the CLI tests' table and config: their programs
def test_a_run_with_teacher_auto_records_the_trial_in_its_provenance(tmp_path):
    table = write_table(tmp_path / "table.csv")
    cfg = tiny_config(tmp_path / "tiny.toml", 2)
    text = cfg.read_text().replace('teacher = "rf"', 'teacher = "auto"\nteacher_steps = 1')
    cfg.write_text(text)
    out = tmp_path / "run"
    res = in_process(
        train_cli.main,
        ["--no-progress", "--data", str(table), "--target", "label", "--group", "run",
         "--config", str(cfg), "--polish-fits", "8", "--out", str(out)],
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    doc = json.loads((out / "mask.json").read_text())
    teacher = doc["provenance"]["teacher"]
    assert teacher["training_seconds"] > 0 and teacher["trial"]["chosen"] == "rf"
    assert doc["config"]["reward_rows"]["teacher"] == "auto"


@pytest.mark.slow
def test_on_a_parity_the_trial_keeps_the_teacher():
    X, y = parity_with_noise(1050, seed=1)  # bench_quality's outer training part's size
    rw = Reward(data.from_arrays(X, y, seed=0), config=RewardConfig(teacher="auto"))
    got = teacher_trial(rw, seed=0)
    assert got["chosen"] == "masked_net", got
    # crossed verdicts: a forest fitted on the held-out third of the reward's rows
    assert got["rf_reward_teacher_best"] > 0.75 > 0.6 > got["rf_reward_proxy_best"], got
    assert rw.teacher is not None and rw.target == "teacher"
    assert not rw.teacher_cache  # the map learns from the agents' subsets, not the trial's climb


@pytest.mark.slow  # three short runs, ~17 s on 2 cores; -m slow
def test_a_second_run_on_the_same_rows_takes_the_trials_outcome_from_the_store(
    tmp_path, monkeypatch
):
    """The trial's choice is kept beside the verdict store: a run on the same rows and settings
    takes it (a loser's network is not even trained), selects as the first did, and a change
    of a setting the trial reads (the count penalty) runs the trial again."""
    from jaxsel.agents.config import Hyperparams, TrainConfig
    from jaxsel.reward import RewardWeights, verdict_store
    from jaxsel.run import RunSpec, train_run
    from jaxsel.search.config import SelectionConfig

    X, y = make_classification(300, 6, n_informative=3, n_redundant=0, random_state=0)
    ds = data.from_arrays(X.astype(np.float32), y, seed=0)
    spec = RunSpec(
        config=TrainConfig(num_envs=8, num_steps=4, total_steps=64, num_minibatches=2,
                           hidden=(16,), updates_per_chunk=2, calibrate_every=0,
                           checkpoint_every=0),
        base=Hyperparams(),
        grid={},
        seeds=[0],
        weights=RewardWeights.default(),
        reward_config=RewardConfig(teacher="auto", teacher_steps=1, rf_trees=10),
        selection=SelectionConfig(selection_starts=2, verify_top=2, polish_fits=2),
    )  # fmt: skip
    monkeypatch.setenv(verdict_store.ENV, str(tmp_path / "verdicts"))
    first = train_run(ds, spec, progress=0)
    again = train_run(ds, spec, progress=0)
    other = dataclasses.replace(spec, weights=RewardWeights.default(count_penalty=0.01))
    third = train_run(ds, other, progress=0)
    trial = first["provenance"]["teacher"]["trial"]
    assert "from_store" not in trial and trial["chosen"] == "rf"  # one step: it learnt nothing
    kept = again["provenance"]["teacher"]
    assert kept["trial"] == trial | {"from_store": True} and kept["training_seconds"] == 0.0
    assert again["selected"] == first["selected"] and again["metrics"] == first["metrics"]
    assert "from_store" not in third["provenance"]["teacher"]["trial"]
    assert len(list((tmp_path / "verdicts").glob("trial-*.json"))) == 2
