"""One home per parameter: the selection's settings are ``SelectionConfig``'s fields, and the
config file's keys, ``PPOSelector``'s parameters and the train command's flags are held to
them, so that an option added to one and not the others fails here."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sklearn.utils._param_validation import InvalidParameterError

from jaxsel.agents.config import TrainConfig
from jaxsel.cli import train as train_cli
from jaxsel.cli.parsers import toml_keys
from jaxsel.errors import JaxselError
from jaxsel.reward import RewardWeights
from jaxsel.search.config import SelectionConfig, estimator_names, flag_names
from jaxsel.sklearn import PPOSelector

FIELDS = [f.name for f in dataclasses.fields(SelectionConfig)]


def _flags():
    return {
        a.dest: a.option_strings
        for a in train_cli.build_parser()._actions  # argparse's own record of its options
        if a.option_strings
    }


def test_the_config_files_selection_keys_are_the_fields():
    assert toml_keys()["selection"] == set(FIELDS)
    assert toml_keys()["train"] == {f.name for f in dataclasses.fields(TrainConfig)}


def test_every_field_is_an_estimator_parameter_with_the_same_default():
    params = PPOSelector().get_params()
    names = estimator_names()
    assert set(names) == set(FIELDS)
    for field, param in names.items():
        assert param in params, f"SelectionConfig.{field}: PPOSelector has no {param}"
        default = SelectionConfig.__dataclass_fields__[field].default
        if field == "k":  # None: the size the evidence supports
            assert params[param] == "auto", field
        elif default in ((), None):  # PPOSelector's None is the field's empty default
            assert params[param] in ((), None), field
        else:
            assert params[param] == default, f"{param} defaults to {params[param]!r}"


def test_every_flag_sets_its_field_and_no_selection_flag_is_unlisted():
    flags = _flags()
    for field, flag in flag_names().items():
        assert flags.get(field) == [flag], f"SelectionConfig.{field}: no flag {flag}"
    named = set(flag_names().values())
    assert "--polish-fits" in named and "--keep-features" in named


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
