"""How stable a selection is: the block bootstrap resamples of the training rows a selection
is repeated on (``run.stability``), and Nogueira's stability index of the selections with its
confidence interval (Nogueira, Sechidis & Brown, JMLR 2018).

A resample draws the training side's blocks with replacement and keeps each copy's block id,
so that the reward's inner block split keeps every copy of a block on one side (a row in both
the fit and the held-out part would flatter every subset). The test split is untouched.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import norm

from jaxsel.errors import JaxselError


def resample_blocks(dataset, seed: int):
    """``dataset`` with its training rows replaced by a bootstrap sample of its training
    blocks (as many blocks as it has, drawn with replacement, in drawn order)."""
    train = np.flatnonzero(~dataset.is_test)
    blocks = np.unique(dataset.block[train])
    drawn = np.random.default_rng([seed, 41]).choice(blocks, len(blocks), replace=True)
    by_block = {b: train[dataset.block[train] == b] for b in blocks}
    rows = np.concatenate([*(by_block[b] for b in drawn), np.flatnonzero(dataset.is_test)])
    return dataset.rows(rows)


def nogueira(masks, alpha: float = 0.05) -> dict:
    """Nogueira's stability index of the (M, d) bool ``masks`` (M ≥ 2 selections): 1 for
    identical subsets, about 0 for subsets as alike as random ones of the same sizes; its
    variance estimate and the (1 − ``alpha``) normal confidence interval."""
    Z = np.asarray(masks, float)
    M, d = Z.shape
    if M < 2:
        raise JaxselError(f"a stability index needs at least 2 selections, got {M}")
    k = Z.sum(1)
    k_bar = k.mean()
    p = Z.mean(0)
    pi = k_bar / d
    if not 0 < k_bar < d:  # every selection empty, or every one full: no variation to measure
        return {"index": float("nan"), "variance": float("nan"), "ci": [float("nan")] * 2}
    index = 1 - (M / (M - 1)) * np.mean(p * (1 - p)) / (pi * (1 - pi))
    pe = 1 - 2 * pi * (1 - pi)
    pa_i = 1 - k / d - pi + (2 / d) * (Z @ p)
    pe_i = (1 - index) * (pi * k / d + (1 - pi) * (1 - k / d))
    gamma = (pa_i - pe_i) / (1 - pe)
    variance = 4 / M**2 * np.sum((gamma - gamma.mean()) ** 2)
    half = norm.ppf(1 - alpha / 2) * np.sqrt(variance)
    return {"index": float(index), "variance": float(variance), "ci": [index - half, index + half]}
