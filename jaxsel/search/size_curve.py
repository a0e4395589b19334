"""The size curve: the best judged subset at each size, re-scored by verdicts no search step
chose on, and the size the user keeps read off it.

The curve is a nested path through the polished subset: up by the best single add and down by
the best single drop, each step the searched judge's headline metric (macro-F1, R²) best among
the moves it has scored and the few the proxy and then its first trees rank first. Every point
is re-scored by the fresh judge (``reward.fresh_judge``): the search climbed its own verdicts,
so its best subset is partly the luckiest, and only a score it did not climb can say whether a
larger subset is really better. The walk up goes on until the fresh score has not risen for
two sizes (so a larger answer can win where it is better), the walk down until a size falls
short of the best by more than the cap on the slack.

The rule (``evidence.chosen_size``) then takes the smallest size within a slack of the best
fresh score, the slack capped in the user's units by ``max_loss``.
"""

from __future__ import annotations

import numpy as np

from jaxsel.reward.metrics import headline, metric_names
from jaxsel.search.evidence import beats_chance, chosen_size
from jaxsel.search.group_space import GroupSpace
from jaxsel.search.shadow import noise_null

# A step along the curve: the moves the proxy ranks first are screened by the judge's first
# trees, and the best few screened are judged in full (with any the judge has already scored);
# the best of those by the searched judge is the next point.
STEP_SCREENED, STEP_JUDGED, SCREEN_TREES = 4, 1, 10
# The kept subset's columns held to the shadow null within it (``shadow.noise_null``).
NOISE_NULL = True
# Sizes past the best fresh score before the walk up stops, and sizes below the slack's cap
# before the walk down stops (the rule takes the smallest size within the slack, and a
# nested path's scores fall as it shrinks).
STOP_AFTER = {True: 2, False: 1}


def head_index(task: str) -> int:
    return metric_names(task).index(headline(task))


def _step(reward, mask, add: bool) -> np.ndarray | None:
    """The best single add to (or drop from) ``mask`` by the searched judge, among those the
    judge has scored and those the proxy and then its first trees rank first; None where
    there is no such move (every column in, or only kept features left)."""
    free = np.flatnonzero(~mask if add else mask & ~reward.forced)
    if not len(free) or (not add and mask.sum() <= 1):
        return None
    cand = np.repeat(mask[None], len(free), 0)
    cand[np.arange(len(free)), free] = add
    known = np.array([reward.rf_cached(m) for m in cand], bool)
    fresh = cand[~known]
    if len(fresh):
        fresh = fresh[np.argsort(-reward.proxy(fresh)["reward"], kind="stable")[:STEP_SCREENED]]
        screen = reward.rf_screen(fresh, SCREEN_TREES)
        fresh = fresh[np.argsort(-screen, kind="stable")[:STEP_JUDGED]]
    cand = np.concatenate([cand[known], fresh])
    judged = reward.rf_metrics(cand)[:, head_index(reward.task)]
    return cand[int(np.argmax(judged))]


def size_curve(reward, mask, max_loss: float) -> list[dict]:
    """The curve through ``mask`` (module docstring): per size (increasing) the subset, its
    searched and its fresh score. It walks up by single adds until the fresh score has not
    risen for ``STOP_AFTER[True]`` sizes, and down by single drops until ``STOP_AFTER[False]``
    sizes in a row fall short of the best fresh score by more than ``max_loss`` (no slack
    reaches them)."""
    head = head_index(reward.task)
    mask = np.asarray(mask, bool)
    points = {int(mask.sum()): mask}

    def fresh_of(m) -> float:
        return float(reward.fresh_metrics(m[None])[0, head])

    scores = {int(mask.sum()): fresh_of(mask)}
    for add in (True, False):
        m, run = mask, 0
        while run < STOP_AFTER[add]:
            m = _step(reward, m, add)
            if m is None:
                break
            k = int(m.sum())
            points[k], scores[k] = m, fresh_of(m)
            best = max(scores.values())
            short = scores[k] < best if add else best - scores[k] > max_loss
            run = run + 1 if short else 0
    points.pop(0, None)  # the empty subset (a polish that ended there) is no size to keep
    sizes = sorted(points)
    stack = np.stack([points[k] for k in sizes])
    searched = reward.rf_metrics(stack)[:, head]
    return [
        {"mask": points[k], "k": k, "searched": float(s), "fresh": scores[k]}
        for k, s in zip(sizes, searched, strict=True)
    ]


