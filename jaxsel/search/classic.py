"""Classic feature selectors on the same split and judge as PPO, each exporting a mask.json.

The paper's three — SKB (ANOVA F), RFE with a RandomForest(100), RFFI (RF Gini importance) —
plus mRMR (F-statistic relevance over mean |corr| redundancy, the FCQ scheme of
``mrmr-selection``), Boruta (``boruta.BorutaPy``) and sequential forward selection
(scikit-learn's ``SequentialFeatureSelector``). Every selector sees the training split only;
"its own best k" is the size whose top-k subset has the best RF-judged composite reward on
the reward's held-out rows (the same reward PPO maximizes), except where the method decides
its own size (Boruta's confirmed set, SFS stopping when a feature adds < ``tol``).

``python -m jaxsel.baselines`` runs one of them from the command line.
"""

from __future__ import annotations

import numpy as np
from sklearn.feature_selection import RFE, SequentialFeatureSelector, f_classif, f_regression
from sklearn.model_selection import GroupKFold, cross_val_score

from jaxsel.errors import JaxselError
from jaxsel.io.export import jsonable, mask_document, named_metrics, provenance, reward_parts
from jaxsel.reward.host import Reward
from jaxsel.reward.judge_spec import make_estimator
from jaxsel.search.heldout import test_metrics

METHODS = ("skb", "rfe", "rffi", "mrmr", "boruta", "sfs")
MAX_ROWS = 6000  # training rows the slower selectors fit on (a random sample, fixed seed)


def _rows(train, seed: int, limit: int = MAX_ROWS):
    rng = np.random.default_rng([seed, 23])
    n = len(train.y)
    rows = np.sort(rng.choice(n, limit, replace=False)) if n > limit else np.arange(n)
    return train.X[rows], train.y[rows], train.block[rows]


def _forest(seed: int, trees: int = 100, task: str = "classification"):
    return make_estimator(task=task, trees=trees, seed=seed)


def _relevance(X, y, task: str = "classification") -> np.ndarray:
    """Each column's F-statistic: ANOVA against the classes, or f_regression's."""
    return (f_regression if task == "regression" else f_classif)(X, y)[0]


def _scoring(task: str) -> str:
    return "r2" if task == "regression" else "f1_macro"


def ranking(method: str, train, seed: int = 0) -> np.ndarray:
    """Feature indices, best first, by the method's own criterion (train split only)."""
    X, y, _ = _rows(train, seed)
    task = train.task
    if method == "skb":
        f = _relevance(X, y, task)
        return np.argsort(-np.nan_to_num(f, nan=-np.inf), kind="stable")
    if method == "rffi":
        imp = _forest(seed, task=task).fit(X, y).feature_importances_
        return np.argsort(-imp, kind="stable")
    if method == "rfe":
        rfe = RFE(_forest(seed, task=task), n_features_to_select=1, step=1).fit(X, y)
        return np.argsort(rfe.ranking_, kind="stable")
    if method == "mrmr":
        return mrmr_order(X, y, task)
    if method == "boruta":
        return boruta_fit(X, y, seed, task=task)[1]
    raise JaxselError(f"method '{method}' has no ranking; methods: {', '.join(METHODS)}")


def mrmr_order(X, y, task: str = "classification") -> np.ndarray:
    """Greedy mRMR: next feature maximizes F-statistic / mean |corr| with those chosen."""
    f = _relevance(X, y, task)
    f = np.nan_to_num(f, nan=0.0)
    corr = np.abs(np.nan_to_num(np.corrcoef(X, rowvar=False)))
    d = X.shape[1]
    chosen = [int(np.argmax(f))]
    while len(chosen) < d:
        rest = np.setdiff1d(np.arange(d), chosen)
        redundancy = np.maximum(corr[np.ix_(rest, chosen)].mean(axis=1), 1e-6)
        chosen.append(int(rest[np.argmax(f[rest] / redundancy)]))
    return np.asarray(chosen)


def boruta_fit(X, y, seed: int, max_iter: int = 50, task: str = "classification"):
    """Boruta's confirmed set and a full order (confirmed, tentative, rejected; RF importance
    breaks ties within a Boruta rank)."""
    from boruta import BorutaPy

    forest = make_estimator(task=task, seed=seed).set_params(max_depth=7)
    b = BorutaPy(forest, n_estimators="auto", max_iter=max_iter, random_state=seed).fit(X, y)
    imp = _forest(seed, task=task).fit(X, y).feature_importances_
    order = np.lexsort((-imp, b.ranking_))
    return np.asarray(b.support_, dtype=bool), order


