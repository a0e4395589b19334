"""Device layouts: one run on one device, on two devices and over two processes on 127.0.0.1
selects the same; a killed process stops the other at once, ``--resume`` on both, and the
refusals of a bad cluster."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from jaxsel.cli import launch
from jaxsel.cli import train as train_cli

from .test_cli import table_and_config

GRID = ["--grid", "lr=1e-3,3e-3", "--seeds", "0,1"]  # 4 agents, 2 per process


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return table_and_config(tmp_path_factory.mktemp("dist"), chunks=4)


def args_for(files, out) -> list[str]:
    d, table, cfg = files
    return [
        "--data", str(table), "--target", "label", "--group", "run", "--config", str(cfg),
        "--polish-fits", "8", "--no-progress", *GRID, "--out", str(d / out),
    ]  # fmt: skip


def env() -> dict:
    return {**os.environ, "JAX_PLATFORMS": "cpu"}


def run(cmd, check=True, timeout=600):
    res = subprocess.run(
        [sys.executable, "-m", *cmd], capture_output=True, text=True, timeout=timeout, env=env()
    )
    if check:
        assert res.returncode == 0, res.stderr[-3000:]
    return res


def mask_doc(files, out) -> dict:
    return json.loads((files[0] / out / "mask.json").read_text())


@pytest.fixture(scope="module")
def one_process(files):
    run(["jaxsel.train", *args_for(files, "one")])
    return mask_doc(files, "one")


def same_selection(a: dict, b: dict) -> None:
    assert a["selected"] == b["selected"]
    assert a["mask"] == b["mask"]
    for x, y in zip(a["agents"], b["agents"], strict=True):
        assert (x["selected"], x["rf_reward"], x["hyperparams"]) == (
            y["selected"],
            y["rf_reward"],
            y["hyperparams"],
        )
    assert a["reward"]["rf"] == b["reward"]["rf"]
    assert a["metrics"] == b["metrics"]  # the verdicts travel bit for bit


# 4 agents on the 1 kg data, short and with a small forest: a run ~27 s on 2 cores (65 s at
# 10,240 steps and 100 trees); the four agents still end on different subsets.
ROBOT = [
    "--conditions", "1", "--grid", "lr=1e-3,3e-3", "--seeds", "0,1", "--total-steps", "4096",
    "--rf-trees", "40", "--polish-fits", "4", "--no-progress",
]  # fmt: skip
RF_TEACHER = '[reward_rows]\nteacher = "rf"\n'  # the teacher trial has tests of its own


@pytest.mark.slow  # three robot runs (1 × 1, 1 × 2 devices, 2 processes) on the 1 kg data
def test_every_layout_selects_the_same_on_the_robot(tmp_path):
    """Four agents on one device, two on each of two devices, and two processes of one device
    each select bit for bit the same subsets with the same verdicts; a grid that does not
    split evenly over the devices is refused."""
    config = tmp_path / "rf.toml"
    config.write_text(RF_TEACHER)
    robot = [*ROBOT, "--config", str(config)]
    run(["jaxsel.train", *robot, "--out", str(tmp_path / "one")])
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    two_devices = {**env(), "XLA_FLAGS": flags.strip()}
    uneven = ["--grid", "lr=1e-3,2e-3,3e-3", "--devices", "2", "--out", str(tmp_path / "u")]
    res = subprocess.run(
        [sys.executable, "-m", "jaxsel.train", *uneven],
        capture_output=True, text=True, timeout=600, env=two_devices,
    )  # fmt: skip
    assert res.returncode == 2 and "3 agents do not split evenly over 2 devices" in res.stderr
    res = subprocess.run(
        [sys.executable, "-m", "jaxsel.train", *robot, "--devices", "2", "--out", str(tmp_path / "devices")],
        capture_output=True, text=True, timeout=600, env=two_devices,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    res = run(["jaxsel.launch", "-n", "2", "--", *robot, "--out", str(tmp_path / "processes")])
    reports = [x for x in res.stdout.splitlines() if x.startswith("selected ")]
    assert "wrote" in res.stdout and len(reports) == 1  # process 0 reports
    one, devices, processes = (
        json.loads((tmp_path / out / "mask.json").read_text())
        for out in ("one", "devices", "processes")
    )
    same_selection(one, devices)
    same_selection(one, processes)
    assert len({tuple(a["selected"]) for a in one["agents"]}) > 1  # the agents differ
    prov = processes["provenance"]
    assert prov["processes"] == 2
    assert all(s > 0 for s in prov["rf_seconds_per_process"])  # both judged subsets


def start(files, out, port, pid):
    cmd = [
        sys.executable, "-m", "jaxsel.train", *args_for(files, out),
        "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", str(pid),
    ]  # fmt: skip
    return subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env()
    )


@pytest.mark.slow  # ~80 s on 2 cores (a killed run, then a resumed one); -m slow
def test_a_killed_process_stops_the_other_and_both_resume(files, one_process):
    port = launch.free_port_pair()
    p0, p1 = start(files, "killed", port, 0), start(files, "killed", port, 1)
    ckpt = files[0] / "killed" / "checkpoints"
    deadline = time.time() + 300
    while time.time() < deadline and p0.poll() is None:
        if ckpt.exists() and any(p.name.isdigit() for p in ckpt.iterdir()):
            break
        time.sleep(0.05)
    p1.kill()
    t0 = time.monotonic()
    _, err = p0.communicate(timeout=60)
    p1.wait()
    assert time.monotonic() - t0 < 30
    assert p0.returncode == 2, err[-2000:]
    last = err.strip().splitlines()[-1]
    assert last.startswith("error: process 1 of 2 stopped before the run ended"), err[-2000:]
    assert not (files[0] / "killed" / "mask.json").exists()
    run(["jaxsel.launch", "-n", "2", "--", *args_for(files, "killed"), "--resume"])
    same_selection(one_process, mask_doc(files, "killed"))


def pair(files, out, extra0=(), extra1=(), n1="2", timeout=60):
    """Processes 0 and 1 of a run started with the given extra arguments; their results."""
    port = launch.free_port_pair()
    base = [
        *args_for(files, out),
        "--coordinator",
        f"127.0.0.1:{port}",
        "--distributed-timeout",
        "20",
    ]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "jaxsel.train", *base, "--num-processes", n, "--process-id", pid, *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env(),
        )
        for pid, n, extra in (("0", "2", extra0), ("1", n1, extra1))
    ]  # fmt: skip
    return [(p.wait(timeout=timeout), p.communicate()[1]) for p in procs]


@pytest.mark.slow  # two processes' imports, ~8 s on 2 cores; -m slow
def test_mismatched_process_counts_are_refused(files):
    (rc0, err0), (rc1, err1) = pair(files, "mismatch", n1="3")
    for rc, err in ((rc0, err0), (rc1, err1)):
        assert rc == 2, err[-2000:]
        assert (
            "error: mismatched process counts: process 1 was started with --num-processes 3" in err
        )


@pytest.mark.slow  # two processes' imports, ~8 s on 2 cores; -m slow
def test_more_devices_than_the_global_mesh_are_refused(files):
    (rc0, err0), (rc1, _) = pair(
        files, "devices", extra0=["--devices", "4"], extra1=["--devices", "4"]
    )
    assert rc0 == 2 and rc1 == 2
    assert "error: --devices 4: 2 device(s) visible in the global mesh of 2 processes" in err0


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--num-processes", "2", "--process-id", "2"], "--process-id must lie in 0..1"),
        (["--num-processes", "2", "--process-id", "-1"], "--process-id must lie in 0..1"),
        (["--num-processes", "0", "--process-id", "0"], "--num-processes must be at least 1"),
        (["--process-id", "0"], "needs all of --coordinator HOST:PORT, --num-processes N"),
        (["--num-processes", "2", "--process-id", "1", "--coordinator", "nohost"], "HOST:PORT"),
    ],
)
def test_bad_cluster_flags_are_refused(files, capsys, extra, message):
    argv = [*args_for(files, "bad"), *extra]
    if "--coordinator" not in extra:
        argv += ["--coordinator", "127.0.0.1:9"]
    with pytest.raises(SystemExit) as exc:
        train_cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("error: ") and err.count("\n") == 1


def test_the_library_names_its_parameters_and_the_cli_its_flags(monkeypatch):
    from jaxsel import distributed
    from jaxsel.errors import JaxselError

    for env_name in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID"):
        monkeypatch.delenv(env_name, raising=False)
    with pytest.raises(JaxselError) as exc:
        distributed.cluster_from("127.0.0.1:9", 2, 5)
    assert str(exc.value) == "process_id must lie in 0..1 (num_processes 2), got 5"
    assert str(exc.value.renamed(train_cli.FLAGS)) == (
        "--process-id must lie in 0..1 (--num-processes 2), got 5"
    )
    with pytest.raises(JaxselError, match="needs all of coordinator HOST:PORT, num_processes N"):
        distributed.cluster_from(process_id=0)


def test_an_unreachable_coordinator_is_refused_after_the_timeout(files, capsys):
    port = launch.free_port_pair()  # nobody listens there
    argv = [
        *args_for(files, "unreachable"), "--coordinator", f"127.0.0.1:{port}",
        "--num-processes", "2", "--process-id", "1", "--distributed-timeout", "1.5",
    ]  # fmt: skip
    t0 = time.monotonic()
    with pytest.raises(SystemExit) as exc:
        train_cli.main(argv)
    assert 1.5 <= time.monotonic() - t0 < 10
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert (
        err.startswith(f"error: coordinator 127.0.0.1:{port} unreachable") and err.count("\n") == 1
    )
    assert err.rstrip().endswith("; --distributed-timeout)")  # the library's "timeout", renamed


def test_launch_refuses_the_flags_it_sets(capsys):
    with pytest.raises(SystemExit) as exc:
        launch.main(["-n", "2", "--", "--coordinator", "127.0.0.1:5000"])
    assert exc.value.code == 2
    assert "jaxsel.launch sets --coordinator itself" in capsys.readouterr().err


def test_a_silent_stranger_on_the_rendezvous_port_is_refused():
    import socket
    import threading

    from jaxsel import distributed
    from jaxsel.errors import JaxselError

    port = launch.free_port_pair()
    cluster = distributed.cluster_from(f"127.0.0.1:{port}", 2, 0, timeout=1.5)
    stranger = socket.socket()

    def connect():
        for _ in range(50):
            try:
                stranger.connect(("127.0.0.1", port + 1))
                return
            except OSError:
                time.sleep(0.05)

    threading.Thread(target=connect, daemon=True).start()
    with pytest.raises(JaxselError, match="not a jaxsel process connected"):
        distributed.start(cluster)
    stranger.close()
