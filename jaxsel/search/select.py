"""Derive the feature subset from trained policies, RF-verify it, and measure it on test rows.

For each agent the candidates (``jaxsel.search.candidates``) with its best-seen subset are
ranked by the calibrated proxy; the best few are re-scored by the RandomForest judge on the
reward's held-out rows; the best by RF reward wins and is polished (``jaxsel.search.polish``).
The winner is measured on the dataset's test split, which selection never looked at, by
``jaxsel.search.heldout``.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxsel import bitmask, distributed
from jaxsel import env as E
from jaxsel.groups import FeatureGroups
from jaxsel.reward.host import Reward
from jaxsel.reward.metrics import headline, metric_names
from jaxsel.search.candidates import candidates_fn, feature_scores, hill_climb
from jaxsel.search.config import POLISH_FITS, SelectionConfig
from jaxsel.search.fixed_size import resize, swap_climb
from jaxsel.search.group_space import GroupSpace
from jaxsel.search.polish import PolishConfig, polish
from jaxsel.search.size_curve import choose_size


@dataclasses.dataclass
class Selection:
    mask: np.ndarray  # (d,) bool
    agent: int  # index of the agent whose candidate won
    feature_scores: np.ndarray  # (d,) of the winning agent; NaN where never added
    rf: dict  # RF judge on the reward's held-out rows (reward, metrics…)
    proxy: dict  # calibrated proxy on the same rows
    agents: list  # per agent: best RF-verified reward, its subset, n candidates
    candidates: int
    start: np.ndarray  # (d,) bool: the winner before the polish (what polish_fits=0 selects)
    polish: dict  # the RF-verified local search from the winner: fits spent, reward before/after
    count_penalty: float = 0.0  # the λ it was selected under
    # The size rule's curve (``search.size_curve``): per size its subset (``mask``, columns),
    # searched and fresh scores, paired SE to the best, ``best`` and ``chosen``; empty for ``k``.
    size_curve: list = dataclasses.field(default_factory=list)
    # Where the agents' count penalties differ (a front): one Selection per distinct λ, in
    # increasing λ, this one among them; else empty.
    front: list = dataclasses.field(default_factory=list)


def select(
    reward: Reward,
    runner,
    env_params: E.EnvParams,
    policy,
    seeds,
    selection_starts: int = SelectionConfig.selection_starts,
    verify_top: int = SelectionConfig.verify_top,
    polish_fits: int = SelectionConfig.polish_fits,
    progress=None,
    count_penalties=None,
    k: int | None = None,
    front_polish_fits: float = 0,
    groups: FeatureGroups | None = None,
    size_tolerance: float = 1.0,
    max_loss: float = 0.01,
) -> Selection:
    """Pick the subset from a (stacked, leading agent axis) runner state whose networks
    ``policy`` applies (``ppo.policy_logits``). ``progress``: a tqdm-like bar, advanced once
    per agent verified and once per polish. Each agent's ``verify_top`` best candidates are
    RF-verified, 2 in a grid.

    ``count_penalties``: each agent's λ (default: the reward's for all). Agents are judged by
    the reward under their own λ and the best of each λ is polished under it: the reward's own
    λ (or the nearest) with ``polish_fits``, first, the others with ``front_polish_fits``
    (their searches then take its verdicts for free). The returned selection is the reward's
    own λ's (or, when that is not among them, the subset the reward's own weights judge best)
    with every λ's in ``front``. ``k``: every candidate is brought to exactly k features and
    searched by swaps (``fixed_size``), as is the polish. ``groups``: every search flips whole
    groups (``GroupSpace``; ``k`` then counts groups); the selection is still of columns."""
    bar = progress if progress is not None else _NoBar()
    n_agents = int(np.asarray(runner.update).shape[0])
    own = float(reward.weights.count_penalty)
    lams = np.full(n_agents, own) if count_penalties is None else np.asarray(count_penalties)
    if n_agents > 1:  # a grid: RF-verify fewer candidates per agent (each costs one RF fit)
        verify_top = min(verify_top, 2)
    views = {lam: reward.with_count_penalty(lam) for lam in np.unique(lams)}
    space = GroupSpace(reward, groups) if groups is not None else reward
    spaces = {lam: space.with_count_penalty(lam) for lam in views}
    to_columns = groups.expand if groups is not None else lambda m: m
    bar.set_postfix_str(f"proxy {'swaps' if k else 'hill-climb'} of every agent's candidates")
    shortlists = _shortlists(
        reward,
        runner,
        env_params,
        policy,
        seeds,
        selection_starts,
        verify_top,
        k,
        groups,
        spaces,
        lams,
    )
    reward.rf_metrics(to_columns(np.concatenate([top for top, _ in shortlists])))
    agents, winners = _verified(shortlists, spaces, lams, bar)
    config = PolishConfig(
        max_fits=polish_fits,
        fixed_size=k is not None,
        size_tolerance=size_tolerance,
        max_loss=max_loss,
    )
    if groups is not None:  # a handful of group moves: each judged before one is taken
        config = dataclasses.replace(config, judge_every_move=True)
    points = []
    for i, (lam, budget) in enumerate(polish_plan(list(winners), own, config, front_polish_fits)):
        bar.set_postfix_str("RF polish" if len(winners) == 1 else f"RF polish, λ = {lam:g}")
        sized = i == 0  # the size curve is the main λ's; a front's other points are its λ's
        points.append(
            _polished(views[lam], spaces[lam], winners[lam], budget, runner, to_columns, lam, sized)
        )
        bar.update(1)
    for x in agents:
        x["mask"] = to_columns(x["mask"])
    seen = sum(x["candidates"] for x in agents)
    points = [dataclasses.replace(p, agents=agents, candidates=seen) for p in points]
    if len(points) == 1:
        return points[0]
    points = best_of_front(sorted(points, key=lambda p: p.count_penalty), views)
    mine = [p for p in points if p.count_penalty == own]
    if mine:
        chosen = mine[0]
    else:
        by_own = reward.rf_reward(np.stack([p.mask for p in points]))["reward"]
        chosen = points[int(np.argmax(by_own))]
    return dataclasses.replace(chosen, front=points)


def _verified(shortlists, spaces, lams, bar) -> tuple[list[dict], dict]:
    """Each agent's shortlist RF-verified under its own λ (``pick``), and per λ the best
    agent's (RF reward, agent, mask)."""
    agents, winners = [], {}
    for a, (top, n_candidates) in enumerate(shortlists):
        bar.set_postfix_str(f"agent {a}: RF check")
        agents.append({"agent": a, **pick(spaces[lams[a]], top, n_candidates)})
        bar.update(1)
        w = winners.get(lams[a])
        if w is None or agents[-1]["rf_reward"] > w[0]:
            winners[lams[a]] = (agents[-1]["rf_reward"], a, agents[-1]["mask"])
    return agents, winners


