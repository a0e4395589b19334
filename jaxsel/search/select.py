"""Derive the feature subset from trained policies, RF-verify it, and measure it on test rows.

For each agent: deterministic (argmax) rollouts from the empty set and from random starts give
candidate subsets, each also polished by a hill climb of single-feature flips on the calibrated
proxy (cheap: batched calls); the per-feature score is the mean step reward when the policy
added that feature (the paper's feature score). The best candidates by proxy reward, with each
agent's best-seen subset, are re-scored by the RandomForest judge on the reward's held-out
rows; the best by RF reward wins, and an RF-verified local search of flips and swaps polishes
it (moves screened by the judge's first trees, the promising ones judged in full, within a
budget of RF fits, then a recheck of the features it added for a drop) — and, if the judge
already scored a better subset during training, that one too, the better end kept. The winner
and the all-features baseline are then measured once on the dataset's test split (RF fitted on
the train split), which selection never looked at.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from sklearn.ensemble import RandomForestClassifier

from jaxsel import bitmask
from jaxsel import env as E
from jaxsel.agents.ppo import greedy_rollout
from jaxsel.reward import METRICS
from jaxsel.reward.host import Reward
from jaxsel.reward.metrics import classification_metrics_np


@dataclasses.dataclass
class Selection:
    mask: np.ndarray  # (d,) bool
    agent: int  # index of the agent whose candidate won
    feature_scores: np.ndarray  # (d,) of the winning agent; NaN where never added
    rf: dict  # RF judge on the reward's held-out rows (reward, metrics…)
    proxy: dict  # calibrated proxy on the same rows
    agents: list  # per agent: best RF-verified reward, its subset, n candidates
    candidates: int
    polish: dict  # the RF-verified local search from the winner: fits spent, reward before/after


def feature_scores(reward_sum, count) -> np.ndarray:
    """Mean step reward when each feature was added; NaN for features never added."""
    reward_sum = np.asarray(reward_sum, dtype=np.float64)
    count = np.asarray(count, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, reward_sum / np.maximum(count, 1), np.nan)


def candidate_words(net_params, hidden, env_params: E.EnvParams, key, n_random: int):
    """Greedy final subsets from the empty set and ``n_random`` Bernoulli(init_p) starts."""
    d = env_params.n_features
    starts = jax.random.bernoulli(key, env_params.init_p, (n_random, d))
    starts = jnp.concatenate([jnp.zeros((1, d), bool), starts])
    words = bitmask.pack(starts)
    roll = jax.vmap(lambda w: greedy_rollout(net_params, hidden, env_params, w)[0])
    return roll(words)


@functools.lru_cache(maxsize=8)
def _candidates_fn(hidden: tuple, n_random: int):
    """Jitted candidate rollouts for all agents, built once per network shape."""
    return jax.jit(
        jax.vmap(
            lambda p, k, env_params: candidate_words(p, hidden, env_params, k, n_random),
            in_axes=(0, 0, None),
        )
    )


def hill_climb(reward: Reward, masks, max_rounds: int | None = None) -> np.ndarray:
    """Polish subsets by single-feature flips (add or drop) while the calibrated proxy reward
    rises: one batched proxy call per round for all candidates and all their neighbours."""
    masks = np.array(masks, dtype=bool)
    n, d = masks.shape
    current = reward.proxy(masks)["reward"]
    flips = np.eye(d, dtype=bool)
    for _ in range(max_rounds or 2 * d):
        neigh = masks[:, None, :] ^ flips[None]  # (n, d, d)
        scores = reward.proxy(neigh.reshape(n * d, d))["reward"].reshape(n, d)
        best = scores.argmax(axis=1)
        gain = scores[np.arange(n), best] > current + 1e-7
        if not gain.any():
            break
        masks[gain] = neigh[gain, best[gain]]
        current = np.where(gain, scores[np.arange(n), best], current)
    return masks


# A forest's fixed cost (fit set-up, prediction), in trees: robot data, fit + predict of 10,
# 20 and 100 trees took 0.059, 0.096 and 0.406 s, 0.15× and 0.24× of the full forest.
FOREST_COST = 5


@dataclasses.dataclass(frozen=True)
class PolishConfig:
    """The RF-verified polish's settings (``rf_polish``); the defaults and the measurements
    behind them are in ``docs/decisions.md``."""

    max_fits: float = 20  # budget in full RF fits (~0.4 s each on the robot data); 0: off
    per_round: int = 2  # moves judged in full per round, best screen first
    # An add must beat the current RF reward by this much (and a second forest must back it):
    # below one standard deviation of the difference between two forests' verdicts on one
    # subset (0.0027–0.0038 on robot subsets).
    add_margin: float = 0.0025
    screen_trees: int = 10  # trees of the judge's forest that screen a move
    screen_tolerance: float = 0.01  # judge a move only if its screen is this close
    swaps: int = 16  # swaps searched once no flip gains
    recheck_adds: bool = True  # at the end, judge a drop of each feature the search added


POLISH_FITS = int(PolishConfig.max_fits)
_DROP, _ADD, _SWAP = 0, 1, 2


def rf_polish(
    reward: Reward, mask, config: PolishConfig = PolishConfig()
) -> tuple[np.ndarray, float]:
    """RF-verified local search from ``mask`` over single-feature flips (add or drop), then
    swaps once no flip gains.

    Moves the judge has already scored are free and taken first when they beat the current RF
    reward. Otherwise every unscored move is screened by the judge's first ``screen_trees``
    trees (``Reward.rf_screen``), and those whose screen, less the margin they must clear, is
    within ``screen_tolerance`` of the current subset's are grown to the full judge, best
    first, ``per_round`` at a time; the search moves to the best judged move that beats the
    current subset, until ``max_fits`` are spent or no unjudged move is within the tolerance.
    The cost is counted in full fits, by trees grown plus ``FOREST_COST`` per forest: a screen
    of 10 of 100 trees costs 15/105 of a fit, and the round that crosses the budget finishes.
    When no flip is left to judge, the ``swaps`` most promising swaps (drop one chosen
    feature, add one other) are searched the same way: a single-flip optimum of the judge can
    be one swap from a better one. An add or a swap must win by more than ``add_margin`` and be
    confirmed by a second forest (seed + 1) on the same rows, or it is set aside: one forest's
    verdicts on two subsets differ by chance by up to ~0.007 on the robot data, enough to let
    a noise column in. ``recheck_adds``: when the search ends, each feature it brought in is
    judged for a drop, past the budget if need be, and a drop that raises the judge's reward
    is taken (a floating search's conditional exclusion, done once at the end, so the end can
    only rise): a later add can make an earlier one redundant, and the screen, or the budget's
    end, may have left that drop unjudged. Returns (subset, fits spent, screens and
    confirmations included).

    Why a screen and not the calibrated proxy: on the robot data the proxy ranks noise
    columns first among adds (an uncorrelated column dilutes the correlation penalty more than
    it costs the proxy's score, not the forest's), so a proxy-ordered search spent a quarter of
    its fits judging them."""
    cfg = config
    mask = np.array(mask, dtype=bool)
    current = float(reward.rf_reward(mask[None])["reward"][0])
    rejected: set[bytes] = set()
    (trees0, forests0), swaps = reward.rf_work(), False
    brought: list[int] = []  # features this search added and still holds, oldest first

    def spent() -> float:
        trees, forests = reward.rf_work()
        work = trees - trees0 + FOREST_COST * (forests - forests0)
        return work / (reward.config.rf_trees + FOREST_COST)

    while True:
        neigh, kind = _moves(reward, mask, cfg.swaps if swaps else 0, cfg.screen_trees)
        keys = [bitmask.key_of(bitmask.pack_np(m)) for m in neigh]
        known = np.array([reward.rf_cached(m) for m in neigh])
        margin = np.where(kind == _DROP, 1e-9, cfg.add_margin)
        if known.any():
            judged = np.full(len(neigh), -np.inf)
            judged[known] = reward.rf_reward(neigh[known])["reward"]
            judged[[k in rejected for k in keys]] = -np.inf
            passed = judged > current + margin
            if passed.any():
                b = int(np.argmax(np.where(passed, judged, -np.inf)))
                if kind[b] == _DROP or (
                    spent() < cfg.max_fits and _second_forest_agrees(reward, mask, neigh[b])
                ):
                    kept = [f for f in brought if neigh[b][f]]
                    brought = kept + np.flatnonzero(neigh[b] & ~mask).tolist()
                    mask, current, swaps = neigh[b], float(judged[b]), False
                else:  # a new feature the second forest does not back, or no budget to ask
                    rejected.add(keys[b])
                continue
        if spent() >= cfg.max_fits:
            break
        fresh = np.flatnonzero(~known)
        if len(fresh):
            gain = reward.rf_screen(neigh[fresh], cfg.screen_trees) - margin[fresh]
            gain -= reward.rf_screen(mask[None], cfg.screen_trees)[0]
            near = gain > -cfg.screen_tolerance
            fresh, gain = fresh[near], gain[near]
        if not len(fresh):  # every promising move judged, none gains
            if swaps or not mask.any() or mask.all():
                break
            swaps = True
            continue
        pick = fresh[np.argsort(-gain, kind="stable")[: cfg.per_round]]
        reward.rf_reward(neigh[pick])  # judged and cached
    if cfg.recheck_adds:
        mask = _drop_redundant_adds(reward, mask, current, brought)
    return mask, spent()


def _drop_redundant_adds(reward: Reward, mask, current: float, brought: list[int]):
    """Drop, best first, each of the ``brought`` features whose drop raises the judge's reward
    of ``mask`` (``current``), until none does."""
    while brought:
        drops = mask[None] ^ np.eye(len(mask), dtype=bool)[brought]
        judged = reward.rf_reward(drops)["reward"]
        b = int(np.argmax(judged))
        if judged[b] <= current + 1e-9:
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
    proxy's ranking joined the polish takes it (0.6313 → 0.6376)."""
    flips = np.eye(len(mask), dtype=bool)
    neigh = mask[None] ^ flips
    kind = np.where(mask, _DROP, _ADD)
    if not swaps:
        return neigh, kind
    drops, adds = np.flatnonzero(mask), np.flatnonzero(~mask)
    screen = reward.rf_screen(neigh, screen_trees)
    by_sum = np.argsort(-(screen[drops][:, None] + screen[adds][None, :]), axis=None, kind="stable")
    every = (neigh[drops][:, None, :] ^ flips[adds][None, :, :]).reshape(-1, len(mask))
    by_proxy = np.argsort(-reward.proxy(every)["reward"], kind="stable")
    best = list(dict.fromkeys(np.stack([by_sum, by_proxy], axis=1).ravel().tolist()))[:swaps]
    i, j = np.unravel_index(best, (len(drops), len(adds)))
    swapped = neigh[drops[i]] ^ flips[adds[j]]
    return np.concatenate([neigh, swapped]), np.concatenate([kind, np.full(len(swapped), _SWAP)])


