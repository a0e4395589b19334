"""Whether the masked-network teacher earns its cost on this table (``RewardConfig.teacher =
"auto"``): the same random starts are climbed once under the network's reward and once under
the proxy's, and the judge scores the best few of each with the rows' roles swapped
(``Reward.rf_reward_crossed``: fitted on the held-out rows both climbs were scored on, scored
on the fit rows), so that neither side is credited for its luck on the rows it was chosen on.
The network stays the calibration's target only where its best beats the proxy's by more than
``MARGIN``; elsewhere it is dropped and the run goes on as with ``teacher="rf"``. The trial's
verdicts are not cached, so that no later search starts from them (docs/decisions.md); its
outcome is, beside the judge's verdict store (``stored_trial``): a later run on the same rows
and settings takes the choice without the trial, or the network's training where it lost.

Why a climb and not an agreement score: where the network matters (a parity of three columns,
invisible to the Gaussian proxy and to every single column), the subsets the agents visit
first hold no such triple, so the judge's verdicts on them agree with either model by chance.
Starts of a quarter of the columns often hold two of the three, and one add under a model that
sees the interaction finds the third.
"""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np

from jaxsel.io.atomic import write_json
from jaxsel.reward import verdict_store
from jaxsel.reward.host import Reward
from jaxsel.search.candidates import climb, hill_climb

STARTS = 16
START_FEATURES = 6  # a start holds a quarter of the columns, at most this many on average
JUDGED = 2  # best subsets of each model the judge scores
ROUNDS = 12  # flips a climb makes at most
# The network's best must beat the proxy's by this much of the judge's reward: over 4 times the
# 0.0027 standard deviation of two forests' verdicts on one subset (docs/decisions.md), since
# keeping the network costs its scoring every calibration.
MARGIN = 0.01


def teacher_climb(reward: Reward, masks, max_rounds: int = ROUNDS) -> np.ndarray:
    """``hill_climb`` with the masked network's composite reward as the score (a forced
    feature is never flipped)."""

    def flips(masks):
        d = masks.shape[1]
        every = (masks[:, None, :] ^ np.eye(d, dtype=bool)[None]).reshape(-1, d)
        scores = reward.teacher_reward(every)["reward"].reshape(len(masks), d)
        scores[:, reward.forced] = -np.inf
        return scores

    return climb(masks, lambda m: reward.teacher_reward(m)["reward"], flips, max_rounds)


def _best(masks, score) -> np.ndarray:
    masks = np.unique(masks, axis=0)
    return masks[np.argsort(-score(masks)["reward"], kind="stable")[:JUDGED]]


def teacher_trial(reward: Reward, seed: int) -> dict:
    """Run the trial on a reward with a teacher, drop the teacher unless it wins, and return
    what was measured (the judge's best reward of each side, the choice, the seconds)."""
    t0 = time.perf_counter()
    d = reward.n_features
    p = min(0.25, START_FEATURES / d)
    rng = np.random.default_rng([seed, 31])
    starts = (rng.random((STARTS, d)) < p) | reward.forced
    net_best = _best(teacher_climb(reward, starts), reward.teacher_reward)
    proxy_best = _best(hill_climb(reward, starts, max_rounds=ROUNDS), reward.proxy)
    rf_net = float(reward.rf_reward_crossed(net_best)["reward"].max())
    rf_proxy = float(reward.rf_reward_crossed(proxy_best)["reward"].max())
    keep = rf_net > rf_proxy + MARGIN
    if keep:
        reward.forget_teacher_scores()  # the map learns from the agents' subsets, not the climb's
        reward.adopt_teacher()
    else:
        reward.drop_teacher()
    return {
        "chosen": "masked_net" if keep else "rf",
        "rf_reward_teacher_best": round(rf_net, 6),
        "rf_reward_proxy_best": round(rf_proxy, 6),
        "seconds": round(time.perf_counter() - t0, 3),
    }


def trial_path(reward: Reward, seed: int):
    """Where the trial's outcome on ``reward``'s rows and settings is kept: beside the judge's
    verdict store (None where there is none). The key holds every input of the trial: the rows
    (the proxy's, the network's, the judge's), the reward's settings but its jobs, the weights
    and penalties, the kept features and group counts, the trial's constants and seed, and the
    versions of the libraries that train the network."""
    store = reward.judge.store_path
    if store is None:
        return None
    import flax
    import jax
    import optax

    rc = dataclasses.asdict(reward.config) | {"n_jobs": None, "judge": str(reward.config.judge)}
    w = reward.weights
    settings = {
        "judge": store.stem,
        "config": repr(sorted(rc.items())),
        "weights": [float(x) for x in np.ravel(w.metric_weights)]
        + [float(getattr(w, f)) for f in ("lambda_cls", "lambda_count", "count_penalty")]
        + [float(getattr(w, f)) for f in ("lambda_corr", "corr_penalty")],
        "forced": np.flatnonzero(reward.forced).tolist(),
        "count_weights": None
        if reward.params.count_weights is None
        else np.asarray(reward.params.count_weights, np.float64).round(12).tolist(),
        "trial": [STARTS, START_FEATURES, JUDGED, ROUNDS, MARGIN, int(seed)],
        "versions": [jax.__version__, flax.__version__, optax.__version__],
    }
    arrays = (reward.X_fit, reward.y_fit, reward.X_val, reward.y_val)
    arrays += (reward.X_rf_val, reward.y_rf_val, reward.w_fit, reward.w_val)
    return store.parent / f"trial-{verdict_store.judge_key(arrays, settings)}.json"


def stored_trial(path) -> dict | None:
    """The trial's outcome kept at ``path`` (``trial_path``) by an earlier run, or None."""
    try:
        doc = json.loads(path.read_text()) if path is not None and path.exists() else None
    except (OSError, ValueError):
        return None  # unreadable: the trial runs again and rewrites it
    if not isinstance(doc, dict) or doc.get("chosen") not in ("masked_net", "rf"):
        return None
    return doc | {"from_store": True}


def keep_trial(path, outcome: dict) -> None:
    """Keep ``outcome`` at ``path`` for later runs on the same rows and settings (a store that
    cannot be written is skipped, as the verdicts' is)."""
    if path is not None:
        try:
            write_json(path, outcome)
        except OSError:
            pass