def boruta(train, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Boruta on the training rows (``MAX_ROWS`` of them): its confirmed set and full order."""
    X, y, _ = _rows(train, seed)
    return boruta_fit(X, y, seed, task=train.task)


def sfs_mask(train, k, seed: int = 0, tol: float = 0.002) -> np.ndarray:
    """scikit-learn's forward SequentialFeatureSelector, RF(25) scored by macro-F1 (R² for a
    regression target) with block-grouped 3-fold CV; ``k=None`` stops when a feature adds less
    than ``tol``."""
    X, y, groups = _rows(train, seed, limit=3000)
    d = X.shape[1]
    if k is not None and k >= d:
        return np.ones(d, dtype=bool)
    cv = list(GroupKFold(n_splits=3).split(X, y, groups))
    sfs = SequentialFeatureSelector(
        _forest(seed, trees=25, task=train.task),
        n_features_to_select="auto" if k is None else int(k),
        tol=tol if k is None else None,
        direction="forward",
        scoring=_scoring(train.task),
        cv=cv,
        n_jobs=1,
    ).fit(X, y)
    return sfs.get_support()


def greedy_forward(reward: Reward) -> tuple[np.ndarray, float]:
    """Add the feature that most raises the RF-judged reward; stop when none does. Returns
    (subset, its RF reward); every step judges all remaining features (d − k forest fits)."""
    d = reward.n_features
    mask = np.zeros(d, bool)
    best = float(reward.rf_reward(mask[None])["reward"][0])
    while not mask.all():
        cands = np.array([mask | (np.arange(d) == j) for j in np.flatnonzero(~mask)])
        r = reward.rf_reward(cands)["reward"]
        if r.max() <= best:
            break
        best, mask = float(r.max()), cands[int(np.argmax(r))]
    return mask, best


def sfs_order(train, k_max: int, seed: int = 0) -> np.ndarray:
    """The first ``k_max`` features forward selection adds, in order: ``sfs_mask``'s search
    (RF(25), macro-F1, block-grouped 3-fold CV, the same rows) with its path kept, so one
    pass gives the subset at every size up to ``k_max`` (columns in table order, as
    scikit-learn passes them, so the forests are the same)."""
    X, y, groups = _rows(train, seed, limit=3000)
    cv = list(GroupKFold(n_splits=3).split(X, y, groups))
    chosen: list[int] = []
    while len(chosen) < min(k_max, X.shape[1]):
        rest = [j for j in range(X.shape[1]) if j not in chosen]
        scores = [
            cross_val_score(
                _forest(seed, trees=25, task=train.task),
                X[:, sorted([*chosen, j])],
                y,
                cv=cv,
                scoring=_scoring(train.task),
            ).mean()
            for j in rest
        ]
        chosen.append(rest[int(np.argmax(scores))])
    return np.asarray(chosen, dtype=int)


def top_k(order, k, d) -> np.ndarray:
    """(d,) bool: the first ``k`` features of the ranking ``order``."""
    mask = np.zeros(d, dtype=bool)
    mask[np.asarray(order)[:k]] = True
    return mask


def best_k_mask(order, reward: Reward) -> np.ndarray:
    """The top-k prefix of ``order`` with the best RF-judged reward on the reward rows."""
    d = len(order)
    masks = np.stack([top_k(order, k, d) for k in range(1, d + 1)])
    r = reward.rf_reward(masks)["reward"]
    return masks[int(np.argmax(r))]


def selector_mask(method: str, dataset, reward: Reward, k=None, seed: int = 0) -> np.ndarray:
    """The method's subset at size ``k`` (None: its own best size)."""
    if method not in METHODS:
        raise JaxselError(f"unknown selector '{method}'; choose one of {', '.join(METHODS)}")
    d = dataset.n_features
    if k is not None and not 1 <= k <= d:
        raise JaxselError(f"k must lie in 1..{d}, got {k}")
    train = dataset.train()
    if method == "sfs":
        return sfs_mask(train, k, seed)
    if method == "boruta" and k is None:
        support, order = boruta(train, seed)
        return support if support.any() else top_k(order, 1, d)
    order = ranking(method, train, seed)
    return top_k(order, k, d) if k is not None else best_k_mask(order, reward)


def mask_doc(method: str, dataset, reward: Reward, mask, k, seed: int, seconds: float) -> dict:
    """The mask.json document of a classic selector, the same schema as PPO's."""
    mask = np.asarray(mask, dtype=bool)
    rf = {key: np.asarray(v)[0] for key, v in reward.rf_reward(mask[None]).items()}
    proxy = {key: np.asarray(v)[0] for key, v in reward.proxy(mask[None]).items()}

    w = reward.weights
    return mask_document(
        dataset.feature_names,
        mask,
        mask.astype(float),  # a classic selector's score: chosen or not
        metrics={
            "rf_test": test_metrics(dataset, mask, reward.config),
            "rf_validation": named_metrics(rf["metrics"], dataset.task),
            "proxy_validation": named_metrics(proxy["metrics"], dataset.task),
        },
        reward={
            "rf": reward_parts(rf),
            "proxy": reward_parts(proxy),
            "weights": {
                "metric_weights": [float(x) for x in np.asarray(w.metric_weights)],
                "count_penalty": float(w.count_penalty),
                "corr_penalty": float(w.corr_penalty),
            },
        },
        config={
            "selector": method,
            "k": None if k is None else int(k),
            "seed": seed,
            "dataset_meta": jsonable(dataset.meta),
        },
        dataset=dataset.fingerprint(),
        provenance=provenance([seed], seconds),
    )