def polish(reward: Reward, start, config: PolishConfig) -> tuple[np.ndarray, float, int]:
    """``rf_polish`` from ``start`` and, when the judge has already scored a better subset
    (calibration during training), from that one too, each with the full budget; the better
    end wins (where the search ends depends on where it starts). Returns (subset, fits spent,
    starts polished)."""
    if not config.max_fits:
        return np.array(start, dtype=bool), 0.0, 1
    first = float(reward.rf_reward(np.asarray(start, bool)[None])["reward"][0])
    known = best_judged(reward, exclude=start)
    starts = [start] if known is None or known[0] <= first else [start, known[1]]
    ends, fits = [], 0.0
    for s in starts:
        end, spent = rf_polish(reward, s, config)
        ends.append(end)
        fits += spent
    return ends[int(np.argmax(reward.rf_reward(np.stack(ends))["reward"]))], fits, len(starts)


def best_judged(reward: Reward, exclude=None) -> tuple[float, np.ndarray] | None:
    """(RF reward, subset) of the best subset the judge has scored so far (calibration during
    training, verification), ``exclude`` aside; None if there is none. Free: every verdict is
    cached."""
    masks = reward.rf_scored_masks()
    if exclude is not None:
        masks = masks[~(masks == np.asarray(exclude, bool)).all(1)]
    masks = masks[masks.any(1)]
    if not len(masks):
        return None
    r = reward.rf_reward(masks)["reward"]
    return float(r.max()), masks[int(np.argmax(r))]


