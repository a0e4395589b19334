"""Sequences of consecutive slices for the sequence classifier, never across a split unit.

A window is T consecutive rows of one block (a contiguous stretch of one run, wholly on one
side of the split), labelled by its last slice: the classifier judges the robot's state now
from the last T slices. Rows are assumed in time order within a block, as every reader and
the simulator write them.
"""

from __future__ import annotations

import numpy as np

from jaxsel.errors import JaxselError


def check_length(dataset, seq_len: int) -> None:
    """One-line refusal of a window length no run (or split block) of the data can hold."""
    if seq_len < 1:
        raise JaxselError(f"sequence length must be at least 1, got {seq_len}")
    longest_run = int(np.bincount(np.unique(dataset.run, return_inverse=True)[1]).max())
    if seq_len > longest_run:
        raise JaxselError(
            f"sequence length {seq_len} is longer than any run (the longest has {longest_run} slices)"
        )
    longest_block = int(np.bincount(np.unique(dataset.block, return_inverse=True)[1]).max())
    if seq_len > longest_block:
        raise JaxselError(
            f"sequence length {seq_len} is longer than any split block "
            f"(the longest has {longest_block} slices); use a shorter length or the split by runs"
        )


def windows(block, seq_len: int, stride: int = 1) -> np.ndarray:
    """(n_windows, seq_len) row indices of every window inside one block, in row order."""
    block = np.asarray(block)
    out = []
    edges = np.flatnonzero(np.diff(block) != 0) + 1
    for start, stop in zip(np.r_[0, edges], np.r_[edges, len(block)], strict=True):
        if stop - start >= seq_len:
            first = np.arange(start, stop - seq_len + 1, stride)
            out.append(first[:, None] + np.arange(seq_len)[None, :])
    if not out:
        return np.zeros((0, seq_len), dtype=np.int64)
    return np.concatenate(out).astype(np.int64)


def split_windows(dataset, seq_len: int, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Window row indices (into the full dataset) for the train and the test side."""
    check_length(dataset, seq_len)
    out = []
    for side in (~dataset.is_test, dataset.is_test):
        rows = np.flatnonzero(side)
        w = windows(dataset.block[rows], seq_len, stride)
        out.append(rows[w])
    if len(out[0]) == 0 or len(out[1]) == 0:
        raise JaxselError(f"no block on one side of the split holds {seq_len} slices")
    return out[0], out[1]
