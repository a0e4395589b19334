"""``--patience``: training stops once the best RF-judged reward has stopped rising, says so
in metrics.jsonl, and a resume after the stop selects without training on."""

from __future__ import annotations

import json

import pytest

from jaxsel.io.export import load_mask
from jaxsel.run.training import early_stop as _early_stop


def _lines(*best):
    return [{"chunk": i, "calibration": {"best_rf_reward": b}} for i, b in enumerate(best)]


def test_the_rule_counts_calibrations_without_a_rise():
    assert _early_stop(_lines(0.5, 0.6, 0.6), 2) is None  # only one flat calibration
    assert "has not risen for 2 calibration(s)" in _early_stop(_lines(0.5, 0.6, 0.6, 0.59), 2)
    assert _early_stop(_lines(0.5, 0.6, 0.6, 0.61), 2) is None  # the last one rose
    assert _early_stop(_lines(0.5, 0.6, 0.6, 0.6), 0) is None  # off
    # A line without a calibration is skipped: the second 0.5 did not rise over the first.
    why = _early_stop([{"chunk": 0}, *_lines(0.5, 0.5)], 1)
    assert (
        why == "early stop: the best RF-judged reward (0.5000) has not risen for 1 calibration(s)"
    )


@pytest.mark.slow  # two CLI runs, ~45 s on 2 cores; -m slow
def test_a_run_stops_early_and_a_resume_selects_without_training_on(tmp_path, capsys):
    from jaxsel.cli import train as train_cli

    from .conftest import tiny_config
    from .test_cli import write_table

    data = write_table(tmp_path / "table.csv")
    cfg = tiny_config(tmp_path / "tiny.toml", 12)  # 12 chunks, a calibration every 2
    argv = ["--data", data, "--target", "label", "--group", "run", "--config", cfg]
    argv += ["--polish-fits", "2", "--no-progress", "--patience", "1", "--out", tmp_path / "run"]
    train_cli.main(list(map(str, argv)))
    lines = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert len(lines) < 12 and lines[-1]["stopped"].startswith("early stop")
    assert all("stopped" not in x for x in lines[:-1])
    first = load_mask(tmp_path / "run" / "mask.json")
    assert first["config"]["train"]["patience"] == 1
    train_cli.main([*map(str, argv), "--resume"])
    again = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert again == lines  # no chunk trained after the stop
    assert load_mask(tmp_path / "run" / "mask.json")["selected"] == first["selected"]
    with pytest.raises(SystemExit) as exc:
        train_cli.main([*map(str, argv[:-2]), "--out", str(tmp_path / "b"), "--patience", "-1"])
    assert exc.value.code == 2 and "patience must not be negative" in capsys.readouterr().err
