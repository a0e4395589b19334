"""The progress bars every stage shows on stderr (tqdm), off where ``enabled`` is false."""

from __future__ import annotations

import sys


def progress_bar(total, initial=0, enabled=True, desc="chunks", unit="chunk"):
    from tqdm.auto import tqdm

    return tqdm(
        total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr, disable=not enabled
    )
