"""The run's summary: the columns chosen, the test score named as the one to trust, the
search's estimate named as optimistic, and the warnings (below all columns beyond noise,
nothing beats chance), from a mask document's facts."""

from __future__ import annotations

import math

import pytest

from jaxsel.run.summary import summary_lines, summary_of


def _doc(test=0.90, test_all=0.95, n_test=400, beats_chance=True, front=False):
    doc = {
        "feature_names": [f"c{i}" for i in range(30)],
        "selected": ["c1", "c4"],
        "metrics": {
            "rf_test": {"accuracy": test, "f1": test},
            "rf_test_all_features": {"accuracy": test_all, "f1": test_all},
            "rf_validation": {"f1": 0.97},
            "rf_validation_all_features": {"f1": 0.96},
        },
        "dataset": {"n_test": n_test},
        "reward": {"verdict": "oob", "polish": {"size_rule": {"beats_chance": beats_chance}}},
    }
    if front:
        doc["front"] = [
            {
                "k": k,
                "rf_test": {"f1": 0.8 + k / 100},
                "selected": ["c1", "c4"] if k == 2 else [f"c{i}" for i in range(k)],
                "count_penalty": lams,
            }
            for k, lams in ((20, [0.0]), (2, [0.004, 0.008]), (1, [0.064]))
        ]
        doc["config"] = {"reward": {"count_penalty": 0.004}, "selection": {"verify_top": 1}}
    return doc


def test_the_score_to_trust_is_the_test_splits_and_the_estimate_is_called_optimistic():
    s = summary_of(_doc(test=0.94, test_all=0.95))
    lines = summary_lines(s)
    assert lines[0] == "selected 2 of 30 columns: c1, c4"
    assert lines[1].startswith("score to trust: test macro-F1 0.940 on 400 test rows")
    assert "(all 30 columns: 0.950)" in lines[1]
    assert not s["below_all_columns"]  # 0.01 lies within the noise of 400 rows
    assert "optimistic" in lines[-1] and "out-of-bag" in lines[-1]
    assert not any(x.startswith("warning") for x in lines)


def test_a_subset_below_all_columns_beyond_noise_is_warned_of():
    s = summary_of(_doc(test=0.85, test_all=0.95, n_test=400))
    assert s["test_standard_error"] == pytest.approx(math.sqrt((0.85 * 0.15 + 0.95 * 0.05) / 400))
    assert s["below_all_columns"]
    (warning,) = [x for x in summary_lines(s) if x.startswith("warning")]
    assert "0.100 below all columns" in warning
    few = summary_of(_doc(test=0.85, test_all=0.95, n_test=40))  # 40 rows: within the noise
    assert not few["below_all_columns"]


def test_nothing_beating_chance_and_the_front_are_said_in_short_lines():
    lines = summary_lines(summary_of(_doc(beats_chance=False, front=True)))
    assert any(x.startswith("no column beats chance") for x in lines)
    at = lines.index("front (k, test macro-F1, columns; * the selected point):")
    front = lines[at + 1 : at + 4]
    assert [x[2:5].strip() for x in front] == ["20", "2", "1"]
    assert front[1] == "*   2  0.820  c1, c4"  # the selected point, marked
    assert not front[0].startswith("*") and not front[2].startswith("*")
    assert "… and 12 more" in front[0]
    assert lines[at + 4].startswith("the selected point is the one at the reward's own count")
    assert "(0.004, one of 4 penalties)" in lines[at + 4]
    assert "the judge verified 1 candidate per agent (1 for a lone one)" in lines[at + 4]
    assert max(map(len, lines)) <= 300


def test_the_size_line_says_the_best_and_the_kept_size_and_what_allowed_the_gap():
    doc = _doc()
    rule = {"beats_chance": True, "best_size": 9, "best_fresh": 0.982, "chosen_size": 7}
    rule |= {"chosen_fresh": 0.9755, "tolerance": 1.0, "max_loss": 0.01}
    doc["reward"]["polish"]["size_rule"] = rule | {"slack": 0.01}
    line = next(x for x in summary_lines(summary_of(doc)) if x.startswith("size:"))
    assert line == (
        "size: best at 9 columns (0.982 on fresh verdicts); chose 7 (0.976), within max_loss "
        "0.01 (--max-loss 0 keeps the best size)"
    )
    doc["reward"]["polish"]["size_rule"] = rule | {"slack": 0.007}  # the standard error's
    line = next(x for x in summary_lines(summary_of(doc)) if x.startswith("size:"))
    assert "within 1 standard error (0.007)" in line
    doc["reward"]["polish"]["size_rule"] = rule | {"slack": 0.0, "chosen_size": 9}
    line = next(x for x in summary_lines(summary_of(doc)) if x.startswith("size:"))
    assert line.endswith("chose 9 (0.976)")
