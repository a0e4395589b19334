"""Simulator, dataset building, leak-free splits and the table/signal readers."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal

from jaxsel import data
from jaxsel.cli import simulate as simulate_cli
from jaxsel.data import features, sim
from jaxsel.errors import JaxselError

from .conftest import SMALL, in_process


def test_simulation_shapes_and_determinism(small_sim):
    n_runs = len(SMALL.loads_kg) * len(SMALL.wall_angles_deg) * SMALL.repeats
    assert small_sim["signals"].shape == (n_runs, SMALL.samples_per_run, 3)
    assert small_sim["labels"].shape == (n_runs, SMALL.samples_per_run)
    assert set(np.unique(small_sim["labels"])) == {0, 1, 2}
    assert len(np.unique(small_sim["condition"])) == 8
    again = sim.simulate(0, SMALL)
    np.testing.assert_array_equal(again["signals"], small_sim["signals"])
    other = sim.simulate(1, SMALL)
    assert not np.array_equal(other["signals"], small_sim["signals"])


def test_simulated_contact_and_rod_follow_the_papers_formulas():
    """The systems the simulator integrates have the natural frequency, damping ratio and rod
    transmissibility of the paper's formulas."""
    p = sim.RobotParams()
    for n in (6, 5, 4):
        a, _, _ = sim.contact_system(n, 4.0, p.pad_stiffness_n_per_m, p.contact_damping_ns_per_m)
        pole = np.linalg.eigvals(a)[0]
        w, z = sim.natural_frequency(n, 4.0, p), sim.damping_ratio(n, 4.0, p)
        assert abs(pole) == pytest.approx(w, rel=1e-9)
        assert -pole.real / abs(pole) == pytest.approx(z, rel=1e-9)
    assert sim.natural_frequency(4, 4.0, p) < sim.natural_frequency(6, 4.0, p)
    f_hz = np.array([0.5, 2.0, 5.0])  # below the ~7.7 Hz resonance the bilinear warp is small
    _, h = signal.freqz(*sim.rod_filter(p), worN=f_hz, fs=p.sample_rate_hz)
    want = sim.rod_transmissibility(2 * np.pi * f_hz, p)
    np.testing.assert_allclose(np.abs(h), want, rtol=0.02)
    assert sim.rod_transmissibility(np.array([0.0]), p)[0] == pytest.approx(1.0)
    assert sim.rod_transmissibility(np.array([1e4]), p)[0] < 0.01


def test_robot_dataset_has_23_named_columns(small_robot):
    ds = small_robot
    assert ds.X.shape[1] == 23
    assert ds.feature_names == features.REAL_FEATURES + features.NOISE_FEATURES
    assert ds.class_names == sim.LABELS
    assert np.isfinite(ds.X).all()
    assert set(np.unique(ds.y)) == {0, 1, 2}


def test_block_split_never_shares_a_block(small_robot):
    ds = small_robot
    train_blocks = set(ds.block[~ds.is_test].tolist())
    test_blocks = set(ds.block[ds.is_test].tolist())
    assert not train_blocks & test_blocks
    # A block is one contiguous stretch of a single run.
    for b in np.unique(ds.block)[:50]:
        assert len(np.unique(ds.run[ds.block == b])) == 1


def test_run_split_never_shares_a_run():
    params = SMALL
    ds = data.robot_dataset(seed=0, params=params, split="run")
    assert not set(ds.run[ds.is_test].tolist()) & set(ds.run[~ds.is_test].tolist())
    for side in (ds.is_test, ~ds.is_test):
        assert set(np.unique(ds.y[side])) == {0, 1, 2}


@pytest.mark.parametrize("cutoff_hz", [None, 20.0])
def test_test_samples_never_shape_train_features(small_sim, cutoff_hz):
    """Changing only test-side samples must not change any train-side feature: neither the
    normalization nor the zero-phase low-pass (which reads both sides of every sample) may
    see across the split."""
    log = data.signal_log_from_simulation(small_sim)
    ds = data.dataset_from_signals(log, noise=False, cutoff_hz=cutoff_hz)
    # Find a test block and blow up its raw samples.
    test_run = int(ds.run[ds.is_test][0])
    i = int(np.flatnonzero(log.run_ids == test_run)[0])
    rows = np.flatnonzero((ds.run == test_run) & ds.is_test)
    starts = features.slice_starts(len(log.signals[i]), 32)
    win = data.make_label_windows(log.labels[i], starts, 32)
    kept = starts[win >= 0]
    first_row = int(np.flatnonzero(ds.run == test_run)[0])
    sig = log.signals[i].copy()
    for r in rows:
        s = kept[r - first_row]
        sig[s : s + 32] *= 50.0
    signals = list(log.signals)
    signals[i] = sig
    changed = data.dataset_from_signals(
        dataclasses.replace(log, signals=signals), noise=False, cutoff_hz=cutoff_hz
    )
    np.testing.assert_array_equal(changed.is_test, ds.is_test)
    np.testing.assert_allclose(changed.X[~ds.is_test], ds.X[~ds.is_test], rtol=1e-6)
    assert not np.allclose(changed.X[ds.is_test], ds.X[ds.is_test])


