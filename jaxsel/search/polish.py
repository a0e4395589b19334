"""The RF-verified polish of the selected subset: a local search of single-feature flips, then
swaps, each move first screened by the judge's own first trees and judged in full only when
promising, within a budget of RF fits; an add must beat the judge's noise and what the best
of as many null moves would gain; at the end each feature the search added is judged once
more for a drop.

The search. Moves the judge has already scored are free and taken first when they beat the
current RF reward. Otherwise every unscored move is screened by the judge's first
``screen_trees`` trees (``Reward.rf_screen``), and those whose screen, less the margin they must
clear, is within ``screen_tolerance`` of the current subset's are grown to the full judge, best
first, ``per_round`` at a time; the search moves to the best judged move that beats the current
subset, until ``max_fits`` are spent or no unjudged move is within the tolerance. The cost is
counted in full fits, by trees grown plus ``FOREST_COST`` per forest: a screen of 10 of 100
trees costs 15/105 of a fit, and the round that crosses the budget finishes. When no flip is
left to judge, the ``swaps`` most promising swaps (drop one chosen feature, add one other) are
searched the same way: a single-flip optimum of the judge can be one swap from a better one.

An add or a swap must win by more than ``add_margin`` and by more than the best of the round's
compared adds and swaps would gain by chance (the null: ``verdict_noise.expected_best_null`` of
their number, times the paired standard error of the move's verdict less the current one's,
``null=True``), or it is set aside: the best of many chance gains clears a fixed margin, and
lets a noise column in. A drop is held to the null of as many compared drops: taking the best
of many drops for a gain of 1e-9 let chance pick the column that goes. ``confirm=True`` also asks the forest with seed + 1 to back it (off:
beside the null it changed nothing). ``recheck_adds``:
when the search ends, each feature it brought in is judged for a drop, past the budget if need
be, and a drop that raises the judge's reward beyond the null is taken (a floating search's conditional
exclusion, done once at the end, so the end can only rise): a later add can make an earlier one
redundant, and the screen, or the budget's end, may have left that drop unjudged.

Why a screen and not the calibrated proxy orders the moves: on the robot data the proxy ranks
noise columns first among adds (an uncorrelated column dilutes the correlation penalty more
than it costs the proxy's score, not the forest's), so a proxy-ordered search spent a quarter
of its fits judging them."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxsel import bitmask
from jaxsel.reward.host import Reward
from jaxsel.reward.verdict_noise import expected_best_null
from jaxsel.search.config import POLISH_FITS

# A forest's fixed cost (fit set-up, prediction), in trees: robot data, fit + predict of 10,
# 20 and 100 trees took 0.059, 0.096 and 0.406 s, 0.15× and 0.24× of the full forest.
FOREST_COST = 5


@dataclasses.dataclass(frozen=True)
class PolishConfig:
    """The RF-verified polish's settings (``rf_polish``); the defaults and the measurements
    behind them are in ``docs/decisions.md``."""

    max_fits: float = POLISH_FITS  # budget in full RF fits (~0.4 s each on the robot data); 0: off
    per_round: int = 2  # moves judged in full per round, best screen first
    # An add must beat the current RF reward by this much (and the null): below one standard
    # deviation of the difference between two forests' verdicts on one
    # subset (0.0027–0.0038 on robot subsets).
    add_margin: float = 0.0025
    screen_trees: int = 10  # trees of the judge's forest that screen a move
    screen_tolerance: float = 0.01  # judge a move only if its screen is this close
    swaps: int = 16  # swaps searched once no flip gains
    recheck_adds: bool = True  # at the end, judge a drop of each feature the search added
    fixed_size: bool = False  # swaps only, so the subset keeps its size (``--k``)
    # The size rule after the polish (``search.evidence``): paired standard errors, and the
    # cap in the metric's units.
    size_tolerance: float = 1.0
    max_loss: float = 0.01
    # Hold every add and swap to the best chance gain of as many moves (module docstring).
    null: bool = True
    # Ask the second forest to back every add and swap: with the null it changed no default
    # subset on 25 outer splits (``docs/decisions.md``), so it is off.
    confirm: bool = False
    # Judge every move of a round before taking the best, instead of taking an already
    # judged one that gains: for a handful of moves (feature groups), where a greedy walk
    # through whichever moves calibration happened to judge can end a move from better.
    judge_every_move: bool = False


_DROP, _ADD, _SWAP = 0, 1, 2


def rf_polish(
    reward: Reward, mask, config: PolishConfig = PolishConfig(), log: dict | None = None
) -> tuple[np.ndarray, float]:
    """RF-verified local search from ``mask`` over single-feature flips (add or drop), then
    swaps once no flip gains, within ``config.max_fits`` RF fits (the search's rules: the
    module's docstring). ``fixed_size``: only swaps, from the start, and no recheck, so the
    subset keeps its size. Returns (subset, fits spent, screens and confirmations included).
    ``log``: counts ``null_refused`` (moves that beat the current subset but not the null)
    and keeps the largest ``null_margin`` a move had to clear."""
    cfg = config
    log = {} if log is None else log
    log.setdefault("null_refused", 0)
    log.setdefault("null_margin", 0.0)
    mask = np.array(mask, dtype=bool)
    current = float(reward.rf_reward(mask[None])["reward"][0])
    rejected: set[bytes] = set()
    (trees0, forests0), swaps = reward.rf_work(), cfg.fixed_size
    brought: list[int] = []  # features this search added and still holds, oldest first

    def spent() -> float:
        trees, forests = reward.rf_work()
        work = trees - trees0 + FOREST_COST * (forests - forests0)
        return work / (reward.config.rf_trees + FOREST_COST)

    while True:
        neigh, kind = _moves(reward, mask, cfg.swaps if swaps else 0, cfg.screen_trees)
        if cfg.fixed_size:
            neigh, kind = neigh[kind == _SWAP], kind[kind == _SWAP]
        keys = [bitmask.key_of(bitmask.pack_np(m)) for m in neigh]
        known = np.array([reward.rf_cached(m) for m in neigh], dtype=bool)
        if cfg.judge_every_move and not known.all() and spent() < cfg.max_fits:
            reward.rf_reward(neigh[~known])  # judged and cached
            known[:] = True
        margin = np.where(kind == _DROP, 1e-9, cfg.add_margin)
        if known.any():
            judged = np.full(len(neigh), -np.inf)
            judged[known] = reward.rf_reward(neigh[known])["reward"]
            judged[[k in rejected for k in keys]] = -np.inf
            passed = judged > current + margin
            if cfg.null and passed.any():
                passed &= _beats_null(reward, mask, neigh, kind, judged - current, passed, log)
            if passed.any():
                b = int(np.argmax(np.where(passed, judged, -np.inf)))
                if kind[b] == _DROP or (
                    spent() < cfg.max_fits
                    and (not cfg.confirm or _second_forest_agrees(reward, mask, neigh[b]))
                ):
                    kept = [f for f in brought if neigh[b][f]]
                    brought = kept + np.flatnonzero(neigh[b] & ~mask).tolist()
                    mask, current, swaps = neigh[b], float(judged[b]), cfg.fixed_size
                else:  # a new feature the second forest does not back, or no budget to ask
                    rejected.add(keys[b])
                continue
        if spent() >= cfg.max_fits:
            break
        pick = _promising(reward, mask, neigh[~known], margin[~known], cfg)
        if not len(pick):  # every promising move judged, none gains
            if swaps or not mask.any() or mask.all():
                break
            swaps = True
            continue
        reward.rf_reward(neigh[~known][pick])  # judged and cached
    if cfg.recheck_adds and not cfg.fixed_size:
        mask = _drop_redundant_adds(reward, mask, current, brought, cfg.null)
    return mask, spent()


def _beats_null(reward: Reward, mask, neigh, kind, gain, passed, log: dict) -> np.ndarray:
    """Which of the ``passed`` moves gain more than chance would: by more than the expected
    best of as many null moves of their kind (drops; adds and swaps) as the round compares, in
    paired standard errors of the move's verdict less ``mask``'s. A drop is held to it too:
    the best of many drops gains a little by chance alone, and the column it takes out is
    then chance's pick (the size rule, on fresh verdicts, is what makes the subset small)."""
    if not passed.any():
        return passed
    se = np.zeros(len(neigh))
    se[passed] = reward.rf_paired_standard_errors(mask, neigh[passed])
    z = np.where(
        kind == _DROP,
        expected_best_null(int((kind == _DROP).sum())),
        expected_best_null(int((kind != _DROP).sum())),
    )
    margin = z * float(reward.weights.lambda_cls) * se  # the reward's scale of the metric
    ok = gain > margin
    log["null_refused"] += int((passed & ~ok).sum())
    log["null_margin"] = max(log["null_margin"], float(margin[passed].max()))
    return passed & ok


def _promising(reward: Reward, mask, moves, margin, cfg: PolishConfig) -> np.ndarray:
    """Indices into ``moves`` worth a full judge, best screen first, at most ``per_round``:
    those whose screen less their margin is within ``screen_tolerance`` of ``mask``'s."""
    if not len(moves):
        return np.zeros(0, dtype=int)
    gain = reward.rf_screen(moves, cfg.screen_trees) - margin
    gain -= reward.rf_screen(mask[None], cfg.screen_trees)[0]
    near = np.flatnonzero(gain > -cfg.screen_tolerance)
    return near[np.argsort(-gain[near], kind="stable")[: cfg.per_round]]


def _drop_redundant_adds(reward: Reward, mask, current: float, brought: list[int], null: bool):
    """Drop, best first, each of the ``brought`` features whose drop raises the judge's reward
    of ``mask`` (``current``), by more than the best of as many null drops would with
    ``null``, until none does."""
    while brought:
        drops = mask[None] ^ np.eye(len(mask), dtype=bool)[brought]
        judged = reward.rf_reward(drops)["reward"]
        b = int(np.argmax(judged))
        margin = 1e-9
        if null:
            se = float(reward.rf_paired_standard_errors(mask, drops[b][None])[0])
            margin = max(margin, expected_best_null(len(brought)) * reward.weights.lambda_cls * se)
        if judged[b] <= current + margin:
            break
        mask, current = drops[b], float(judged[b])
        brought = brought[:b] + brought[b + 1 :]
    return mask


def _moves(reward: Reward, mask, swaps: int, screen_trees: int):
    """Neighbours of ``mask`` and their kinds: every single flip, plus ``swaps``
    swaps (drop one chosen feature, add one other), taken in turn from two rankings: the sum
    of the two flips' screens (the screens the flips already had, so wide tables stay cheap;
    robot data, seed 0's polish: the best of 90 swaps by the full judge ranks 7th by it) and
    the calibrated proxy, one batched call for every swap. The sum misranks substitutes, one
    power feature for another: on the robot data with ``--seed 2`` the judge rates
    − max_psd + total_power +0.0063 over the subset (the second forest +0.0137), yet it is
    not among the sum's 16 (the polish ends without judging it, even at 40 fits); with the
    proxy's ranking joined the polish takes it (0.6313 → 0.6376). A forced feature is never
    dropped."""
    d, free = len(mask), ~reward.forced
    flips = np.eye(d, dtype=bool)
    full = mask[None] ^ flips  # every single flip, indexed by feature
    neigh, kind = full[free], np.where(mask, _DROP, _ADD)[free]
    drops, adds = np.flatnonzero(mask & free), np.flatnonzero(~mask)
    if not swaps or not len(drops) or not len(adds):  # no swap from the empty or the full set
        return neigh, kind
    screen = np.full(d, -np.inf)
    screen[free] = reward.rf_screen(neigh, screen_trees)
    by_sum = np.argsort(-(screen[drops][:, None] + screen[adds][None, :]), axis=None, kind="stable")
    every = (full[drops][:, None, :] ^ flips[adds][None, :, :]).reshape(-1, d)
    by_proxy = np.argsort(-reward.proxy(every)["reward"], kind="stable")
    best = list(dict.fromkeys(np.stack([by_sum, by_proxy], axis=1).ravel().tolist()))[:swaps]
    i, j = np.unravel_index(best, (len(drops), len(adds)))
    swapped = full[drops[i]] ^ flips[adds[j]]
    return np.concatenate([neigh, swapped]), np.concatenate([kind, np.full(len(swapped), _SWAP)])


def polish(
    reward: Reward, start, config: PolishConfig, log: dict | None = None
) -> tuple[np.ndarray, float, int]:
    """``rf_polish`` from ``start`` and, when the judge has already scored a better subset
    (calibration during training), from that one too, each with the full budget; the better
    end wins (where the search ends depends on where it starts). Returns (subset, fits spent,
    starts polished)."""
    if not config.max_fits:
        return np.array(start, dtype=bool), 0.0, 1
    first = float(reward.rf_reward(np.asarray(start, bool)[None])["reward"][0])
    size = int(np.sum(start)) if config.fixed_size else None
    known = best_judged(reward, exclude=start, size=size)
    starts = [start] if known is None or known[0] <= first else [start, known[1]]
    ends, fits = [], 0.0
    for s in starts:
        end, spent = rf_polish(reward, s, config, log)
        ends.append(end)
        fits += spent
    return ends[int(np.argmax(reward.rf_reward(np.stack(ends))["reward"]))], fits, len(starts)


def best_judged(
    reward: Reward, exclude=None, size: int | None = None
) -> tuple[float, np.ndarray] | None:
    """(RF reward, subset) of the best subset the judge has scored so far (calibration during
    training, verification), ``exclude`` aside, of ``size`` features if given; None if there is
    none. Free: every verdict is cached. Only subsets that hold the forced features."""
    masks = reward.rf_scored_masks()
    masks = masks[(masks | ~reward.forced).all(1)]  # with every forced feature
    if exclude is not None:
        masks = masks[~(masks == np.asarray(exclude, bool)).all(1)]
    masks = masks[masks.any(1)]
    if size is not None:
        masks = masks[masks.sum(1) == size]
    if not len(masks):
        return None
    r = reward.rf_reward(masks)["reward"]
    return float(r.max()), masks[int(np.argmax(r))]


def _second_forest_agrees(reward: Reward, mask, candidate) -> bool:
    """Whether the judge with forest seed + 1 also scores ``candidate`` above ``mask``."""
    r = reward.rf_reward(np.stack([mask, candidate]), second_forest=True)["reward"]
    return bool(r[1] > r[0])
