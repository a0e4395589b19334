"""Each paper experiment script runs end to end (``--smoke``: a tiny budget) and writes its
table and figures."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

EXPERIMENTS = Path(__file__).parent.parent / "experiments"
sys.path.insert(0, str(EXPERIMENTS))


@pytest.mark.slow  # three scripts end to end, ~40 s on 2 cores; run with -m slow
def test_experiment_scripts_run_and_write_their_outputs(tmp_path):
    import noise_robustness
    import per_label
    import table4

    args = ["--smoke", "--results", str(tmp_path)]
    table4.main(args)
    table = (tmp_path / "table4.md").read_text()
    assert "| PPO |" in table and "| SKB (own k) |" in table and "produced by" in table
    assert (tmp_path / "table4.csv").read_text().startswith("combination,method,k,")
    per_label.main(args)  # reuses table4's masks and CNN-LSTM scores (cached)
    _drawn(tmp_path / "per_label.png")
    noise_robustness.main(args)
    noise = (tmp_path / "noise_robustness.md").read_text()
    assert "| PPO |" in noise and "10%" in noise


@pytest.mark.slow  # a 9-agent grid compile (~30 s on 2 cores); run with -m slow
def test_training_dynamics_script(tmp_path):
    import training_dynamics

    args = ["--smoke", "--results", str(tmp_path)]
    training_dynamics.main(args)
    for name in ("lr_sweep.png", "clip_sweep.png", "dynamics_heatmaps.png"):
        _drawn(tmp_path / name)
    assert (tmp_path / "training_dynamics.md").read_text().count("\n| 0.0") == 9


def _drawn(path):
    """A PNG a figure was drawn in: it decodes, and its pixels are not all one colour."""
    from matplotlib.image import imread

    img = imread(path)
    assert img.ndim == 3 and min(img.shape[:2]) > 100, img.shape
    assert len(np.unique(img.reshape(-1, img.shape[-1]), axis=0)) > 10
