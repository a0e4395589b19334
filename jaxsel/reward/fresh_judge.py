"""The fresh judge: verdicts that no search step chose on, to size the answer by.

The search climbs the judge's verdicts, so the best subset it found is partly the one that
was luckiest with that forest's seed and those folds (Reunanen 2003; Cawley & Talbot 2010).
The fresh judge re-scores a subset on the same judge rows with its chance drawn anew: where
the judge is out-of-bag, a forest of ``OOB_TREES_FACTOR`` times the trees with another seed
(other bootstrap draws leave other rows out, and more trees average the draws' luck, in one
parallel fit); where it is out-of-fold, other folds of whole blocks (``FOLDS``) and another
forest seed; where the held-out rows judge (one block), another forest seed. One fresh verdict
costs about one forest where the judge is out-of-fold, ``OOB_TREES_FACTOR`` of its trees where
it is out-of-bag (small tables, where fold luck is largest and a forest is cheap).
"""

from __future__ import annotations

import weakref

import numpy as np

from jaxsel import distributed
from jaxsel.reward import verdict_store
from jaxsel.reward.judge import ForestJudge, make_judge
from jaxsel.reward.judge_rows import verdict_folds, verdict_rows

FOLDS = 5
OOB_TREES_FACTOR = 2
SEED_OFFSET = 1009  # the fresh forest's and folds' seed, away from the second opinion's + 1

# The fresh judge of a search judge, shared by every view of a reward (``with_count_penalty``
# copies the reward but shares its judge).
_FRESH: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def fresh_judge(reward) -> ForestJudge:
    """The fresh judge of ``reward``'s judge rows, built on first use."""
    judge = _FRESH.get(reward.judge)
    if judge is None:
        judge = _FRESH[reward.judge] = _build(reward, reward.config.seed + SEED_OFFSET)
    return judge


def fresh_metrics(reward, masks) -> np.ndarray:
    """(S, k) the fresh judge's metrics of (S, d) bool ``masks``, cached."""
    return fresh_judge(reward).metrics(np.asarray(masks, bool).reshape(-1, reward.n_features))


def fresh_paired_standard_errors(reward, base, masks) -> np.ndarray:
    """(S,) the standard error of each fresh verdict less ``base``'s, on the same rows."""
    return fresh_judge(reward).paired_standard_errors(np.asarray(base, bool), masks)


def save_store(reward) -> None:
    """Keep the fresh verdicts beside the judge's (``verdict_store``), where any were asked."""
    judge = _FRESH.get(reward.judge)
    if judge is not None:
        judge.save_store()


def _build(reward, seed: int) -> ForestJudge:
    cfg, judge = reward.config, reward.judge
    common = {"seed": seed, "majority": judge.majority, "task": reward.task, "n_jobs": cfg.n_jobs}
    estimator = cfg.judge_estimator()
    if judge.kind == "holdout":
        rows = (reward.X_rf_fit, reward.y_rf_fit, reward.X_rf_val, reward.y_rf_val)
        weights = {"w_fit": reward.w_rf_fit, "w_val": reward.w_rf_val}
        kind = {"kind": "holdout", "clusters": reward.b_rf_val, "trees": cfg.rf_trees}
    else:
        X, y, w, blocks = verdict_rows(reward)
        rows, weights = (X, y, X, y), {"w_fit": w, "w_val": w}
        if judge.kind == "oob":
            kind = {"kind": "oob", "clusters": blocks, "trees": OOB_TREES_FACTOR * cfg.rf_trees}
        else:
            folds = verdict_folds(y, blocks, FOLDS, seed, reward.task)
            kind = {"kind": "kfold", "folds": folds, "clusters": blocks, "trees": cfg.rf_trees}
    fresh = make_judge(estimator, *rows, reward.n_classes, **weights, **kind, **common)
    store = verdict_store.folder()
    if store is not None and type(fresh) is ForestJudge and not distributed.multi_process():
        fresh.use_store(store)
    return fresh
