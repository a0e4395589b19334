"""Bad input across the CLIs and the Python API: one line naming the problem, exit code 2 from
a CLI, and no output file left behind."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from jaxsel import data
from jaxsel.cli import apply as apply_cli
from jaxsel.cli import train as train_cli
from jaxsel.errors import JaxselError
from jaxsel.io.export import load_mask

from .conftest import xor_table


def table_csv(path, n=300, mutate=None):
    X, y = xor_table(n)
    rows = [
        [f"{v:.4f}" for v in x] + ["ab"[t], str(i // 50)]
        for i, (x, t) in enumerate(zip(X, y, strict=True))
    ]
    if mutate:
        mutate(rows)
    path.write_text("f0,f1,f2,f3,label,run\n" + "".join(",".join(r) + "\n" for r in rows))
    return path


MAX_LINE = 300  # characters: a message longer than this is not read


@pytest.fixture(autouse=True)
def _short_lines(request):
    """Every output line a test here reads (``capsys.readouterr``) is at most ``MAX_LINE``."""
    if "capsys" not in request.fixturenames:
        yield
        return
    capsys = request.getfixturevalue("capsys")
    read = capsys.readouterr

    def checked():
        got = read()
        long = [x for x in (got.out + got.err).splitlines() if len(x) > MAX_LINE]
        assert not long, f"a {len(long[0])}-character line: {long[0][:200]}…"
        return got

    capsys.readouterr = checked
    yield


def run_cli(main, argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(list(map(str, argv)))
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2
    return err


def one_line(err):
    lines = err.splitlines()
    return lines[0] if len(lines) == 1 else pytest.fail(err)


TABLE_CASES = {
    "nan": (lambda r: r[5].__setitem__(1, "nan"), "NaN"),
    "inf": (lambda r: r[7].__setitem__(2, "inf"), "NaN or inf"),
    "non-numeric": (
        lambda r: r[9].__setitem__(0, "abc"),
        "non-numeric value: 'abc' (data row 10)",
    ),
    "empty": (
        lambda r: r[5].__setitem__(1, ""),
        "holds an empty cell (data row 6)",
    ),
    "one class": (lambda r: [x.__setitem__(4, "a") for x in r], "only one class"),
    "truncated": (lambda r: r[-1].__delitem__(slice(3, None)), "truncated or ragged"),
}


@pytest.mark.parametrize("case", list(TABLE_CASES))
def test_bad_table_cli(case, tmp_path, capsys):
    mutate, message = TABLE_CASES[case]
    path = table_csv(tmp_path / "t.csv", mutate=mutate)
    out = tmp_path / "out"
    err = run_cli(
        train_cli.main, ["--data", path, "--group", "run", "--out", out, "--no-progress"], capsys
    )
    assert message in one_line(err)
    assert not out.exists()


def test_constant_column_refused_when_asked(tmp_path, capsys):
    """``--constant-columns error`` refuses a flat column (by default the run leaves it out:
    ``test_cli.py``), and so does a table of nothing but flat columns."""
    for mutate, message in (
        (lambda r: [x.__setitem__(3, "1.0") for x in r], "'f3' is constant on the training rows"),
        (lambda r: [x.__setitem__(j, "1.0") for x in r for j in range(4)], "every feature"),
    ):
        path = table_csv(tmp_path / "t.csv", mutate=mutate)
        out = tmp_path / "out"
        argv = ["--data", path, "--group", "run", "--out", out, "--constant-columns", "error"]
        assert message in one_line(run_cli(train_cli.main, [*argv, "--no-progress"], capsys))
        assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--target", "nope"], "target column 'nope'"),
        (["--group", "nope"], "group column 'nope'"),
        (["--grid", "lr=1e-3,x"], "must be numbers"),
        (["--grid", "momentum=0.9"], "unknown grid parameter"),
        (["--test-size", "1.5"], "--test-size"),
        (["--num-envs", "0"], "--num-envs must be at least 1, got 0"),
        (["--polish-fits", "-1"], "--polish-fits must be an integer ≥ 0, got -1"),
        (["--resume"], "no checkpoint"),
        (["--conditions", "1+2"], "--conditions applies only"),
        (["--run-column", "run"], "--run-column applies only to --signals, not --data FILE"),
        (["--signals", "log.csv"], "give --data FILE or --signals, not both"),
        (["--seed", "-1"], "--seed must be a non-negative integer"),
        (["--seeds", "0,1,0"], "--seeds repeats 0"),
        (["--grid", "lr=1e-3", "lr=1e-2"], "grid parameter 'lr' is given twice"),
        (["--grid", "clip=0.2,0.2"], "repeat a value"),
        (
            ["--grid", "clip=0.2,1.5"],
            "ppo clip_eps (--clip, grid clip) must lie in (0, 1), got 1.5",
        ),
        (["--grid", "gamma=1.5"], "ppo gamma (--gamma, grid gamma) must lie in (0, 1]"),
        (["--lr", "-1"], "--lr must lie in (0, ∞), got -1"),
        (["--lr", "nan"], "got nan"),
        (["--ent-coef", "-0.1"], "must lie in [0, ∞)"),
        (["--devices", "0"], "--devices must be at least 1, got 0"),
        (["--k", "0"], "--k must be an integer ≥ 1, got 0"),
        (["--keep-features", "nope"], "--keep-features: 'nope' is not a feature column"),
        (["--keep-features", "f0,f0"], "--keep-features repeats 'f0'"),
        (["--keep-features", ","], "--keep-features needs at least one value"),
        (["--k", "1", "--keep-features", "f0,f1"], "--k 1 is fewer than the 2 features"),
        (["--front", "--front-polish-fits", "-1"], "--front-polish-fits must be an integer ≥ 0"),
        (
            ["--front-polish-fits", "4"],
            "--front-polish-fits polishes a front's points: add --front",
        ),
        (["--k", "6"], "--k must lie in 1..5 (the feature columns searched), got 6"),
        (["--k", "2", "--front"], "--k selects one subset of k features"),
        (["--k", "2", "--grid", "count=0,0.01"], "--k selects one subset of k features"),
        (["--front", "--grid", "count=0,0.01"], "give them once"),
        (["--front-lambdas", "0.01"], "at least two distinct values"),
        (["--front-lambdas", "0,-0.01"], "--front-lambdas must be non-negative numbers"),
        (["--front-lambdas", "0,x"], "--front-lambdas must be comma-separated numbers"),
        (
            ["--grid", "count=-1"],
            "reward count_penalty (--count-penalty, grid count, --front-lambdas) must lie",
        ),
        (["--stability", "1"], "--stability must be 0 (off) or an integer ≥ 2, got 1"),
        (["--judge", "nowhere_pkg:Tree"], "judge nowhere_pkg:Tree: cannot import nowhere_pkg"),
        (["--judge", "sklearn.tree:Nope"], "judge sklearn.tree:Nope: sklearn.tree has no class"),
        (["--judge", "ExtraTreesClassifier"], "judge must be 'rf' or module:Class"),
        (["--judge", "sklearn.linear_model:Ridge"], "is not a classifier"),
        (["--judge", "collections:OrderedDict"], "has no fit(); it must be a scikit-learn"),
        (
            ["--judge", "sklearn.tree:DecisionTreeClassifier", "--judge-params", '{"depth": 3}'],
            "bad judge_params",
        ),
        (
            ["--judge", "sklearn.tree:DecisionTreeClassifier", "--judge-params", "[3]"],
            "JSON object",
        ),
        (["--judge-params", "{bad"], "--judge-params is not valid JSON"),
        (["--judge-params", '{"max_depth": 3}'], "the default forest is sized by rf_trees"),
    ],
)
def test_bad_train_options(argv, message, tmp_path, capsys):
    path = table_csv(tmp_path / "t.csv")
    out = tmp_path / "out"
    err = run_cli(train_cli.main, ["--data", path, "--out", out, "--no-progress", *argv], capsys)
    assert message in one_line(err)
    assert not (out / "mask.json").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--target", "y"], "--target applies only to --data FILE or --signals, not --data robot"),
        (["--group", "run"], "--group applies only to --data FILE, not --data robot"),
        (["--sample-rate", "100"], "--sample-rate applies only to --signals"),
        (["--channels", "ax"], "--channels applies only to --signals"),
    ],
)
def test_options_of_another_data_source_are_refused(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    err = run_cli(train_cli.main, ["--out", out, "--no-progress", *argv], capsys)
    assert message in one_line(err)
    assert not out.exists()


def test_missing_and_empty_files(tmp_path, capsys):
    err = run_cli(
        train_cli.main, ["--data", tmp_path / "nope.csv", "--out", tmp_path / "o"], capsys
    )
    assert "file not found" in err
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    assert "is empty" in run_cli(train_cli.main, ["--data", empty, "--out", tmp_path / "o"], capsys)
    header = tmp_path / "header.csv"
    header.write_text("a,b,label\n")
    assert "no data rows" in run_cli(
        train_cli.main, ["--data", header, "--out", tmp_path / "o"], capsys
    )
    npz = tmp_path / "broken.npz"
    npz.write_bytes(b"PK\x03\x04 truncated")
    assert "cannot read" in run_cli(
        train_cli.main, ["--data", npz, "--out", tmp_path / "o"], capsys
    )


def test_fewer_rows_than_classes(tmp_path, capsys):
    path = tmp_path / "t.csv"
    path.write_text("f0,label\n1,a\n2,b\n3,c\n")
    assert "too few" in run_cli(train_cli.main, ["--data", path, "--out", tmp_path / "o"], capsys)


def test_many_classes_are_counted_not_listed(tmp_path, capsys):
    """200 classes among 300 rows: the count and the classes with the fewest rows."""
    path = tmp_path / "t.csv"
    rows = "".join(f"{i * 0.1:.1f},{i * 0.7 % 3:.1f},c{i % 200}\n" for i in range(300))
    path.write_text("f0,f1,label\n" + rows)
    err = one_line(run_cli(train_cli.main, ["--data", path, "--out", tmp_path / "o"], capsys))
    assert "200 classes, the fewest rows: c100: 1" in err and "… and 192 more" in err


def test_bad_config_file(tmp_path, capsys):
    path = table_csv(tmp_path / "t.csv")
    cfg = tmp_path / "c.toml"
    cfg.write_text("[train]\nnum_envz = 3\n")
    assert "unknown key(s) in [train]: num_envz" in run_cli(
        train_cli.main, ["--data", path, "--config", cfg, "--out", tmp_path / "o"], capsys
    )
    cfg.write_text("[train\n")
    assert "not valid TOML" in run_cli(
        train_cli.main, ["--data", path, "--config", cfg, "--out", tmp_path / "o"], capsys
    )


def test_out_folder_with_foreign_files(tmp_path, capsys):
    path = table_csv(tmp_path / "t.csv")
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert "holds no jaxsel run" in run_cli(train_cli.main, ["--data", path, "--out", out], capsys)
    assert (out / "notes.txt").read_text() == "mine"


def test_signals_bad_input(tmp_path, capsys):
    log = tmp_path / "log.csv"
    log.write_text(
        "run,label,ax,ay,az\n" + "".join(f"0,{'ab'[i % 2]},{i},{i},{i}\n" for i in range(20))
    )
    assert "--sample-rate" in run_cli(
        train_cli.main, ["--signals", log, "--out", tmp_path / "o"], capsys
    )
    assert "fewer than one slice" in run_cli(
        train_cli.main, ["--signals", log, "--sample-rate", "100", "--out", tmp_path / "o"], capsys
    )
    with pytest.raises(JaxselError, match="label column 'lab'"):
        data.load_signals(log, label="lab", sample_rate_hz=100)


@pytest.fixture()
def mask_file(tmp_path):
    doc = {
        "schema_version": 1,
        "feature_names": ["f0", "f1"],
        "mask": [True, False],
        "selected": ["f0"],
        "selected_indices": [0],
        "feature_scores": {"f0": 0.1, "f1": None},
        "metrics": {
            k: {"accuracy": 1, "precision": 1, "recall": 1, "f1": 1}
            for k in ("rf_test", "rf_validation", "proxy_validation")
        },
        "reward": {
            "rf": {"total": 1, "classification": 1, "n_features": 1, "correlation": 0},
            "proxy": {"total": 1, "classification": 1, "n_features": 1, "correlation": 0},
            "weights": {},
        },
        "config": {},
        "dataset": {"sha256": "0" * 64, "shape": [10, 2], "classes": ["a", "b"]},
        "provenance": {
            "jaxsel_version": "0",
            "jax_version": "0",
            "seed": 0,
            "created": "now",
            "wall_clock_s": 1.0,
        },
    }
    path = tmp_path / "mask.json"
    path.write_text(json.dumps(doc))
    assert load_mask(path)["selected"] == ["f0"]
    return path, doc


def test_mask_json_corrupt_version_and_content(mask_file, tmp_path):
    path, doc = mask_file
    path.write_text(json.dumps(doc)[:-20])
    with pytest.raises(JaxselError, match="not valid JSON"):
        load_mask(path)
    path.write_text(json.dumps(doc | {"schema_version": 3}))
    with pytest.raises(JaxselError, match="schema_version 3; this jaxsel reads versions 1, 2"):
        load_mask(path)
    point = {"count_penalty": [0.0], "k": 1, "selected": ["f0"]}
    point |= {k: doc["metrics"]["rf_test"] for k in ("rf_validation", "rf_test")}
    path.write_text(json.dumps(doc | {"front": [point]}))  # a front is version 2's
    with pytest.raises(JaxselError, match="not a valid jaxsel mask"):
        load_mask(path)
    path.write_text(json.dumps(doc | {"schema_version": 2, "front": [point]}))
    assert load_mask(path)["front"] == [point]
    path.write_text(json.dumps(doc | {"schema_version": 2, "front": [point | {"k": -1}]}))
    with pytest.raises(JaxselError, match="at front/0/k"):
        load_mask(path)
    path.write_text(json.dumps(doc | {"selected": ["f1"]}))
    with pytest.raises(JaxselError, match="'selected' does not match"):
        load_mask(path)
    path.write_text(json.dumps(doc | {"mask": "yes"}))
    with pytest.raises(JaxselError, match="at mask"):
        load_mask(path)


def test_apply_refuses_mismatched_table(mask_file, tmp_path, capsys):
    path, _ = mask_file
    data_csv = tmp_path / "x.csv"
    data_csv.write_text("f0,g1\n1,2\n")
    out = tmp_path / "y.csv"
    err = run_cli(apply_cli.main, ["--mask", path, "--data", data_csv, "--out", out], capsys)
    assert "lacks 1 of the mask's features: f1" in err and not out.exists()
    data_csv.write_text("f0,f1,extra\n1,2,3\n")
    err = run_cli(apply_cli.main, ["--mask", path, "--data", data_csv, "--out", out], capsys)
    assert "does not know: extra" in err and not out.exists()
    err = run_cli(
        apply_cli.main,
        ["--mask", path, "--data", data_csv, "--out", out, "--keep", "nosuch"],
        capsys,
    )
    assert "error: --keep names column(s) not in the table: nosuch" in err and not out.exists()
    err = run_cli(
        apply_cli.main, ["--mask", tmp_path / "none.json", "--data", data_csv, "--out", out], capsys
    )
    assert "mask file not found" in err
    data_csv.write_text("f0,f1\n1,2\n")
    err = run_cli(
        apply_cli.main, ["--mask", path, "--data", data_csv, "--out", out, "--k", "1"], capsys
    )
    assert "error: --k: mask file" in err  # the library's parameter k, named as the flag
    assert err.endswith("has no front (it was not trained with a front)")
    assert not out.exists()


def test_all_checkpoints_corrupt(tmp_path):
    from jaxsel.io.checkpoint import Checkpoints

    ck = Checkpoints(tmp_path / "ck", keep=2)
    ck.save(1, {"a": np.zeros(3)}, {"chunk": 1})
    for f in (tmp_path / "ck" / "1").rglob("*"):
        if f.is_file():
            f.write_bytes(b"junk")
    with pytest.raises(JaxselError, match="could be restored"):
        Checkpoints(tmp_path / "ck").restore_latest({"a": np.zeros(3)})


def test_a_checkpoint_the_disk_has_no_room_for_is_refused_before_orbax_writes(
    tmp_path, monkeypatch
):
    """The free space is checked against the largest finished checkpoint before a save: too
    little, and nothing is written, the last finished one kept, the message names it."""
    import collections
    import shutil

    from jaxsel.errors import StorageError
    from jaxsel.io import checkpoint

    ck = checkpoint.Checkpoints(tmp_path / "ck", keep=3)
    ck.save(1, {"a": np.zeros(1000)}, {"chunk": 1})
    size = checkpoint._bytes_under(tmp_path / "ck" / "1")
    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda _: usage(0, 0, size))  # not 1.5× of it
    with pytest.raises(StorageError, match=r"checkpoint 2 in .*; checkpoint 1 is kept"):
        ck.save(2, {"a": np.ones(1000)}, {"chunk": 2})
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == ["1"]
    fresh = checkpoint.Checkpoints(tmp_path / "new")
    with pytest.raises(StorageError, match=r"no checkpoint was finished"):
        fresh.save(1, {"a": np.ones(10**6)}, {"chunk": 1})  # 8 MB of state, a few kB free
    assert not (tmp_path / "new").exists()
    monkeypatch.setattr(shutil, "disk_usage", lambda _: usage(0, 0, 10 * size + (1 << 20)))
    ck.save(2, {"a": np.ones(1000)}, {"chunk": 2})
    assert checkpoint.finished_steps(tmp_path / "ck") == [2, 1]


def test_a_full_disk_keeps_the_last_checkpoint_and_says_so_in_one_line(tmp_path, capsys):
    """A checkpoint that cannot be written for lack of space: its unfinished folder removed,
    the last finished one kept (and restorable), one line naming the folder, exit code 1."""
    import errno

    from jaxsel.cli.common import cli_main
    from jaxsel.errors import StorageError
    from jaxsel.io.checkpoint import Checkpoints

    ck = Checkpoints(tmp_path / "ck", keep=2)
    ck.save(1, {"a": np.zeros(3)}, {"chunk": 1})

    def full(step, *args, **kwargs):
        (tmp_path / "ck" / f"{step}.orbax-checkpoint-tmp-7").mkdir()
        raise RuntimeError("writer failed") from OSError(errno.ENOSPC, "No space left")

    ck.manager.save = full
    with pytest.raises(StorageError, match=r"no space left on the device for checkpoint 2 in"):
        ck.save(2, {"a": np.ones(3)}, {"chunk": 2})
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == ["1"]
    step, state, _ = Checkpoints(tmp_path / "ck").restore_latest({"a": np.zeros(3)})
    assert step == 1 and not state["a"].any()

    @cli_main
    def writes(argv):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "mask.json"))

    with pytest.raises(SystemExit) as exc:
        writes([])
    assert exc.value.code == 1
    assert (
        capsys.readouterr().err
        == f"error: no space left on the device writing {tmp_path / 'mask.json'}\n"
    )


def test_selector_rejects_bad_arrays():
    from jaxsel import PPOSelector

    sel = PPOSelector(total_steps=64, num_envs=8, num_steps=4)
    with pytest.raises(ValueError, match="2D"):
        sel.fit(np.arange(10.0), np.arange(10) % 2)
    X = np.random.default_rng(0).standard_normal((40, 3))
    X[3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        sel.fit(X, np.arange(40) % 2)
    with pytest.raises(ValueError, match="class"):
        sel.fit(np.random.default_rng(0).standard_normal((40, 3)), np.zeros(40))
    with pytest.raises(ValueError, match="'random_state' parameter of PPOSelector"):
        PPOSelector(total_steps=64, num_envs=8, num_steps=4, random_state=-1).fit(
            np.random.default_rng(0).standard_normal((40, 3)), np.arange(40) % 2
        )
    with pytest.raises(
        ValueError,
        match=r"'clip' parameter of PPOSelector must be a float in the range \(0.0, 1.0\)",
    ):
        PPOSelector(total_steps=64, num_envs=8, num_steps=4, clip=1.5).fit(
            np.random.default_rng(0).standard_normal((40, 3)), np.arange(40) % 2
        )


@pytest.mark.parametrize(
    "text, message",
    [
        ("[reward_rows]\nval_fraction = 1.5\n", "reward_rows val_fraction must lie in (0, 1)"),
        ("[reward_rows]\nrf_trees = 0\n", "reward_rows rf_trees must be a positive integer"),
        ('[reward_rows]\nsoft_map = "yes"\n', "reward_rows soft_map must be true or false"),
        ("[reward_rows]\nseed = 3\n", "unknown key(s) in [reward_rows]: seed"),
        ("[selection]\npolish_fits = -1\n", "selection polish_fits must be an integer ≥ 0"),
        ("[selection]\nverify_top = 2.5\n", "selection verify_top must be an integer ≥ 1"),
        ("[selection]\nkeep_features = 'f0'\n", "selection keep_features must be a list of"),
        ('[ppo]\nlr = "fast"\n', "[ppo] lr must be a number, got 'fast'"),
        ('[train]\nhidden = "64"\n', "train hidden must be a list of layer sizes, got '64'"),
        ("[train]\nnum_envs = 2.5\n", "train num_envs must be an integer, got 2.5"),
        ("[train]\nanneal_lr = 1\n", "train anneal_lr must be true or false, got 1"),
        ('[reward]\ncount_penalty = "x"\n', "reward count_penalty must be a non-negative number"),
        ("[reward]\ncorr_penalty = -1\n", "reward corr_penalty must be a non-negative number"),
        ("[reward]\nmetric_weights = [1, 0]\n", "reward metric_weights must be 4 non-negative"),
        ("[ppo]\ngae_lambda = 1.5\n", "ppo gae_lambda must lie in [0, 1], got 1.5"),
    ],
)
def test_bad_reward_rows_and_selection_sections(tmp_path, capsys, text, message):
    path = table_csv(tmp_path / "t.csv")
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    err = run_cli(
        train_cli.main, ["--data", path, "--config", cfg, "--out", tmp_path / "o"], capsys
    )
    assert message in err
    assert not (tmp_path / "o").exists()


def test_unwritable_output_is_refused_before_any_work(tmp_path, capsys):
    from jaxsel.cli import baselines

    blocker = tmp_path / "file"
    blocker.write_text("x")
    argv = ["--method", "skb", "--out"]
    err = run_cli(baselines.main, [*argv, blocker / "m.json"], capsys)
    assert f"cannot write {blocker / 'm.json'}: {blocker} is not a folder" in one_line(err)
    (tmp_path / "dir.json").mkdir()
    err = run_cli(baselines.main, [*argv, tmp_path / "dir.json"], capsys)
    assert "it is a folder" in one_line(err)
    assert blocker.read_text() == "x"


def test_seed_lists_are_checked():
    from jaxsel.cli.parsers import parse_seeds

    assert parse_seeds("2, 0,1") == [2, 0, 1]
    for text, message in (("0,1,0", "repeats 0"), ("1,-1", "non-negative"), (",", "is empty")):
        with pytest.raises(JaxselError, match=message):
            parse_seeds(text)


def test_simulate_refuses_a_negative_seed_and_an_unwritable_out(tmp_path, capsys):
    from jaxsel.cli import simulate

    out = tmp_path / "s.npz"
    err = run_cli(simulate.main, ["--out", out, "--seed", "-1"], capsys)
    assert "--seed must be a non-negative integer, got -1" in one_line(err)
    assert "it is a folder" in one_line(run_cli(simulate.main, ["--out", tmp_path], capsys))
    assert not out.exists()


@pytest.mark.parametrize(
    ("groups", "argv", "message"),
    [
        ({"a": ["f0", "f1"], "b": ["f1"]}, [], "feature groups: 'f1' is in 'a' and 'b'"),
        ({"a": ["f0", "nope"]}, [], "feature group 'a': 'nope' is not a feature column"),
        ({"a": ["f0", "f1"]}, ["--keep-features", "f0"], "keeps part of feature group 'a'"),
        ({"a": ["f0", "f1"]}, ["--k", "5"], "--k must lie in 1..4 (the groups searched), got 5"),
        ({"a": ["f0", "f1", "f2", "f3", "run"]}, [], "fewer than 2 groups"),
        (None, ["--groups", "prefix"], "--groups 'prefix' needs columns named '<signal>_"),
        (None, ["--groups", "nowhere.json"], "'nowhere.json' is neither 'prefix' nor a JSON"),
        (None, ["--count-by", "features"], "--count-by says what the count penalty counts"),
    ],
)
def test_bad_feature_groups(groups, argv, message, tmp_path, capsys):
    path = table_csv(tmp_path / "t.csv")
    if groups is not None:
        (tmp_path / "g.json").write_text(json.dumps(groups))
        argv = ["--groups", tmp_path / "g.json", *argv]
    out = tmp_path / "out"
    err = run_cli(train_cli.main, ["--data", path, "--out", out, "--no-progress", *argv], capsys)
    assert message in one_line(err)
    assert not out.exists()


@pytest.mark.parametrize("command", ["train", "baselines", "simulate"])
def test_an_unwritable_out_is_one_line_and_leaves_nothing(command, tmp_path, monkeypatch, capsys):
    """A read-only mount (or a folder that refuses new files, as root meets one): one line,
    exit code 2, nothing written. The mount is played by making every file creation in the
    folder fail as the OS would."""
    import errno
    import tempfile

    from jaxsel.cli import baselines as baselines_cli
    from jaxsel.cli import simulate as simulate_cli

    locked = tmp_path / "locked"
    locked.mkdir()
    real = tempfile.TemporaryFile

    def refusing(*args, dir=None, **kw):
        if dir is not None and Path(dir) == locked:
            raise OSError(errno.EROFS, "Read-only file system")
        return real(*args, dir=dir, **kw)

    monkeypatch.setattr(tempfile, "TemporaryFile", refusing)
    main, out, expected = {
        "train": (train_cli.main, locked / "run", "--out"),
        "baselines": (baselines_cli.main, locked / "rfe", "cannot write"),
        "simulate": (simulate_cli.main, locked / "robot.npz", "cannot write"),
    }[command]
    extra = ["--method", "rfe", "--k", "2"] if command == "baselines" else []
    err = one_line(run_cli(main, [*extra, "--out", out], capsys))
    assert err.startswith("error: " + expected) and "read-only file system" in err, err
    assert list(locked.iterdir()) == []


def test_baselines_write_a_folder_as_train_does(tmp_path, monkeypatch, capsys):
    from jaxsel.cli import baselines as baselines_cli

    table = table_csv(tmp_path / "t.csv")
    monkeypatch.chdir(tmp_path)
    args = ["--method", "skb", "--k", "2", "--data", table, "--group", "run"]
    baselines_cli.main(list(map(str, args)))
    in_folder = load_mask(tmp_path / "runs" / "skb" / "mask.json")
    assert len(in_folder["selected"]) == 2
    baselines_cli.main(list(map(str, [*args, "--out", tmp_path / "m.json"])))
    assert load_mask(tmp_path / "m.json")["selected"] == in_folder["selected"]


def test_a_missing_target_names_the_near_matches_and_every_column(tmp_path):
    names = [f"feature_{i}" for i in range(14)] + ["target"]
    path = tmp_path / "t.csv"
    path.write_text(",".join(names) + "\n" + ",".join(["1"] * 15) + "\n")
    with pytest.raises(JaxselError) as err:
        data.load_table(path)  # target="label"
    message = str(err.value)
    assert "did you mean 'target'?" in message
    assert "feature_11, … and 3 more)" in message
    with pytest.raises(JaxselError, match="did you mean 'feature_1' or"):
        data.load_table(path, target="featur_1")
