"""The shadow screen: on a wide table, columns whose forest importance does not beat that of
shadow columns are left out before the search.

A shadow is a real column permuted across rows (Boruta's shadows, the simplest model-X
knockoffs): it keeps the column's distribution and loses its link to the target, so the
largest shadow importance is what a useless column can reach by chance. Three forests, each
on the real columns beside a fresh set of shadows; a column stays when its importance beats
the largest shadow's in at least two of them. The forests fit on the reward's fit rows only,
so the rows that score subsets (and the test split) never shaped the screen.

On a table of a thousand columns, nearly all noise, the search otherwise rewards noise
columns that happen to fit the scoring rows; a forest's importances with shadows see them for
what they are. They do not see a pure interaction among many columns (a three-way parity):
the screen runs only where it is asked for or the table is wide (``AUTO_MIN_FEATURES``).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from jaxsel.errors import JaxselError
from jaxsel.reward.config import RewardConfig
from jaxsel.reward.judge_spec import make_estimator
from jaxsel.reward.rows import reward_rows
from jaxsel.search.config import SCREENS

AUTO_MIN_FEATURES = 200  # "auto" screens tables of at least this many columns
FORESTS = 3
TREES = 200
VOTES = 2  # forests in which a column must beat every shadow
MAX_ROWS = 4000


@dataclasses.dataclass(frozen=True)
class ShadowScreen:
    """The screen's verdict over the dataset's columns."""

    kept: np.ndarray  # (d,) bool
    votes: np.ndarray  # (d,) int: forests in which the column beat the largest shadow
    seconds: float


def applies(screen: str, n_features: int, has_groups: bool) -> bool:
    """Whether ``screen`` screens a table of ``n_features`` columns (never with groups, which
    are selected whole)."""
    if screen not in SCREENS:
        raise JaxselError(f"screen must be one of {', '.join(SCREENS)}, got {screen!r}", "screen")
    if has_groups or screen == "off":
        return False
    return screen == "shadow" or n_features >= AUTO_MIN_FEATURES


def shadow_votes(X, y, weight, task: str, config: RewardConfig, rng) -> tuple:
    """((d,) votes, (d,) summed margins): in how many of ``FORESTS`` forests, each on ``X``'s
    columns beside a fresh set of their shadows, each column's importance beat the largest
    shadow's, and by how much in all."""
    d = X.shape[1]
    votes = np.zeros(d, np.int64)
    margin = np.zeros(d)
    for i in range(FORESTS):
        shadows = rng.permuted(X, axis=0)
        forest = make_estimator(task=task, trees=TREES, seed=config.seed + i, n_jobs=config.n_jobs)
        forest.fit(np.hstack([X, shadows]), y, sample_weight=weight)
        importance = forest.feature_importances_
        best_shadow = importance[d:].max()
        votes += importance[:d] > best_shadow
        margin += importance[:d] - best_shadow
    return votes, margin


def noise_null(reward, mask) -> np.ndarray:
    """(d,) bool: the columns of ``mask`` that fail the shadow null within the subset: beside
    the subset's own shadows, in forests fitted on the reward's fit rows, their importance does
    not beat the largest shadow's in ``VOTES`` of ``FORESTS`` (never a kept feature, and never
    every column: the one with the largest margin stays)."""
    mask = np.asarray(mask, bool)
    failed = np.zeros(len(mask), bool)
    if (
        mask & ~reward.forced
    ).sum() < 2:  # a lone column is the chance test's (``evidence.beats_chance``)
        return failed
    rng = np.random.default_rng([reward.config.seed, 19])
    X, y, w = reward.X_fit, reward.y_fit, reward.w_fit
    if len(y) > MAX_ROWS:
        rows = np.sort(rng.choice(len(y), MAX_ROWS, replace=False))
        X, y, w = X[rows], y[rows], None if w is None else w[rows]
    inside = np.flatnonzero(mask)
    votes, margin = shadow_votes(X[:, inside], y, w, reward.task, reward.config, rng)
    fails = (votes < VOTES) & ~reward.forced[inside]
    if fails.all():  # never the whole subset: its best column stays (the chance test's)
        fails[np.argmax(margin)] = False
    failed[inside[fails]] = True
    return failed


def shadow_screen(dataset, config: RewardConfig, forced=None, least: int = 2) -> ShadowScreen:
    """Each column's votes over ``FORESTS`` forests with shadows, fitted on the reward's fit
    rows; kept: ``VOTES`` or more, the ``forced`` columns, and at least ``least`` columns (the
    best by mean importance margin where fewer pass)."""
    t0 = time.perf_counter()
    train = dataset.train()
    rows = reward_rows(dataset, config).fit
    rng = np.random.default_rng([config.seed, 17])
    if len(rows) > MAX_ROWS:
        rows = np.sort(rng.choice(rows, MAX_ROWS, replace=False))
    X, y = train.X[rows], train.y[rows]
    weight = None if train.weight is None else train.weight[rows]
    votes, margin = shadow_votes(X, y, weight, dataset.task, config, rng)
    kept = votes >= VOTES
    if forced is not None:
        kept |= np.asarray(forced, bool)
    if kept.sum() < least:
        kept[np.argsort(-margin, kind="stable")[:least]] = True
    return ShadowScreen(kept=kept, votes=votes, seconds=time.perf_counter() - t0)