def test_two_signal_groups_get_prefixed_names(tmp_path):
    rng = np.random.default_rng(0)
    n = 4000
    cols = {
        "run": np.repeat([0, 1, 2, 3], n // 4),
        "label": np.tile(np.repeat(["a", "b"], n // 8), 4),
    }
    for c in ("ax", "ay", "az", "gx", "gy", "gz"):
        cols[c] = rng.standard_normal(n) + (cols["label"] == "b") * (c == "az")
    path = tmp_path / "log.csv"
    with open(path, "w") as f:
        f.write(",".join(cols) + "\n")
        for i in range(n):
            f.write(",".join(str(cols[c][i]) for c in cols) + "\n")
    log = data.load_signals(path, sample_rate_hz=100.0)
    ds = data.dataset_from_signals(log, block_slices=5)
    assert ds.X.shape[1] == 46
    assert ds.feature_names[:2] == ("a_mean", "a_std")
    assert "g_zero_crossing_rate" in ds.feature_names
    assert {name.split("_")[0] for name in ds.feature_names} == {"a", "g"}


def test_load_table_roundtrip(tmp_path, small_robot):
    ds = small_robot
    path = tmp_path / "table.csv"
    with open(path, "w") as f:
        f.write(",".join(ds.feature_names) + ",label,run\n")
        for x, y, r in zip(ds.X[::10], ds.y[::10], ds.run[::10], strict=True):
            f.write(",".join(f"{v:.6g}" for v in x) + f",{ds.class_names[y]},{r}\n")
    t = data.load_table(path, target="label", group="run")
    assert t.feature_names == ds.feature_names
    assert not set(t.run[t.is_test].tolist()) & set(t.run[~t.is_test].tolist())
    assert t.X.shape == (len(ds.X[::10]), 23)
    np.testing.assert_allclose(t.X, ds.X[::10], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "empty"),
        ("a,b,label\n1,2,x\n3,4\n", "line 3"),
        ("a,b,label\n1,2,x\n3,nan,y\n1,2,x\n3,4,y\n", "NaN"),
        ("a,b,label\n1,2,x\n3,hello,y\n1,2,x\n3,4,y\n", "non-numeric"),
        ("a,b,label\n1,2,x\n3,4,x\n1,2,x\n3,4,x\n", "one class"),
        ("a,b,target\n1,2,x\n3,4,y\n", "'label' not in"),
    ],
)
def test_load_table_bad_input(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(JaxselError, match=message):
        data.load_table(path, target="label")


def test_short_recording_is_refused(tmp_path):
    path = tmp_path / "short.csv"
    path.write_text("run,label,ax\n" + "".join(f"0,{'ab'[i % 2]},{i}\n" for i in range(20)))
    with pytest.raises(JaxselError, match="fewer than one slice"):
        data.dataset_from_signals(data.load_signals(path, sample_rate_hz=100))


def test_simulate_cli(tmp_path):
    out = tmp_path / "robot.npz"
    cmd = [
        sys.executable,
        "-m",
        "jaxsel.simulate",
        "--out",
        str(out),
        "--samples-per-run",
        "2000",
        "--repeats",
        "1",
    ]
    subprocess.run(cmd, check=True, capture_output=True)
    with np.load(out) as z:
        assert z["signals"].shape == (8, 2000, 3)
        assert {"labels", "run", "condition", "load_kg", "wall_angle_deg"} <= set(z.files)
    csv = tmp_path / "robot.csv"
    assert in_process(simulate_cli.main, [cmd[3], csv, *cmd[5:]]).returncode == 0
    assert csv.read_text().splitlines()[0] == "run,condition,load_kg,wall_angle_deg,label,ax,ay,az"
    log = data.load_signals(csv, sample_rate_hz=100.0)
    assert len(log.signals) == 8
    bad = in_process(simulate_cli.main, [*cmd[3:6], "10"])
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "samples-per-run" in bad.stderr