def _shortlists(
    reward, runner, env_params, policy, seeds, selection_starts, verify_top, k, groups, spaces, lams
) -> list:
    """Each agent's (top candidates by the proxy, candidates seen): its policy's rollouts and
    its best subset, climbed. Each process climbs its own agents' candidates; every process
    gets every shortlist, and the judge then fits all of them in one batch (shared out over
    the processes too)."""
    d = reward.n_features
    n_agents = len(lams)
    keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(int(s)), 7) for s in seeds])
    cand = candidates_fn(policy, selection_starts)(runner.params, keys, env_params)
    cand = np.asarray(cand)  # (A, 1 + selection_starts, W)
    best = np.asarray(runner.best_words)  # (A, W)
    width = d if groups is None else groups.n_groups

    def agent_shortlist(a):
        masks = bitmask.unpack_np(np.concatenate([cand[a], best[a][None]]), d)
        if groups is not None:
            masks = groups.project(masks)
        return _packed(*shortlist(spaces[lams[a]], masks, verify_top, k), verify_top, width)

    rows = distributed.spread_rows(
        list(range(n_agents)),
        [a % distributed.process_count() for a in range(n_agents)],
        agent_shortlist,
        verify_top * width + 2,
    )
    return [_unpacked(row, width) for row in rows]


def _polished(view, space, winner, budget, runner, to_columns, lam, sized=True) -> Selection:
    """The polish of one λ's winning agent's subset, judged under that λ (``view``), and with
    ``sized`` the size rule's choice off its size curve."""
    before, agent, start = winner
    t0 = time.perf_counter()
    log: dict = {}
    mask, fits, starts = polish(space, start, budget, log)
    curve = []
    if sized and not budget.fixed_size:  # ``k`` fixes the size; else the evidence picks it
        mask, log["size_rule"] = choose_size(space, mask, budget.size_tolerance, budget.max_loss)
        curve = [p | {"mask": to_columns(p["mask"])} for p in log["size_rule"].pop("curve")]
    mask, start = to_columns(mask), to_columns(start)
    polish_s = time.perf_counter() - t0
    rf = view.rf_reward(mask[None])
    proxy = view.proxy(mask[None])
    return Selection(
        mask=mask,
        agent=agent,
        feature_scores=feature_scores(
            runner.feature_reward_sum[agent], runner.feature_count[agent]
        ),
        rf={k_: np.asarray(v)[0] for k_, v in rf.items()},
        proxy={k_: np.asarray(v)[0] for k_, v in proxy.items()},
        agents=[],
        candidates=0,
        start=np.asarray(start, bool),
        polish={
            "rf_fits": fits,
            "starts": starts,
            "seconds": round(polish_s, 3),
            "rf_reward_before": before,
            "rf_reward_after": float(rf["reward"][0]),
            **log,
        },
        count_penalty=float(lam),
        size_curve=curve,
    )


