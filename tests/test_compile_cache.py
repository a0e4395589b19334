"""The persistent compilation cache jaxsel turns on: a user cache folder by default, another
folder or none by ``JAXSEL_COMPILATION_CACHE``, and JAX's own setting left alone."""

from __future__ import annotations

import os
import subprocess
import sys

SCRIPT = """
import os, sys
import jax
from jaxsel import compile_cache
os.environ["JAXSEL_COMPILATION_CACHE"] = "0"
assert compile_cache.enable() is None and jax.config.jax_compilation_cache_dir is None
del os.environ["JAXSEL_COMPILATION_CACHE"]
folder = compile_cache.enable()
assert str(folder) == jax.config.jax_compilation_cache_dir, folder
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
jax.jit(lambda x: x * 2.0 + 1.0)(3.0).block_until_ready()
print(folder, len(list(folder.iterdir())))
"""


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION", "JAXSEL"))}
    return env | extra


def test_the_cache_is_on_by_default_in_the_user_cache_folder(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        env=_env(XDG_CACHE_HOME=str(tmp_path)),
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    folder, entries = proc.stdout.split()
    assert folder == str(tmp_path / "jaxsel" / "xla")
    assert int(entries) >= 1  # the compiled program was written there


def test_a_folder_given_to_jax_or_jaxsel_is_used(tmp_path):
    """JAXSEL_COMPILATION_CACHE=DIR moves it; a folder JAX already has is left as it is."""
    show = "from jaxsel import compile_cache; print(compile_cache.enable())"
    env = _env(JAXSEL_COMPILATION_CACHE=str(tmp_path / "mine"))
    proc = subprocess.run([sys.executable, "-c", show], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(tmp_path / "mine")
    from jaxsel import compile_cache  # this process's folder is the suite's (tests/conftest.py)

    assert str(compile_cache.enable()) == os.environ["JAX_COMPILATION_CACHE_DIR"]
