"""The progress bars every stage shows on stderr (tqdm), and the one-line notes of stages
with no steps to count (compiling). ``level``: 0 silent, 1 (``STAGES``) each stage's line,
2 (``BARS``) the bars too, one step a chunk (``PPOSelector(verbose=...)``; the CLI's is 2)."""

from __future__ import annotations

import contextlib
import sys
import time

STAGES, BARS = 1, 2


def progress_bar(total, initial=0, level=BARS, desc="chunks", unit="chunk"):
    from tqdm.auto import tqdm

    return tqdm(
        total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr, disable=level < BARS
    )


@contextlib.contextmanager
def stage(what: str, level=STAGES):
    """``what …`` on stderr as the stage starts, its seconds when it ends."""
    if level < STAGES:
        yield
        return
    print(f"{what} …", end="", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    try:
        yield
    finally:
        print(f" {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
