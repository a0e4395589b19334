"""The size the evidence supports: the smallest judged subset whose verdict lies within one
standard error of the best verdict seen (the one-standard-error rule), and whether any subset
beats the empty one (the majority's prediction) by more than chance.

Every subset the judge scored in full is a candidate (calibration's, the verified candidates,
the polish's moves), so the rule costs no fit. The standard error is the paired one of each
candidate's verdict less the best's, on the same rows (``verdict_noise``): two subsets that
share most columns err on the same rows, and an unpaired error would call far more a tie.
"""

from __future__ import annotations

import numpy as np

from jaxsel.reward.metrics import METRICS
from jaxsel.reward.verdict_noise import expected_best_null


def beats_chance(reward, mask, compared: int) -> bool:
    """Whether ``mask``, the best of ``compared`` subsets tried, beats the empty subset by more
    than the best of as many null subsets would: on the balanced accuracy (macro recall; the
    majority's is 1 / classes, as a guess's) or R², not the composite, whose macro precision
    and F1 favour any subset that predicts two classes over the majority's one."""
    empty = np.zeros_like(np.asarray(mask, bool))
    both = np.stack([mask, empty])
    head = 0 if reward.task == "regression" else METRICS.index("recall")
    score = reward.rf_metrics(both)[:, head]
    se = float(reward.rf_paired_standard_errors(mask, empty[None], balanced=True)[0])
    return bool(score[0] - score[1] > expected_best_null(compared) * se)


def smallest_within_noise(reward, mask, tolerance: float = 1.0) -> tuple[np.ndarray, dict]:
    """(subset, report): the rule, within ``tolerance`` paired standard errors, applied to
    every judged subset holding the forced features, ``mask`` among them. Where the best does not beat the empty subset by the expected best
    of as many null subsets (``expected_best_null``), nothing beats chance: the subset is the
    best single column of the best subset (no column where features are forced,
    ``beats_chance``)."""
    mask = np.asarray(mask, bool)
    forced = reward.forced
    pool = reward.rf_scored_masks()
    pool = pool[(pool | ~forced).all(1) & pool.any(1)]  # the empty one only where the search
    pool = np.unique(np.concatenate([pool, mask[None]]), axis=0)  # ended there (a large λ)
    r = reward.rf_reward(pool)["reward"]
    b = int(np.argmax(r))
    scale = float(reward.weights.lambda_cls)
    se = reward.rf_paired_standard_errors(pool[b], pool) * scale
    within = r >= r[b] - tolerance * se
    sizes = pool.sum(1)
    least = sizes[within].min()
    pick = int(np.argmax(np.where(within & (sizes == least), r, -np.inf)))
    chosen = pool[pick]
    some = np.flatnonzero(sizes > 0)
    best = pool[some[np.argmax(r[some])]] if len(some) else pool[b]
    chance = not len(some) or not beats_chance(reward, best, reward.rf_subsets_tried())
    if chance and not forced.any() and chosen.any():
        singles = np.eye(len(mask), dtype=bool)[np.flatnonzero(best)]
        chosen = singles[int(np.argmax(reward.rf_reward(singles)["reward"]))]
    report = {
        "subsets_compared": int(len(pool)),
        "best_size": int(sizes[b]),
        "best_reward": float(r[b]),
        "standard_error": float(se[pick]),
        "tolerance": float(tolerance),
        "chosen_size": int(chosen.sum()),
        "chosen_reward": float(reward.rf_reward(chosen[None])["reward"][0]),
        "beats_chance": not chance,
    }
    return chosen, report
