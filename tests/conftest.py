"""Shared fixtures: small simulated robot datasets, built once per test session.

The session shares one XLA compilation cache (a fresh temporary folder, removed at exit) with
every CLI subprocess it starts: the many small runs of identical programs compile once. Its
programs compile at XLA's backend optimization level 0 (unless ``XLA_FLAGS`` sets a level):
the suite's runs are tiny, so compiling is most of their time, and level 0 compiles the
training program in about half the time. The judge's verdict store
(``reward.verdict_store``) is off, so that no test reads what another run left; its own tests
turn it on in a temporary folder.
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import io
import os
import shutil
import subprocess
import tempfile
import warnings

if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _cache = tempfile.mkdtemp(prefix="jaxsel-test-xla-")
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")
os.environ["JAXSEL_VERDICT_CACHE"] = "0"
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0"
    ).strip()

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxsel import data  # noqa: E402
from jaxsel.data import sim  # noqa: E402

SMALL = dataclasses.replace(sim.RobotParams(), samples_per_run=12_000, repeats=2)


@pytest.fixture(scope="session")
def small_sim():
    return sim.simulate(0, SMALL)


@pytest.fixture(scope="session")
def small_robot():
    """The 23-feature robot dataset from a short simulation (all loads, 2 repeats)."""
    return data.robot_dataset(seed=0, params=SMALL)


@pytest.fixture(scope="session")
def robot():
    """The full default robot dataset (1 kg only keeps it quick)."""
    return data.robot_dataset(loads=(1.0,), seed=0)


# The suite's training config (``test_ppo.TINY`` as a TOML): runs that share it and a table's
# shape share compiled programs.
TINY_TOML = """
[train]
num_envs = 16
num_steps = 8
total_steps = {total}
update_epochs = 2
num_minibatches = 2
hidden = [32]
updates_per_chunk = 2
calibrate_every = 2
calibration_subsets = 3
checkpoint_every = 1  # the resume tests kill runs that train for seconds

[reward_rows]
teacher = "rf"
"""


def tiny_config(path, chunks: int):
    """``TINY_TOML`` of ``chunks`` chunks written to ``path``."""
    path.write_text(TINY_TOML.format(total=16 * 8 * 2 * chunks))
    return path


def xor_table(n=1200, seed=0):
    """Two features that predict the class only jointly, plus two pure-noise columns."""
    rng = np.random.default_rng(seed)
    a = rng.choice([-1.0, 1.0], n)
    b = rng.choice([-1.0, 1.0], n)
    y = ((a * b) > 0).astype(np.int32)
    X = np.stack(
        [
            a + 0.3 * rng.standard_normal(n),
            b + 0.3 * rng.standard_normal(n),
            rng.standard_normal(n),
            rng.standard_normal(n),
        ],
        axis=1,
    )
    return X.astype(np.float32), y


def in_process(main, args) -> subprocess.CompletedProcess:
    """A command's ``main(argv)`` run in this process, as its process would end: the exit
    code, stdout and stderr (warnings as the command prints them). The test process keeps
    the compiled programs between runs; ``python -m`` itself is run by the tests that need a
    process of their own."""
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with (
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(record=True) as caught,
    ):
        warnings.simplefilter("always")
        try:
            main(list(map(str, args)))
        except SystemExit as exc:
            code = exc.code
    for w in caught:
        err.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno))
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())
