"""The proxy search at a fixed subset size (``--k``): candidates brought to exactly k features
by the best single adds or drops, then climbed by swaps (drop one, add another), which keep
the size. The fixed-size twin of ``candidates.hill_climb``."""

from __future__ import annotations

import numpy as np

from jaxsel.reward.host import Reward


def resize(reward: Reward, masks, k: int) -> np.ndarray:
    """Each (B, d) subset brought to ``k`` features: while larger, drop the feature whose drop
    the calibrated proxy likes best; while smaller, add the best (one batched call of every
    flip per round, ``Reward.neighbour_rewards``)."""
    masks = np.array(masks, dtype=bool)
    while True:
        n = masks.sum(1)
        rows = np.flatnonzero(n != k)
        if not len(rows):
            return masks
        scores = reward.neighbour_rewards(masks[rows])
        grow = (n[rows] < k)[:, None]
        allowed = np.where(grow, ~masks[rows], masks[rows])  # adds when small, drops when large
        best = np.where(allowed, scores, -np.inf).argmax(axis=1)
        masks[rows, best] ^= True


def swap_climb(reward: Reward, masks, max_rounds: int | None = None) -> np.ndarray:
    """Climb each (B, d) subset by the best swap while the calibrated proxy reward rises. A
    swap out of feature i is an add to the subset less i: each round scores, for every chosen
    i of every subset that moved, all the adds to it at once (``Reward.neighbour_rewards``)."""
    masks = np.array(masks, dtype=bool)
    n, d = masks.shape
    current = reward.proxy(masks)["reward"]
    # Nothing to swap in a subset of forced features only, or in a full one.
    active = (masks & ~reward.forced).any(1) & ~masks.all(1)
    for _ in range(max_rounds or 2 * d):
        rows = np.flatnonzero(active)
        if not len(rows):
            break
        # One row per (subset, chosen feature it may drop): never a forced one.
        owner, out = np.nonzero(masks[rows] & ~reward.forced)
        less = masks[rows][owner]
        less[np.arange(len(owner)), out] = False
        scores = reward.neighbour_rewards(less)
        scores[less] = -np.inf  # only adds, and not of the feature just dropped
        scores[np.arange(len(owner)), out] = -np.inf
        best_in = scores.argmax(axis=1)
        gain = scores[np.arange(len(owner)), best_in]
        active[:] = False
        for r, row in enumerate(rows):
            mine = np.flatnonzero(owner == r)
            b = mine[np.argmax(gain[mine])]
            if gain[b] > current[row] + 1e-7:
                masks[row, out[b]] = False
                masks[row, best_in[b]] = True
                current[row] = gain[b]
                active[row] = True
    return masks
