"""The progress bars every stage shows on stderr (tqdm), and the one-line notes of stages
with no steps to count (compiling); all off where ``enabled`` is false."""

from __future__ import annotations

import contextlib
import sys
import time


def progress_bar(total, initial=0, enabled=True, desc="chunks", unit="chunk"):
    from tqdm.auto import tqdm

    return tqdm(
        total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr, disable=not enabled
    )


@contextlib.contextmanager
def stage(what: str, enabled=True):
    """``what …`` on stderr as the stage starts, its seconds when it ends."""
    if not enabled:
        yield
        return
    print(f"{what} …", end="", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    try:
        yield
    finally:
        print(f" {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