def _second_forest_agrees(reward: Reward, mask, candidate) -> bool:
    """Whether the judge with forest seed + 1 also scores ``candidate`` above ``mask``."""
    r = reward.rf_reward(np.stack([mask, candidate]), second_forest=True)["reward"]
    return bool(r[1] > r[0])


def select(
    reward: Reward,
    runner,
    env_params: E.EnvParams,
    hidden,
    seeds,
    n_random: int = 16,
    verify_top: int = 6,
    polish_fits: int = POLISH_FITS,
) -> Selection:
    """Pick the subset from a (stacked, leading agent axis) runner state."""
    d = reward.n_features
    n_agents = int(np.asarray(runner.update).shape[0])
    if n_agents > 1:  # a grid: RF-verify fewer candidates per agent (each costs one RF fit)
        verify_top = min(verify_top, 2)
    keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(int(s)), 7) for s in seeds])
    cand = _candidates_fn(tuple(hidden), n_random)(runner.params, keys, env_params)
    cand = np.asarray(cand)  # (A, 1 + n_random, W)
    best = np.asarray(runner.best_words)  # (A, W)
    agents = []
    winner = None
    for a in range(n_agents):
        masks = bitmask.unpack_np(np.concatenate([cand[a], best[a][None]]), d)
        masks = np.unique(np.concatenate([masks, hill_climb(reward, masks)]), axis=0)
        proxy_r = reward.proxy(masks)["reward"]
        top = masks[np.argsort(-proxy_r, kind="stable")[:verify_top]]
        rf = reward.rf_reward(top)
        i = int(np.argmax(rf["reward"]))
        agents.append(
            {
                "agent": a,
                "rf_reward": float(rf["reward"][i]),
                "rf_f1": float(rf["metrics"][i, 3]),
                "mask": top[i],
                "candidates": int(len(masks)),
            }
        )
        if winner is None or rf["reward"][i] > winner[0]:
            winner = (float(rf["reward"][i]), a, top[i])
    before, agent, start = winner
    mask, fits, starts = polish(reward, start, PolishConfig(max_fits=polish_fits))
    rf = reward.rf_reward(mask[None])
    proxy = reward.proxy(mask[None])
    scores = feature_scores(runner.feature_reward_sum[agent], runner.feature_count[agent])
    return Selection(
        mask=mask,
        agent=agent,
        feature_scores=scores,
        rf={k: np.asarray(v)[0] for k, v in rf.items()},
        proxy={k: np.asarray(v)[0] for k, v in proxy.items()},
        agents=agents,
        candidates=sum(x["candidates"] for x in agents),
        polish={
            "rf_fits": fits,
            "starts": starts,
            "rf_reward_before": before,
            "rf_reward_after": float(rf["reward"][0]),
        },
    )


def heldout_metrics(dataset, mask, seed: int = 0, trees: int = 100, n_jobs: int = -1) -> dict:
    """RF(trees) fitted on the train split with the masked columns, scored on the test split.
    The forest, and so the result, does not depend on ``n_jobs``."""
    mask = np.asarray(mask, dtype=bool)
    tr, te = dataset.train(), dataset.test()
    if not mask.any():
        pred = np.full(len(te.y), np.bincount(tr.y).argmax())
    else:
        rf = RandomForestClassifier(n_estimators=trees, random_state=seed, n_jobs=n_jobs)
        rf.fit(tr.X[:, mask], tr.y)
        pred = rf.predict(te.X[:, mask])
    vals = classification_metrics_np(te.y, pred, dataset.n_classes)
    return {name: float(v) for name, v in zip(METRICS, vals, strict=True)}
