"""Derive the feature subset from trained policies, RF-verify it, and measure it on test rows.

For each agent: deterministic (argmax) rollouts from the empty set and from random starts give
candidate subsets, each also polished by a hill climb of single-feature flips on the calibrated
proxy (cheap: one batched call per round); the per-feature score is the mean step reward when the policy added that
feature (the paper's feature score). The best candidates by proxy reward, with each agent's
best-seen subset, are re-scored by the RandomForest judge on the reward's held-out rows; the
best by RF reward wins, and a short RF-verified local search of single-feature flips (tried in
the proxy's order, a fixed budget of RF fits) polishes it. The winner and the all-features
baseline are then measured once on
the dataset's test split (RF fitted on the train split), which selection never looked at.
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
from jaxsel.ppo import greedy_rollout
from jaxsel.reward import METRICS, Reward, classification_metrics_np

# RF fits of the polish (~0.4 s each on the robot data). Measured over agent seeds 0-3 of the
# default run (experiments/seed_sweep.py): 12 fits → mean RF reward 0.6550, 40 → 0.6660
# (greedy forward selection on the RF reward: 0.6648), at 13 s more per run.
POLISH_FITS = 40
# An add must beat the current RF reward by this much to be taken (and a second forest must
# back it): below one standard deviation of the difference between two forests' verdicts on
# one subset, 0.0027 over 10 robot subsets of 4-8 real features and 0.0038 over 60 random
# ones (`bench_reward.py --quick --only agreement --datasets robot --judge-noise`). Without
# it a noise column entered the default run's subset on a chance gain of 0.0015 that a
# second forest reversed.
ADD_MARGIN = 0.0025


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


def rf_polish(
    reward: Reward, mask, max_fits: int, per_round: int = 4, add_margin: float = ADD_MARGIN
) -> tuple[np.ndarray, int]:
    """RF-verified local search from ``mask`` over single-feature flips (add or drop), then
    swaps once no flip gains.

    Flips the judge has already scored are free and taken first when they beat the current RF
    reward; otherwise unscored flips are RF-scored ``per_round`` at a time, drops before adds
    (the count penalty favours them: on a PPO subset of the robot data a third of the drops
    gained, a seventh of the adds), each side in the calibrated proxy's order; the search moves
    to the best of a round when it beats the current subset, until ``max_fits`` new RF fits are
    spent or every move has been judged. When every flip is judged and none gains, swaps
    (drop one chosen feature, add one of the ``SWAP_ADDS`` best adds by the proxy) are judged
    the same way, in the proxy's order: a single-flip optimum of the judge can be one swap
    from a better one (robot data, agent seed 0, 80 fits: 0.6626 → 0.6655, max swapped for
    max_psd; the default 40 are spent before swaps there). An add or a swap must win by more
    than ``add_margin`` and be confirmed by a second forest (seed + 1) on the same rows, or it
    is set aside: one forest's verdicts on two subsets differ by chance by up to ~0.007 on the
    robot data, enough to let a noise column in. Returns (subset, RF fits spent, confirmations
    included). The proxy ranks, the judge decides: their optima differ, and a few judged moves
    recover part of that gap at ~0.4 s per fit."""
    mask = np.array(mask, dtype=bool)
    current = float(reward.rf_reward(mask[None])["reward"][0])
    rejected: set[bytes] = set()
    spent, swaps = 0, False

    def fits_of(call):
        nonlocal spent
        before = len(reward.rf_cache) + len(reward.rf_second_cache)
        out = call()
        spent += len(reward.rf_cache) + len(reward.rf_second_cache) - before
        return out

    while True:
        neigh, kind = _moves(reward, mask, swaps)
        keys = [bitmask.key_of(bitmask.pack_np(m)) for m in neigh]
        known = np.array([reward.rf_cached(m) for m in neigh])
        if known.any():
            judged = np.full(len(neigh), -np.inf)
            judged[known] = reward.rf_reward(neigh[known])["reward"]
            judged[[k in rejected for k in keys]] = -np.inf
            passed = judged > current + np.where(kind == _DROP, 1e-9, add_margin)
            if passed.any():
                b = int(np.argmax(np.where(passed, judged, -np.inf)))
                if kind[b] == _DROP or (
                    spent < max_fits and _second_forest_agrees(reward, mask, neigh[b], fits_of)
                ):
                    mask, current, swaps = neigh[b], float(judged[b]), False
                else:  # a new feature the second forest does not back, or no budget to ask
                    rejected.add(keys[b])
                continue
        if spent >= max_fits:
            return mask, spent
        if known.all():
            if swaps or not mask.any() or mask.all():
                return mask, spent
            swaps = True
            continue
        fresh = np.flatnonzero(~known)
        rank = np.lexsort((-reward.proxy(neigh[fresh])["reward"], kind[fresh]))
        order = fresh[rank]  # drops first (backward elimination), then adds, then swaps
        pick = order[: min(per_round, max_fits - spent)]
        fits_of(lambda picked=neigh[pick]: reward.rf_reward(picked))  # judged and cached


SWAP_ADDS = 8  # adds (best by the proxy) that swaps pair with each chosen feature
_DROP, _ADD, _SWAP = 0, 1, 2


def _moves(reward: Reward, mask, swaps: bool):
    """Neighbours of ``mask`` and their kinds: every single flip, plus (``swaps``) each chosen
    feature swapped for one of the ``SWAP_ADDS`` adds the proxy likes best (|S|·8 subsets, not
    |S|·(d − |S|), so wide tables stay cheap)."""
    flips = np.eye(len(mask), dtype=bool)
    neigh = mask[None] ^ flips
    kind = np.where(mask, _DROP, _ADD)
    if not swaps:
        return neigh, kind
    adds = np.flatnonzero(~mask)
    best = adds[np.argsort(-reward.proxy(neigh[adds])["reward"], kind="stable")[:SWAP_ADDS]]
    swapped = (neigh[mask][:, None] ^ flips[best][None]).reshape(-1, len(mask))
    return np.concatenate([neigh, swapped]), np.concatenate([kind, np.full(len(swapped), _SWAP)])


def _second_forest_agrees(reward: Reward, mask, candidate, fits_of) -> bool:
    """Whether the judge with forest seed + 1 also scores ``candidate`` above ``mask``."""
    pair = np.stack([mask, candidate])
    r = fits_of(lambda: reward.rf_reward(pair, second_forest=True)["reward"])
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
    before, agent, mask = winner
    mask, fits = rf_polish(reward, mask, polish_fits)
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
            "rf_reward_before": before,
            "rf_reward_after": float(rf["reward"][0]),
        },
    )


def heldout_metrics(dataset, mask, seed: int = 0, trees: int = 100) -> dict:
    """RF(trees) fitted on the train split with the masked columns, scored on the test split."""
    mask = np.asarray(mask, dtype=bool)
    tr, te = dataset.train(), dataset.test()
    if not mask.any():
        pred = np.full(len(te.y), np.bincount(tr.y).argmax())
    else:
        rf = RandomForestClassifier(n_estimators=trees, random_state=seed, n_jobs=-1)
        rf.fit(tr.X[:, mask], tr.y)
        pred = rf.predict(te.X[:, mask])
    vals = classification_metrics_np(te.y, pred, dataset.n_classes)
    return {name: float(v) for name, v in zip(METRICS, vals, strict=True)}
