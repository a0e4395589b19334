"""The machine line every benchmark prints first: date, CPU model, cores, library versions,
and whether compiled programs come from a persistent cache.

A benchmark times cold work: importing this module turns jaxsel's persistent compilation
cache and the judge's verdict store off for the process and the processes it starts, unless
``JAXSEL_COMPILATION_CACHE`` or ``JAXSEL_VERDICT_CACHE`` is set (``bench_cli.py --cache pair``
gives each run its own).
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

os.environ.setdefault("JAXSEL_COMPILATION_CACHE", "0")
os.environ.setdefault("JAXSEL_VERDICT_CACHE", "0")

import jax  # noqa: E402


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (``platform`` as a fallback)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def machine_line() -> str:
    """Date, CPU model, core count and library versions: the first line every benchmark prints."""
    import flax
    import sklearn

    cpu = cpu_model()
    versions = (
        f"jax {jax.__version__} · flax {flax.__version__} · scikit-learn {sklearn.__version__}"
    )
    try:
        import stable_baselines3
        import torch

        versions += f" · SB3 {stable_baselines3.__version__} · torch {torch.__version__}"
    except ImportError:
        pass
    cache = os.environ.get("JAXSEL_COMPILATION_CACHE", "")
    cache = "compilation cache off" if cache == "0" else f"compilation cache {cache or 'on'}"
    return f"# {time.strftime('%Y-%m-%d')} · {cpu} · {os.cpu_count()} CPUs · {versions} · {cache}"
