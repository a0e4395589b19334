"""The size the evidence supports, as a formula over a size curve (``search.size_curve``): the
smallest size within a slack of the best fresh score, the slack the smaller of
``size_tolerance`` paired standard errors and ``max_loss``; and whether any subset beats the
empty one (the majority's prediction) by more than chance.

The standard error is the paired one of each point's verdict less the best's, on the same rows
(``verdict_noise``): two subsets that share most columns err on the same rows, and an unpaired
error would call far more a tie.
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


def chosen_size(fresh, standard_errors, tolerance: float, max_loss: float) -> tuple[int, float]:
    """(index, slack) of the size the rule keeps, from a size curve by increasing size: the
    smallest whose shortfall from the best fresh score is at most its slack,

        δᵢ = min(tolerance · SEᵢ, max_loss),   chosen = min { i : f_best − fᵢ ≤ δᵢ },

    SEᵢ the paired standard error of point i's fresh verdict less the best's (0 at the best).
    The slack is the one-standard-error rule where the verdicts are precise and never more than
    ``max_loss`` of the metric where they are not (few rows): a size the user chose to give up
    at most that much for."""
    fresh = np.asarray(fresh, np.float64)
    se = np.asarray(standard_errors, np.float64)
    b = int(np.argmax(fresh))
    slack = np.minimum(float(tolerance) * se, float(max_loss))
    ok = fresh[b] - fresh <= slack + 1e-12
    pick = int(np.flatnonzero(ok)[0])
    return pick, float(slack[pick])
