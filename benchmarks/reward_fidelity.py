"""How faithfully each reward model ranks subsets like the RF judge, where the search ends.

For one dataset: random subsets with sizes in [k*/2, 2k*] (k* the size selection ends at),
each scored by the RF judge on the reward's held-out rows; Spearman of each model's reward
with the judge's on subsets no map was fitted on:

- ``rda``: the RDA proxy (the env's reward today), raw and with the map fitted on ``n_calib``
  RF-judged subsets;
- ``net``: the masked-input network (``jaxsel.reward.masked_net``), raw and with the same map;
- ``rda→net``: the RDA proxy with its map fitted on ``n_teacher`` subsets scored by the
  network alone (no forest): the network as a teacher for the env's fast reward;
- ``rf_self``: the judge with another forest seed, the most any model can expect.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from jaxsel.reward import calibration, calibration_fit
from jaxsel.reward.config import RewardConfig
from jaxsel.reward.host import Reward
from jaxsel.reward.masked_net import MaskedNetConfig, fit_masked_net, score_masks
from jaxsel.reward.metrics import agreement
from jaxsel.reward.rows import screen_columns


def band_masks(rng, n: int, d: int, lo: int, hi: int) -> np.ndarray:
    """``n`` random subsets, sizes uniform in lo..hi."""
    out = np.zeros((n, d), bool)
    for i, k in enumerate(rng.integers(lo, hi + 1, n)):
        out[i, rng.choice(d, k, replace=False)] = True
    return out


def _mapped(rw: Reward, raw_fit, masks_fit, target, raw_eval, masks_eval) -> np.ndarray:
    """Classification scores of ``raw_eval`` under a map fitted from ``raw_fit`` to ``target``."""
    cal, _ = calibration_fit.fit(
        raw_fit, masks_fit, target, capacity=max(calibration.CAPACITY, len(target)),
        seed=rw.config.seed,
    )  # fmt: skip
    return calibration.apply_np(cal, raw_eval, masks_eval)


def fidelity(
    name: str,
    ds,
    k_star: int,
    n_eval: int = 150,
    n_calib: int = 150,
    n_teacher: int = 500,
    net_config: MaskedNetConfig | None = None,
) -> dict:
    """One record: Spearman with the judge per model, before and after its map, and costs."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, _ = screen_columns(ds, RewardConfig())
    rw = Reward(ds)
    d = ds.n_features
    lo, hi = max(1, k_star // 2), min(d, 2 * k_star)
    rng = np.random.default_rng([d, 41])
    eval_m, calib_m, teach_m = (band_masks(rng, n, d, lo, hi) for n in (n_eval, n_calib, n_teacher))
    t0 = time.perf_counter()
    net, _ = fit_masked_net(rw.X_fit, rw.y_fit, rw.X_rf_val, rw.y_rf_val, rw.n_classes, net_config)
    score_masks(net, eval_m[:1])  # compile
    train_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    rf_eval = rw.rf_reward(eval_m)
    rf_s = (time.perf_counter() - t0) / n_eval
    rf_calib = rw.rf_reward(calib_m)
    second = rw.rf_reward(eval_m, second_forest=True)["reward"]
    penalty = rf_eval["reward"] - rf_eval["classification"]  # −(count + correlation terms)

    rda = {"eval": rw.proxy(eval_m), "calib": rw.proxy(calib_m), "teach": rw.proxy(teach_m)}
    w = np.asarray(rw.weights.metric_weights)
    t0 = time.perf_counter()
    net_eval = score_masks(net, eval_m) @ w
    net_s = (time.perf_counter() - t0) / n_eval
    net_calib, net_teach = score_masks(net, calib_m) @ w, score_masks(net, teach_m) @ w

    cls = {
        "rda_before": rda["eval"]["raw_classification"],
        "rda_after": _mapped(
            rw, rda["calib"]["raw_classification"], calib_m, rf_calib["classification"],
            rda["eval"]["raw_classification"], eval_m,
        ),
        "net_before": net_eval,
        "net_after": _mapped(
            rw, net_calib, calib_m, rf_calib["classification"], net_eval, eval_m
        ),
        "rda_from_net": _mapped(
            rw, rda["teach"]["raw_classification"], teach_m, net_teach,
            rda["eval"]["raw_classification"], eval_m,
        ),
    }  # fmt: skip
    out = {
        "dataset": name,
        "d": d,
        "k_star": k_star,
        "band": [lo, hi],
        "n_eval": n_eval,
        "n_calib": n_calib,
        "n_teacher": n_teacher,
        "net_train_s": train_s,
        "net_s_per_subset": net_s,
        "rf_s_per_subset": rf_s,
        "net_rows": int(len(rw.y_rf_val)),
        # The ceiling: the judge against itself with another forest seed on the same rows.
        "rf_self": agreement(second, rf_eval["reward"])["spearman"],
    }
    for key, c in cls.items():
        out[key] = agreement(np.asarray(c) + penalty, rf_eval["reward"])["spearman"]
    return out