def choose_size(reward, mask, tolerance: float, max_loss: float) -> tuple[np.ndarray, dict]:
    """(subset, report): the size rule (``evidence.chosen_size``) on the size curve through
    ``mask``, then the kept columns held to the shadow null (``shadow.noise_null``; not over
    groups). Where the curve's best subset does not beat the empty one by more than the best of
    as many null subsets would, nothing beats chance: the subset is the best single column of
    that subset (no column where features are forced)."""
    curve = size_curve(reward, mask, max_loss)
    stack = np.stack([p["mask"] for p in curve])
    fresh = np.array([p["fresh"] for p in curve])
    b = int(np.argmax(fresh))
    se = reward.fresh_paired_standard_errors(stack[b], stack)
    pick, slack = chosen_size(fresh, se, tolerance, max_loss)
    for i, p in enumerate(curve):
        p.update(standard_error=float(se[i]), best=i == b, chosen=i == pick)
    chosen = stack[pick]
    searched_best = stack[int(np.argmax([p["searched"] for p in curve]))]
    chance = not beats_chance(reward, searched_best, reward.rf_subsets_tried())
    if chance and not reward.forced.any():
        singles = np.eye(len(chosen), dtype=bool)[np.flatnonzero(searched_best)]
        chosen = singles[int(np.argmax(reward.rf_metrics(singles)[:, head_index(reward.task)]))]
        for p in curve:
            p["chosen"] = False
    failed = np.zeros(len(chosen), bool)
    if not chance and NOISE_NULL and not isinstance(reward, GroupSpace):
        failed = noise_null(reward, chosen)
        if failed.any():
            chosen = chosen & ~failed
            _mark_chosen(reward, curve, chosen)
    report = {
        "score": headline(reward.task),
        "sizes_compared": len(curve),
        "best_size": curve[b]["k"],
        "best_fresh": curve[b]["fresh"],
        "chosen_size": int(chosen.sum()),
        "chosen_fresh": float(reward.fresh_metrics(chosen[None])[0, head_index(reward.task)]),
        "standard_error": float(se[pick]),
        "tolerance": float(tolerance),
        "max_loss": float(max_loss),
        "slack": float(slack),
        "beats_chance": not chance,
        "failed_null": np.flatnonzero(failed).tolist(),
        "curve": curve,
    }
    return chosen, report


def _mark_chosen(reward, curve: list[dict], chosen) -> None:
    """``chosen`` (the kept size's subset less the columns that failed the noise null) as the
    curve's chosen point at its size, in place of the point there (or a new one)."""
    head = head_index(reward.task)
    k = int(chosen.sum())
    point = {
        "mask": chosen,
        "k": k,
        "searched": float(reward.rf_metrics(chosen[None])[0, head]),
        "fresh": float(reward.fresh_metrics(chosen[None])[0, head]),
        "best": False,
        "chosen": True,
    }
    best = next(p for p in curve if p["best"])
    point["standard_error"] = float(
        reward.fresh_paired_standard_errors(best["mask"], chosen[None])[0]
    )
    for p in curve:
        p["chosen"] = False
    at = [i for i, p in enumerate(curve) if p["k"] == k]
    if at and not curve[at[0]]["best"]:
        curve[at[0]] = point
    else:
        curve.append(point)
        curve.sort(key=lambda p: (p["k"], not p["best"]))
