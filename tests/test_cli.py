"""The CLIs end to end: train on a feature table, mask.json, apply, resume after SIGKILL,
determinism, and refusals with exit code 2."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from jaxsel.cli import apply as apply_cli
from jaxsel.cli import train as train_cli
from jaxsel.errors import JaxselError
from jaxsel.io.export import load_mask
from jaxsel.search.config import SelectionConfig

from .conftest import in_process, tiny_config, xor_table

# One worker: its runs and test_ppo's share the compiled programs of one config and table shape.
pytestmark = pytest.mark.xdist_group("tiny_xor")


def write_table(path, n=800, seed=0):
    """The XOR pair, six noise columns and a constant column, which a run leaves out."""
    X, y = xor_table(n, seed)
    rng = np.random.default_rng(seed + 1)
    X = np.concatenate([X, rng.standard_normal((n, 4))], axis=1)
    with open(path, "w") as f:
        f.write(",".join(f"f{i}" for i in range(X.shape[1])) + ",const,label,run\n")
        for i in range(n):
            f.write(",".join(f"{v:.5f}" for v in X[i]) + f",1.5,{'ab'[y[i]]},{i // 100}\n")
    return path


def table_and_config(d, chunks: int):
    """(d, the shared table, a tiny config of ``chunks`` chunks) in folder ``d``."""
    table = write_table(d / "table.csv")
    return d, table, tiny_config(d / "tiny.toml", chunks)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return table_and_config(tmp_path_factory.mktemp("cli"), chunks=6)


def run_args(table, cfg):
    """The options every run of the shared table uses (all but --out)."""
    return [
        "--data", table, "--target", "label", "--group", "run", "--config", cfg,
        "--polish-fits", "8",
    ]  # fmt: skip


def train(*args, check=True):
    res = in_process(train_cli.main, ["--no-progress", *args])
    if check:
        assert res.returncode == 0, res.stderr[-3000:]
    return res


@pytest.fixture(scope="module")
def finished_run(files):
    d, table, cfg = files
    out = d / "run"
    return out, train(*run_args(table, cfg), "--out", out).stderr


@pytest.fixture(scope="module")
def finished(finished_run):
    return finished_run[0]


def test_outputs_and_schema(finished_run):
    finished, stderr = finished_run
    names = {str(p.relative_to(finished)) for p in finished.rglob("*")}
    assert {
        "mask.json",
        "metrics.jsonl",
        "run.json",
        "checkpoints",
        "features.png",
        "diagnostics/reward_value_loss.png",
        "diagnostics/features_jaccard.png",
        "diagnostics/selected_correlation.png",
    } <= names
    doc = load_mask(finished / "mask.json")
    assert doc["feature_names"] == [*(f"f{i}" for i in range(8)), "const"]
    # The constant column is left out with a one-line warning, unselected and unscored.
    assert doc["dropped"] == [{"name": "const", "constant_on": "the training rows"}]
    assert not doc["mask"][-1] and doc["feature_scores"]["const"] is None
    assert "warning: left out 1 constant feature column(s)" in stderr
    assert len([x for x in stderr.splitlines() if "const" in x]) == 1
    assert doc["selected"] == [
        n for n, m in zip(doc["feature_names"], doc["mask"], strict=True) if m
    ]
    assert doc["selected_indices"] == [i for i, m in enumerate(doc["mask"]) if m]
    assert {"f0", "f1"} <= set(doc["selected"])
    parts = ("rf_test", "rf_test_all_features", "rf_validation", "rf_validation_all_features")
    for part in (*parts, "proxy_validation"):
        assert set(doc["metrics"][part]) == {"accuracy", "precision", "recall", "f1"}
    assert len(doc["dataset"]["sha256"]) == 64 and doc["dataset"]["classes"] == ["a", "b"]
    assert doc["config"]["train"]["num_envs"] == 16
    assert doc["provenance"]["seed"] == 0
    # Checkpoints: only the last few are kept.
    assert len([p for p in (finished / "checkpoints").iterdir() if p.name.isdigit()]) == 3


def test_apply_keeps_selected_columns(finished, files, tmp_path):
    d, table, _ = files
    out = tmp_path / "sel.csv"
    cmd = [
        sys.executable,
        "-m",
        "jaxsel.apply",
        "--mask",
        finished / "mask.json",
        "--data",
        table,
        "--out",
        out,
        "--keep",
        "label,run",
    ]
    res = subprocess.run(list(map(str, cmd)), capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    doc = load_mask(finished / "mask.json")
    assert out.read_text().splitlines()[0].split(",") == ["label", "run", *doc["selected"]]
    # A table whose columns do not match is refused, and nothing is written.
    bad = tmp_path / "bad.csv"
    bad.write_text("g0,g1,label\n1,2,a\n")
    out2 = tmp_path / "nope.csv"
    res = in_process(apply_cli.main, [*cmd[3:6], bad, "--out", out2])
    assert res.returncode == 2 and "lacks" in res.stderr and not out2.exists()


def test_apply_carries_the_target_and_group_the_mask_records(finished, files, tmp_path):
    """Without --keep, the training table's label and run columns (mask.json records them as
    target and group) come along; a column the mask does not know is still refused."""
    from jaxsel.io.tables import select_columns

    _, table, _ = files
    out = tmp_path / "sel.csv"
    res = in_process(
        apply_cli.main, ["--mask", finished / "mask.json", "--data", table, "--out", out]
    )
    assert res.returncode == 0, res.stderr
    doc = load_mask(finished / "mask.json")
    assert out.read_text().splitlines()[0].split(",") == ["label", "run", *doc["selected"]]
    assert "(and label, run)" in res.stdout
    cols = {n: np.zeros(2) for n in doc["feature_names"]}
    assert list(select_columns(doc, cols)) == doc["selected"]  # a table without them
    with pytest.raises(JaxselError, match="does not know: timestamp"):
        select_columns(doc, cols | {"label": np.zeros(2), "timestamp": np.zeros(2)})


@pytest.mark.slow  # a killed and a resumed run, ~40 s on 2 cores (resume: the test below); -m slow
def test_resume_after_sigkill_matches_uninterrupted(files, finished):
    d, table, cfg = files
    out = d / "killed"
    args = [*run_args(table, cfg), "--out", out]
    proc = subprocess.Popen(
        [sys.executable, "-m", "jaxsel.train", "--no-progress", *map(str, args)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ckpt = out / "checkpoints"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if ckpt.exists() and any(p.name.isdigit() for p in ckpt.iterdir()):
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    assert not (out / "mask.json").exists()
    res = subprocess.run(
        [sys.executable, "-m", "jaxsel.train", "--no-progress", *map(str, args), "--resume"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    a = json.loads((finished / "mask.json").read_text())
    b = json.loads((out / "mask.json").read_text())
    for key in ("selected", "mask", "feature_scores", "metrics", "reward", "agents"):
        assert a[key] == b[key], key


def test_corrupt_newest_checkpoint_falls_back(files, finished, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(finished, out)
    steps = sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    for root, _, fs in os.walk(out / "checkpoints" / str(steps[-1])):
        for f in fs:
            with open(os.path.join(root, f), "wb") as fh:
                fh.write(b"\x00garbage")
    d, table, cfg = files
    res = train(
        *run_args(table, cfg),
        "--out",
        out,
        "--resume",
    )
    assert "skipped unreadable checkpoint" in res.stderr
    assert (
        json.loads((out / "mask.json").read_text())["selected"]
        == load_mask(finished / "mask.json")["selected"]
    )


def test_same_seed_same_mask_json(files, finished, tmp_path):
    d, table, cfg = files
    out = tmp_path / "again"
    train(*run_args(table, cfg), "--out", out)
    a = json.loads((finished / "mask.json").read_text())
    b = json.loads((out / "mask.json").read_text())
    a_prov, b_prov = a.pop("provenance"), b.pop("provenance")
    assert a == b
    for volatile in ("created", "wall_clock_s", "rf_seconds", "polish_seconds"):
        a_prov.pop(volatile), b_prov.pop(volatile)
    assert a_prov == b_prov


def test_cli_refusals(files, tmp_path):
    """Exit code 2 and one line that names the problem (a usage error too, pointing at
    --help); ``python -m jaxsel.train`` in a process of its own, then ``main`` in this one."""
    d, table, cfg = files
    out = tmp_path / "o"
    args = ["--data", table, "--config", cfg, "--out", out]
    cmd = [sys.executable, "-m", "jaxsel.train", *map(str, args), "--bogus"]
    by_process = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    for res, message in (
        (by_process, "python -m jaxsel.train: error: unrecognized arguments: --bogus; see --help"),
        (train(*args, "--devices", "64", check=False), "--devices 64: 1 device(s) visible"),
    ):
        assert res.returncode == 2
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], res.stderr
        assert not (out / "mask.json").exists()


def test_out_folder_of_another_run_is_refused(files, finished):
    d, table, cfg = files
    before = (finished / "mask.json").read_bytes()
    res = train(
        *run_args(table, cfg),
        "--out",
        finished,
        "--seed",
        "5",
        check=False,
    )
    assert res.returncode == 2 and "holds another run" in res.stderr
    assert (finished / "mask.json").read_bytes() == before


@pytest.mark.slow  # two runs, ~12 s on 2 cores (the rule itself: the test below); -m slow
def test_a_run_too_short_for_checkpoints_writes_none_and_a_resume_starts_over(files, tmp_path):
    """``checkpoint_every = "auto"`` (the default): a run whose training ends within
    ``CHECKPOINT_AFTER_S`` writes no checkpoint folder; ``--resume`` there starts over, with
    one line saying so, and selects as the run did."""
    d, table, _ = files
    cfg = tmp_path / "auto.toml"
    cfg.write_text((d / "tiny.toml").read_text().replace("checkpoint_every = 1", ""))
    out = tmp_path / "short"
    train(*run_args(table, cfg), "--out", out)
    assert not (out / "checkpoints").exists()
    first = load_mask(out / "mask.json")["selected"]
    again = train(*run_args(table, cfg), "--out", out, "--resume")
    assert (
        "holds this run but no finished checkpoint" in again.stderr
        and "starts over" in again.stderr
    )
    assert load_mask(out / "mask.json")["selected"] == first


def test_the_auto_checkpoint_rule_waits_for_the_training_time(monkeypatch):
    from jaxsel.agents.config import TrainConfig
    from jaxsel.run import training

    due = training._checkpoint_rule(TrainConfig(), resumed=False)
    assert not due(0, False) and not due(7, True)  # well within 30 s: none, not even the last
    assert training._checkpoint_rule(TrainConfig(), resumed=True)(0, False)
    monkeypatch.setattr(training, "CHECKPOINT_AFTER_S", 0.0)
    assert training._checkpoint_rule(TrainConfig(), resumed=False)(0, False)
    every = training._checkpoint_rule(TrainConfig(checkpoint_every=3), resumed=False)
    assert [c for c in range(8) if every(c, c == 7)] == [2, 5, 7]


def test_resume_without_checkpoint_is_refused(files, tmp_path):
    d, table, cfg = files
    res = train(
        "--data", table, "--config", cfg, "--out", tmp_path / "empty", "--resume", check=False
    )
    assert res.returncode == 2 and "no checkpoint" in res.stderr


def test_config_file_sets_reward_rows_and_selection(tmp_path):
    """Every section of the resolved config in mask.json can be set from the TOML; flags win."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        "[reward_rows]\nrf_max_fit_rows = 9000\nshrinkage = 0.5\n"
        "[selection]\nselection_starts = 4\nverify_top = 3\npolish_fits = 7\nconstant_columns = 'error'\n"
    )
    parse = train_cli.build_parser().parse_args
    spec = train_cli.spec_from_args(parse(["--config", str(cfg), "--seed", "5"]))
    assert (spec.reward_config.rf_max_fit_rows, spec.reward_config.shrinkage) == (9000, 0.5)
    assert spec.reward_config.seed == 5
    sel = spec.selection
    assert (sel.selection_starts, sel.verify_top, sel.polish_fits) == (4, 3, 7)
    assert spec.resolved()["selection"] == {
        "selection_starts": 4,
        "verify_top": 3,
        "polish_fits": 7,
        "constant_columns": "error",
        "screen": "auto",
        "size_tolerance": 1.0,
        "max_loss": 0.01,
    }
    flags = ["--polish-fits", "2", "--constant-columns", "drop"]
    spec = train_cli.spec_from_args(parse(["--config", str(cfg), *flags]))
    assert (spec.selection.polish_fits, spec.selection.constant_columns) == (2, "drop")
    default = train_cli.spec_from_args(parse([]))
    assert default.selection.polish_fits == SelectionConfig.polish_fits
    cfg.write_text("[selection]\nstarts = 4\n")  # the key's former name: read, with a warning
    with pytest.warns(FutureWarning, match="selection key starts is now selection_starts"):
        spec = train_cli.spec_from_args(parse(["--config", str(cfg)]))
    assert spec.selection.selection_starts == 4


