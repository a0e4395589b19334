"""The run's plots say what they show: the stability plot's legend and colours hold whatever
the resamples picked, and names in any script draw without font warnings."""

from __future__ import annotations

import warnings

import numpy as np
from matplotlib.colors import to_hex

from jaxsel import plots

SECTION = {"resamples": 5, "index": 0.41, "index_ci95": [0.2, 0.6]}


def _legend(fig):
    return [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def test_the_runs_features_are_marked_even_where_no_resample_picked_them():
    freq = {"a": 0.8, "b": 0.6, "c": 0.0, "d": 0.0}
    fig = plots.stability_figure(SECTION | {"frequency": freq}, ["c", "d"])
    ax = fig.axes[0]
    blue = to_hex("tab:blue")
    marked = [t.get_text() for t in ax.get_xticklabels() if to_hex(t.get_color()) == blue]
    assert marked == ["c", "d"]  # no bar to colour: the names are
    assert _legend(fig) == ["the run's subset", "other features"]
    assert "\n" in ax.get_title()  # two lines, not one clipped one
    everything = plots.stability_figure(SECTION | {"frequency": {"a": 1.0}}, ["a"])
    assert _legend(everything) == ["the run's subset"]  # no legend entry for what is absent


def test_names_in_other_scripts_draw_without_font_warnings(tmp_path):
    names = ["加速度", "振动_均值", "ускорение"]
    X = np.random.default_rng(0).standard_normal((50, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plots.correlation_heatmap(X, names, tmp_path)
        plots.stability(
            SECTION | {"frequency": dict(zip(names, (0.9, 0.5, 0.1), strict=True))},
            names[:1],
            tmp_path,
        )
    assert (tmp_path / "stability.png").stat().st_size > 0


def _doc(d=6, chosen=("x1", "x3"), stability=False):
    names = [f"x{i}" for i in range(d)]
    doc = {
        "feature_names": names,
        "selected": list(chosen),
        "feature_scores": {n: (None if i == 0 else 1.0 / (i + 1)) for i, n in enumerate(names)},
        "agents": [{"selected": ["x1", "x3"]}, {"selected": ["x1", "x2"]}],
        "summary": {"metric": "macro-F1", "test": 0.9, "test_all_columns": 0.92},
    }
    if stability:
        doc["stability"] = {"frequency": dict.fromkeys(names, 0.5)}
    return doc


def test_the_features_picture_shows_every_column_chosen_first_and_how_often_agents_held_it():
    fig = plots.features_figure(_doc())
    top, bottom = fig.axes
    names = [t.get_text() for t in bottom.get_xticklabels()]
    assert names[:2] == ["x1", "x3"] and sorted(names) == [f"x{i}" for i in range(6)]
    blue = to_hex("tab:blue")
    assert [t.get_text() for t in bottom.get_xticklabels() if to_hex(t.get_color()) == blue] == [
        "x1",
        "x3",
    ]
    held = [p.get_height() for p in bottom.patches]
    assert held[:2] == [1.0, 0.5]  # both agents held x1, one held x3
    assert "2 of 6 columns chosen" in top.get_title() and "0.900" in top.get_title()
    wide = plots.features_figure(_doc(d=300, stability=True))
    assert len(wide.axes[1].get_xticklabels()) == plots.MAX_COLUMNS_SHOWN
    assert "the 40 shown" in wide.axes[0].get_title()
    assert len(wide.axes[1].patches) == 2 * plots.MAX_COLUMNS_SHOWN  # agents and resamples
