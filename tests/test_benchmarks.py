"""The benchmarks' own pieces: the NumPy twin of the reward equals jaxsel's, and each
benchmark script runs with --smoke (those that need the bench extra, SB3 and torch, are
marked slow)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxsel.reward import RewardConfig
from jaxsel.reward.host import Reward

from .conftest import xor_table
from .test_reward import table

BENCH = Path(__file__).parent.parent / "benchmarks"
sys.path.insert(0, str(BENCH))


@pytest.mark.parametrize(
    "soft_map",
    [False, pytest.param(True, marks=pytest.mark.slow)],  # True: ~8 s, -m slow
)
def test_numpy_reward_equals_jaxsel(soft_map):
    from numpy_reward import NumpyProxy

    X, y = xor_table(600)
    rng = np.random.default_rng(0)
    X = np.concatenate([X, rng.standard_normal((600, 6)).astype(np.float32)], axis=1)
    rw = Reward(table(X, y), config=RewardConfig(soft_map=soft_map))
    masks = rng.random((40, 10)) < 0.4
    masks[0] = False
    params, info = rw.fit_calibration(masks[:24])  # a non-trivial calibration map too
    assert info["map_input"] == ("soft" if soft_map else "metric")
    want = rw.proxy(masks, params)["reward"]
    twin = NumpyProxy(params)
    got = np.array([twin(m) for m in masks])
    np.testing.assert_allclose(got, want, atol=1e-4)


def test_gym_env_matches_jax_env():
    from gym_env import FeatureSelectionEnv

    X, y = xor_table(600)
    rw = Reward(table(X, y))
    env = FeatureSelectionEnv(rw, init_p=0.0)
    obs, _ = env.reset(seed=0)
    total = 0.0
    for a in (0, 0, 1, 4):  # add, no-op, add, stop
        obs, r, done, _, _ = env.step(a)
        total += r
    assert done
    want = (
        rw.proxy(np.array([[1, 1, 0, 0]], bool))["reward"][0]
        - rw.proxy(np.zeros((1, 4), bool))["reward"][0]
    )
    assert total == pytest.approx(want, abs=1e-4)


@pytest.mark.slow  # ~30 s of compiles and RF fits on 2 cores; run with -m slow
def test_bench_reward_quick(tmp_path):
    out = tmp_path / "b.json"
    _run("bench_reward.py", "--judge-noise", "--json", out)
    recs = json.loads(out.read_text())
    assert any("subsets_per_s" in r for r in recs) and any("spearman_after" in r for r in recs)
    judged = [r for r in recs if "rf_self_diff_sd" in r]
    assert judged and all(r["rf_self_diff_sd"] > 0 for r in judged)  # two forests differ
    assert any("rf_s_per_subset" in r and len(r) == 1 for r in recs)
    for path in ("rank1", "rank1_soft_map"):  # the env's step = batch proxy, either map input
        rank1 = [r for r in recs if r.get("path") == path]
        assert rank1 and all(r["agree"] >= 0.99 for r in rank1), path


@pytest.mark.slow  # a masked network trained and RF fits; run with -m slow
def test_bench_reward_fidelity_smoke(tmp_path):
    out = tmp_path / "f.json"
    _run("bench_reward.py", "--only", "fidelity", "--datasets", "breast_cancer", "--json", out)
    (rec,) = json.loads(out.read_text())
    assert rec["dataset"] == "breast_cancer" and rec["band"] == [2, 8]
    for key in ("rda_before", "rda_after", "net_before", "net_after", "rda_from_net"):
        assert -1 <= rec[key] <= 1, key
    assert rec["net_s_per_subset"] > 0 and rec["rf_s_per_subset"] > 0


@pytest.mark.slow  # needs the bench extra (SB3, torch); ~50 s on 2 cores; run with -m slow
def test_bench_vs_sb3_quick(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "s.json"
    _run("bench_vs_sb3.py", "--json", out)
    *records, summary = json.loads(out.read_text())
    sb3 = {r["envs"]: r["steps_per_s"] for r in records if r["system"] == "sb3"}
    jaxsel = [r for r in records if r["system"] == "jaxsel"]
    assert summary["sb3_steps_per_s"] == sb3[8] > 0
    assert summary["jaxsel_steps_per_s"] == max(r["steps_per_s"] for r in jaxsel)
    assert summary["ratio"] == pytest.approx(summary["jaxsel_steps_per_s"] / sb3[8])
    assert all({"env_step_us", "reward_us", "pool_us"} <= set(r) for r in jaxsel)


def _run(script, *args, timeout=900):
    res = subprocess.run(
        [sys.executable, str(BENCH / script), "--smoke", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout


@pytest.mark.slow  # ~40 s of compiles and SB3 on 2 cores; run with -m slow
def test_bench_grid_smoke(tmp_path):
    out = tmp_path / "g.json"
    stdout = _run("bench_grid.py", "--json", out)
    *records, summary = json.loads(out.read_text())
    assert summary["agents"] == 4  # --smoke's grid: 2 lr × 2 seeds
    total = 4 * summary["steps_per_agent"]
    seconds = {r["system"]: r["seconds"] for r in records}
    grid_s = total / summary["grid_steps_per_s"]
    seq_s = total / summary["sequential_steps_per_s"]
    assert summary["ratio_sequential_over_grid"] == pytest.approx(seq_s / grid_s)
    assert min(abs(s - grid_s) for s in seconds.values()) < 1e-6 * grid_s  # the grid's row
    assert "| jaxsel sequential (one process) |" in stdout


@pytest.mark.slow  # ~60 s of compiles on 2 cores; run with -m slow
def test_bench_scaling_smoke(tmp_path):
    out, png = tmp_path / "s.json", tmp_path / "s.png"
    _run("bench_scaling.py", "--json", out, "--png", png)
    recs = json.loads(out.read_text())
    by_axis = {
        a: [r["value"] for r in recs if r["axis"] == a] for a in ("envs", "features", "agents")
    }
    assert by_axis == {"envs": [64], "features": [23, 40], "agents": [1, 2]}  # --smoke's points
    assert all(r["steps_per_s"] > 0 and r["compile_s"] > 0 for r in recs)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow  # needs the bench extra (SB3, torch); ~50 s on 2 cores; run with -m slow
def test_bench_end_to_end_smoke(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "e.json"
    _run("bench_end_to_end.py", "--json", out)
    rows = json.loads(out.read_text())
    assert [r["target"] for r in rows[1:]] == ["macro-F1", "reward"]
    for r in rows[1:]:  # SB3 + RF's seconds to the target (or its cap) over jaxsel's
        sb3_s = r["sb3_rf_s"] if r["sb3_rf_s"] is not None else r["sb3_rf_capped_at_s"]
        assert r["ratio"] == pytest.approx(sb3_s / r["jaxsel_s"])
        assert r["ratio_is_lower_bound"] == (r["sb3_rf_s"] is None)


@pytest.mark.slow  # three fits of their own shapes, ~60 s on 2 cores; run with -m slow
def test_bench_refit_times_every_fit(tmp_path):
    out = tmp_path / "r.json"
    stdout = _run("bench_refit.py", "--json", out)
    doc = json.loads(out.read_text())
    fits = doc["fits"]
    assert [f["rows"] for f in fits[:2]] == [284, 285] and fits[-1]["rows"] == 569
    summary = doc["summary"]
    assert summary["first_fit_s"] == fits[0]["seconds"]
    assert summary["later_fold_fit_s_mean"] == fits[1]["seconds"]
    assert summary["refit_s"] == fits[-1]["seconds"] > 0
    assert "fold fit 2: 285 rows" in stdout and "refit on all rows: 569 rows" in stdout


@pytest.mark.slow  # a fresh process: ~30 s of imports and compiles on 2 cores
def test_bench_cli_times_a_fresh_process(tmp_path):
    out, config = tmp_path / "c.json", tmp_path / "rf.toml"
    config.write_text('[reward_rows]\nteacher = "rf"\n')  # the trial has tests of its own
    args = ["--conditions", "1", "--total-steps", "512", "--polish-fits", "0", "--config", config]
    _run("bench_cli.py", "--json", out, "--", *args)
    doc = json.loads(out.read_text())
    (run,) = doc["runs"]
    assert doc["args"] == list(map(str, args))
    assert run["process_s"] > run["train_run_s"] > 0 and run["selected"]


def _quality(tmp_path, methods: str, extra=()) -> dict:
    import bench_quality

    argv = ["--quick", "--datasets", "tiny", "--splits", "2", "--workers", "0"]
    argv += ["--methods", methods, *extra]
    argv += ["--out", str(tmp_path / "runs"), "--json", str(tmp_path / "q.json")]
    bench_quality.main(argv)
    return json.loads((tmp_path / "q.json").read_text())["datasets"]["tiny"]


@pytest.mark.slow  # ~12 s of forests on 2 cores; -m slow
def test_bench_quality_judges_fronts_and_tells_informative_from_noise(tmp_path):
    """The quality protocol on a tiny design with two classic selectors: each judged on every
    split at every k, the report written, and a judge that tells the two known informative
    columns from two noise columns."""
    res = _quality(tmp_path, "skb,rffi")
    assert set(res["methods"]) == {"skb", "rffi"}
    for e in res["methods"].values():
        assert e["status"] == ["ok", "ok"]
        assert sorted(int(k) for k in e["front"]) == [1, 2, 3, 4, 5, 6]
        assert e["front"]["2"][0] > e["front"]["1"][0]  # both informative columns beat one
    oracle = res["oracle"]
    assert min(oracle["informative"]) > max(oracle["noise"]) + 0.2
    assert (tmp_path / "q.md").exists() and (tmp_path / "q_tiny.png").exists()
    # Results are kept as they finish: a rerun judges from them without running a method.
    before = (tmp_path / "runs" / "tiny" / "0" / "skb.json").stat().st_mtime_ns
    _quality(tmp_path, "skb,rffi")
    assert (tmp_path / "runs" / "tiny" / "0" / "skb.json").stat().st_mtime_ns == before
    # --report-only runs nothing: a method without kept results is reported as not run.
    again = _quality(tmp_path, "skb,mrmr", ["--report-only"])
    assert again["methods"]["mrmr"]["status"] == ["not run", "not run"]
    assert again["methods"]["skb"]["f1"] == res["methods"]["skb"]["f1"]
    assert not (tmp_path / "runs" / "tiny" / "0" / "mrmr.json").exists()
    assert "(2 of 2 not run)" in (tmp_path / "q.md").read_text()


@pytest.mark.slow
def test_bench_quality_jaxsel_and_its_ablations(tmp_path):
    """jaxsel and its ablations through the same protocol: each judged on every split, the
    classic selector at jaxsel's k paired with it, the no-polish subset read off the run."""
    small = {"total_steps": 320, "num_envs": 8, "num_steps": 4, "hidden": [16], "teacher": "rf"}
    small |= {"calibrate_every": 0, "selection_starts": 3, "verify_top": 2, "polish_fits": 2}
    methods = "jaxsel,jaxsel_no_ppo,jaxsel_no_polish,skb,jaxsel_k,jaxsel_front"
    res = _quality(tmp_path, methods, ["--jaxsel-params", json.dumps(small | {"rf_trees": 10})])
    assert set(res["methods"]) == set(methods.split(","))
    for e in res["methods"].values():
        assert e["status"] == ["ok", "ok"] and len(e["f1"]) == 2
        assert all(0 < k <= 6 for k in e["k"])
    assert res["methods"]["skb"]["k"] == res["methods"]["jaxsel"]["k"]
    assert res["summary"]["vs_jaxsel_no_ppo"]["splits"] == 2
    # No polish: the jaxsel run's own winner before its polish, at the run's time less the polish.
    run = json.loads((tmp_path / "runs" / "tiny" / "0" / "jaxsel.json").read_text())
    assert res["methods"]["jaxsel_no_polish"]["k"][0] == sum(run["no_polish"]["mask"])
    assert run["no_polish"]["seconds"] < run["seconds"]
    # --k at the default's k, per split; the front judged per penalty beside SKB at its k.
    assert res["methods"]["jaxsel_k"]["k"] == res["methods"]["jaxsel"]["k"]
    points = res["methods"]["jaxsel_front"]["points"]
    assert len(points) == 8 and all(len(p["f1"]) == 2 for p in points.values())
    ks = [np.mean(p["k"]) for p in points.values()]
    assert ks[0] >= ks[-1]  # from no penalty to 16 times the default
    assert {v["best_classic"] for v in res["front_vs_classic"].values()} == {"skb"}
    assert res["summary"]["front_cost"] > 0


@pytest.mark.slow  # three fresh processes and the machine line's imports
def test_bench_startup_times_help_a_usage_error_and_a_runs_first_line(tmp_path):
    out = tmp_path / "s.json"
    res = subprocess.run(
        [sys.executable, str(BENCH / "bench_startup.py"), "--runs", "1", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    cases = json.loads(out.read_text())["cases"]
    assert set(cases) == {"--help", "usage error", "first line of a run"}
    assert all(len(c["runs_s"]) == 1 and c["median_s"] > 0 for c in cases.values())