@pytest.mark.slow  # a CLI run of its own, ~90 s on 2 cores; the signal reader's tests run by default
def test_train_on_a_raw_signal_log(files, tmp_path, capsys):
    """``--signals``: a 3-axis log becomes its magnitude's 17 + 6 features; the run writes a
    valid mask over them and picks the informative one among them."""
    d, _, cfg = files
    rng = np.random.default_rng(0)
    n_runs, n = 4, 3200  # samples per run: 100 slices of 32
    label = np.tile(np.repeat(["calm", "shaky"], 320), n // 640)  # 10-slice stretches
    path = tmp_path / "log.csv"
    with open(path, "w") as f:
        f.write("run,label,ax,ay,az\n")
        for r in range(n_runs):
            shaky = label == "shaky"
            az = 9.81 + rng.normal(0, 1, n) * np.where(shaky, 3.0, 1.0)
            for i in range(n):
                ax, ay = rng.normal(0, 0.1, 2)
                f.write(f"{r},{label[i]},{ax:.4f},{ay:.4f},{az[i]:.4f}\n")
    out = tmp_path / "run"
    train_cli.main(["--signals", str(path), "--sample-rate", "100", "--split", "run",
                    "--config", str(cfg), "--polish-fits", "0", "--out", str(out),
                    "--no-progress"])  # fmt: skip
    doc = load_mask(out / "mask.json")
    assert len(doc["feature_names"]) == 23 and "noise_random_gaussian" in doc["feature_names"]
    assert doc["config"]["dataset_meta"]["source"] == "signals"
    assert doc["selected"] and "selected" in capsys.readouterr().out
    # The label changes the signal's spread: a spread feature is chosen, no noise feature.
    assert {"std", "l2_norm", "energy", "total_power", "max_psd", "max", "min"} & set(
        doc["selected"]
    )
    assert not any(name.startswith("noise_") for name in doc["selected"])


@pytest.mark.parametrize("argv", [["--help"], ["--frobnicate"]])
def test_help_and_a_usage_error_answer_before_jax_and_scikit_learn(argv):
    """The parser's own work imports neither (their import is most of a second each):
    ``--help`` and a usage error answer at once (``benchmarks/bench_startup.py``)."""
    probe = (
        "import sys\n"
        "from jaxsel.cli import train\n"
        "try:\n"
        f"    train.main({argv!r})\n"
        "except SystemExit as e:\n"
        "    code = e.code\n"
        "heavy = sorted(m for m in ('jax', 'sklearn', 'scipy', 'flax') if m in sys.modules)\n"
        "print(code, heavy, file=sys.stderr)\n"
    )
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert res.stderr.strip().splitlines()[-1] == f"{0 if argv == ['--help'] else 2} []"


def test_a_terminal_hears_from_a_run_at_once_and_a_pipe_keeps_one_line_errors(tmp_path, capsys):
    """On a terminal the run names each stage before JAX is imported; on a pipe (or with
    ``--no-progress``) a refusal is the error line alone."""
    import io

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    argv = ["--data", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "o")]
    terminal = Terminal()
    with pytest.raises(SystemExit), contextlib.redirect_stderr(terminal):
        train_cli.main(argv)
    lines = terminal.getvalue().splitlines()
    assert lines[0].startswith("loading JAX and scikit-learn … ") and lines[0].endswith(" s")
    assert lines[1].startswith("reading the data … ")
    assert lines[-1].startswith("error: ") and "missing.csv" in lines[-1]
    capsys.readouterr()
    with pytest.raises(SystemExit):
        train_cli.main(argv)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ")