def polish_plan(
    lams: list, own: float, config: PolishConfig, front_polish_fits: float = 0
) -> list[tuple[float, PolishConfig]]:
    """The order and budgets of a front's polishes: the reward's own λ (or the nearest) first
    with ``config``, whose verdicts the judge then holds for the others' free moves; every other
    λ in increasing order with ``front_polish_fits``. Eight full polishes made the robot front
    cost 6× one run's RF time (``docs/decisions.md``)."""
    main = main_lambda(lams, own)
    side = dataclasses.replace(config, max_fits=front_polish_fits)
    rest = sorted(lam for lam in lams if lam != main)
    return [(main, config), *((lam, side) for lam in rest)]


def main_lambda(lams, own: float) -> float:
    """The λ a front polishes fully: the reward's own, or the nearest (the smaller on a tie)."""
    return min(np.unique(lams), key=lambda lam: (abs(lam - own), lam))


def best_of_front(points: list[Selection], views: dict) -> list[Selection]:
    """Each λ's point made the best, by the judge under that λ, of every point's subset: all
    of them are judged already (free), and over one shared pool a larger λ never picks a
    larger subset (the argmax of a score less λ·k), where separate searches can end apart. A
    point keeps its own subset unless another's is strictly better under its λ; the point the
    size rule chose (it has a size curve) keeps its own."""
    masks = np.stack([p.mask for p in points])
    out = []
    for i, p in enumerate(points):
        view = views[p.count_penalty]
        r = view.rf_reward(masks)["reward"]
        j = int(np.argmax(r))
        if r[j] <= r[i] or p.size_curve:
            out.append(p)
            continue
        rf = view.rf_reward(masks[j][None])
        proxy = view.proxy(masks[j][None])
        out.append(
            dataclasses.replace(
                p,
                mask=masks[j],
                rf={k: np.asarray(v)[0] for k, v in rf.items()},
                proxy={k: np.asarray(v)[0] for k, v in proxy.items()},
                polish=p.polish
                | {"rf_reward_after": float(r[j]), "taken_from": points[j].count_penalty},
            )
        )
    return out


class _NoBar:
    def set_postfix_str(self, _):
        pass

    def update(self, _):
        pass


def verify(reward: Reward, masks, verify_top: int, k: int | None = None) -> dict:
    """Hill-climb the candidate subsets on the calibrated proxy, RF-verify the top
    ``verify_top`` (ranked by the masked-network teacher where the reward has one, else by the
    proxy): the best verified subset, its RF reward and F1, and the candidates seen. ``k``:
    the candidates are first brought to k features and climbed by swaps, which keep it."""
    return pick(reward, *shortlist(reward, masks, verify_top, k))


def shortlist(reward: Reward, masks, verify_top: int, k: int | None = None):
    """``verify``'s proxy part: (the top ``verify_top`` climbed subsets, the candidates seen)."""
    if k is not None:
        masks = np.unique(resize(reward, masks, k), axis=0)
        masks = np.unique(np.concatenate([masks, swap_climb(reward, masks)]), axis=0)
    else:
        masks = np.unique(np.concatenate([masks, hill_climb(reward, masks)]), axis=0)
    rank_by = reward.teacher_reward if reward.teacher is not None else reward.proxy
    proxy_r = rank_by(masks)["reward"]
    return masks[np.argsort(-proxy_r, kind="stable")[:verify_top]], int(len(masks))


def pick(reward: Reward, top, candidates: int) -> dict:
    """``verify``'s RF part: the best of ``top`` by the judge."""
    rf = reward.rf_reward(top)
    i = int(np.argmax(rf["reward"]))
    head = headline(reward.task)
    return {
        "rf_reward": float(rf["reward"][i]),
        f"rf_{head}": float(rf["metrics"][i, metric_names(reward.task).index(head)]),
        "mask": top[i],
        "candidates": int(candidates),
    }


def _packed(top, candidates: int, verify_top: int, width: int) -> np.ndarray:
    """A shortlist as one row of floats (``distributed.spread_rows``): the masks, padded to
    ``verify_top``, then how many there are and the candidates seen."""
    row = np.zeros(verify_top * width + 2)
    row[: top.size] = np.asarray(top, np.float64).ravel()
    row[-2:] = len(top), candidates
    return row


def _unpacked(row, width: int):
    n = int(row[-2])
    return row[: n * width].reshape(n, width) > 0.5, int(row[-1])


def select_from_random_starts(
    reward: Reward,
    seed: int,
    n_starts: int = 18,
    init_p: float = 0.1,
    verify_top: int = 6,
    polish_fits: int = POLISH_FITS,
    size_tolerance: float = 1.0,
    max_loss: float = 0.01,
) -> np.ndarray:
    """Selection without a policy: ``n_starts`` Bernoulli(``init_p``) subsets (as many as one
    agent's candidates: the empty-set and 16 random-start rollouts and its best subset) down
    the same hill-climb → RF verification → polish → size path. The ablation that measures
    what the trained policy adds."""
    rng = np.random.default_rng([seed, 29])
    starts = (rng.random((n_starts, reward.n_features)) < init_p) | reward.forced
    start = verify(reward, starts, verify_top)["mask"]
    polished = polish(reward, start, PolishConfig(max_fits=polish_fits))[0]
    return choose_size(reward, polished, size_tolerance, max_loss)[0]
