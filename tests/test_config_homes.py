"""One home per option: every field of the typed configs is an ``options.option``, and the
config file's keys, ``PPOSelector``'s parameters and the train command's flags are read from
and held to them, so that an option added to one and not the others fails here."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from sklearn.utils._param_validation import InvalidParameterError

from jaxsel.cli import train as train_cli
from jaxsel.cli.parsers import NOT_IN_TOML, toml_keys
from jaxsel.errors import JaxselError
from jaxsel.reward import RewardWeights
from jaxsel.run import options
from jaxsel.sklearn import PPOSelector

USAGE = Path(__file__).resolve().parents[1] / "docs" / "usage.md"
# Fields a run sets, not a user: the task from the data, an agent's own λ from the grid.
SET_BY_THE_RUN = {("reward_rows", "task"), ("ppo", "count_penalty")}
# Flags with no estimator parameter, and why: a fit writes no file, and an estimator object
# carries its own parameters.
CLI_ONLY = {"checkpoint_every", "judge_params"}


def _flags():
    return {
        a.dest: a
        for a in train_cli.build_parser()._actions  # argparse's own record of its options
        if a.option_strings
    }


def test_every_field_of_every_section_is_an_option_and_a_config_key():
    named = {(o.section, o.name) for o in options.all_options()}
    for section, cls in options.sections().items():
        for f in dataclasses.fields(cls):
            if (section, f.name) in SET_BY_THE_RUN:
                assert f.name in NOT_IN_TOML.get(section, set())
                continue
            assert (section, f.name) in named, f"{section}.{f.name} is not an option"
            if f.name in NOT_IN_TOML.get(section, set()):  # the seed: --seed, random_state
                assert options.flag_names(section)[f.name]
                continue
            assert f.name in toml_keys()[section], f"[{section}] {f.name} is no config key"


def test_every_option_with_a_parameter_has_a_flag_and_the_same_default():
    params = PPOSelector().get_params()
    flags = _flags()
    for o in options.all_options():
        if o.estimator is None:
            assert o.flag is None or o.name in CLI_ONLY, f"{o.flag} has no parameter"
            continue
        assert o.flag is not None, f"{o.estimator} has no flag"
        assert o.estimator in params, f"{o.section}.{o.name}: PPOSelector has no {o.estimator}"
        assert params[o.estimator] == o.estimator_default, (
            f"{o.estimator} defaults to {params[o.estimator]!r}, its option to "
            f"{o.estimator_default!r}"
        )
        if not o.differs:
            assert o.estimator_default == o.default or o.estimator_default in (None, "auto")
    for o in options.all_options():
        if o.flag is None:
            continue
        action = flags.get(o.name)
        assert action is not None and action.option_strings == [o.flag], o.flag
        if o.name != "seed":  # --seed seeds the data split too, default 0
            assert action.default is None  # unset: the file's value, else the field's default


def test_an_unset_flag_leaves_the_fields_default_and_a_set_one_its_value():
    spec = train_cli.spec_from_args(train_cli.build_parser().parse_args([]))
    configs = {
        "train": spec.config,
        "ppo": spec.base,
        "reward": spec.weights,
        "reward_rows": spec.reward_config,
        "selection": spec.selection,
    }
    for o in options.all_options():
        if o.name != "metric_weights":
            assert getattr(configs[o.section], o.name) == o.default, f"{o.section}.{o.name}"
    argv = ["--num-envs", "16", "--hidden", "32,8", "--clip", "0.3", "--count-penalty", "0.01"]
    argv += ["--n-jobs", "1", "--judge", "sklearn.tree:DecisionTreeClassifier"]
    argv += ["--judge-params", '{"max_depth": 3}', "--selection-starts", "5"]
    spec = train_cli.spec_from_args(train_cli.build_parser().parse_args(argv))
    assert (spec.config.num_envs, spec.config.hidden, spec.base.clip_eps) == (16, (32, 8), 0.3)
    assert spec.weights.count_penalty == pytest.approx(0.01)
    assert (spec.reward_config.n_jobs, spec.reward_config.judge_params) == (1, {"max_depth": 3})
    assert spec.selection.selection_starts == 5


def test_the_estimators_fit_runs_its_own_defaults_where_they_differ():
    spec = PPOSelector().run_spec()
    for o in options.differing_defaults():
        section = {
            "train": spec.config,
            "ppo": spec.base,
            "reward": spec.weights,
            "reward_rows": spec.reward_config,
            "selection": spec.selection,
        }[o.section]
        assert getattr(section, o.name) == o.estimator_default, f"{o.section}.{o.name}"


def test_the_docs_list_every_default_that_differs():
    """``docs/usage.md`` holds the table ``options.defaults_table`` makes, as it is now."""
    table = options.defaults_table()
    assert table in USAGE.read_text(), "docs/usage.md: paste options.defaults_table() again"
    assert {"total_steps", "num_envs", "hidden", "n_jobs"} <= {
        o.estimator for o in options.differing_defaults()
    }


def test_the_reward_weights_defaults_are_written_once():
    params = PPOSelector().get_params()
    assert params["count_penalty"] == RewardWeights.count_penalty
    assert params["corr_penalty"] == RewardWeights.corr_penalty


def test_a_refusal_names_the_parameter_as_each_caller_knows_it(capsys, tmp_path):
    """The library's ``keep_features`` is ``PPOSelector``'s ``keep_features`` and the
    command's ``--keep-features``; a file's key is named with its section."""
    from jaxsel.run.inputs import check_kept

    with pytest.raises(JaxselError, match=r"^keep_features repeats 'a'"):
        check_kept(["a", "a"], ["a", "b"])
    X = np.random.default_rng(0).standard_normal((60, 3))
    with pytest.raises(JaxselError, match=r"^keep_features repeats 'x0'"):
        PPOSelector(keep_features=["x0", "x0"]).fit(X, np.arange(60) % 2)
    with pytest.raises(InvalidParameterError, match=r"^The 'selection_starts' parameter"):
        PPOSelector(selection_starts=-1).run_spec()
    out = str(tmp_path / "run")
    with pytest.raises(SystemExit):
        train_cli.main(["--keep-features", "nope", "--out", out])
    assert "error: --keep-features: 'nope' is not a feature column" in capsys.readouterr().err
    config = tmp_path / "c.toml"
    config.write_text("[selection]\nverify_top = 0\n")
    with pytest.raises(SystemExit):
        train_cli.main(["--config", str(config), "--out", out])
    assert "error: selection verify_top must be an integer ≥ 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_cli.main(["--k", "0", "--out", out])
    assert "error: --k must be an integer ≥ 1, got 0" in capsys.readouterr().err


def test_a_mask_of_a_former_release_gives_its_selection_starts_back():
    """An old mask's ``config.selection.starts`` is the estimator's ``selection_starts``."""
    from jaxsel.sklearn.params import params_from_config

    known = set(PPOSelector().get_params())
    old = {"selection": {"starts": 4, "verify_top": 3}, "train": {"num_envs": 16}}
    assert params_from_config(old, known) == {
        "selection_starts": 4,
        "verify_top": 3,
        "num_envs": 16,
    }
