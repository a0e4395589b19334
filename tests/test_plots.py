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
