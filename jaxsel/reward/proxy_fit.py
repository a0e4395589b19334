"""Fitting the proxy (``jaxsel.reward.proxy``) on the reward's rows: per-class (optionally
per-component) means and RDA-regularized covariances of rank-Gaussianized features, or for a
real-valued target the masked ridge regression in the same form, and the held-out rows in the
packed forms its batched scoring reads."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from sklearn.cluster import KMeans
from sklearn.preprocessing import QuantileTransformer

from jaxsel.reward.config import RewardConfig
from jaxsel.reward.proxy import ProxyModel


def fit_proxy(
    X_fit, y_fit, X_val, y_val, n_classes: int, cfg: RewardConfig, w_fit=None, w_val=None
) -> ProxyModel:
    """The proxy's class statistics from the reward's fit rows, and its held-out rows
    (rank-Gaussianized by a quantile transform fitted on the fit rows). ``w_fit``, ``w_val``:
    row weights (``sample_weight``; None for ones): the priors, means and covariances are
    weighted, the quantile transform is fitted on the rows of positive weight, and the
    held-out metrics are weighted; a row of weight 0 counts as if it were not there."""
    weighted = w_fit is not None
    w_fit = np.ones(len(y_fit)) if w_fit is None else np.asarray(w_fit, np.float64)
    zf, zv = _gaussianize(X_fit, X_val, w_fit, cfg.seed)
    d, C = X_fit.shape[1], n_classes
    prior = np.bincount(y_fit, weights=w_fit, minlength=C) / w_fit.sum()
    class_covs = np.stack([_cov(zf[y_fit == c], w_fit[y_fit == c], weighted) for c in range(C)])
    pooled = np.tensordot(prior, class_covs, axes=1)
    means, covs, log_w = [], [], []
    for c in range(C):
        zc, wc = zf[y_fit == c], w_fit[y_fit == c]
        k = cfg.components
        if k > 1 and len(zc) >= k * (d + 2):
            labels = KMeans(k, n_init=3, random_state=cfg.seed).fit_predict(zc, sample_weight=wc)
        else:
            labels = np.arange(len(zc)) % k  # too few rows to cluster: equal copies
        for j in range(k):
            zj, wj = zc[labels == j], wc[labels == j]
            if len(zj) < d + 2 or k == 1 or len(zc) < k * (d + 2):
                zj, wj = zc, wc
            means.append(np.average(zj, axis=0, weights=wj) if weighted else zj.mean(0))
            covs.append(_cov(zj, wj, weighted))
            share = wc[labels == j].sum() / wc.sum()
            log_w.append(np.log(prior[c]) + np.log(max(share, 1e-12)))
    means, covs = np.stack(means), np.stack(covs)
    covs = (1 - cfg.rda_gamma) * covs + cfg.rda_gamma * pooled
    covs = (1 - cfg.shrinkage) * covs + cfg.shrinkage * np.eye(d)
    x, pad = _padded(zv)
    y_val = np.concatenate([y_val, np.full(pad, -1)])
    if w_val is not None:
        w_val = np.concatenate([np.asarray(w_val, np.float64), np.zeros(pad)])
    return ProxyModel(
        means=_f32(means),
        covs=_f32(covs),
        log_prior=_f32(np.array(log_w)),
        x_outer=_f32(_outer(x)),
        x_val=_f32(x),
        z_val=_f32(x[None, :, :] - means[:, None, :]),  # (G, n_val, d)
        y_val=jnp.asarray(y_val, dtype=jnp.int32),
        abs_corr=_f32(_abs_corr(X_fit, w_fit, weighted)),
        n_classes=C,
        w_val=None if w_val is None else _f32(w_val),
    )


def fit_regression_proxy(
    X_fit, y_fit, X_val, y_val, cfg: RewardConfig, w_fit=None, w_val=None
) -> ProxyModel:
    """The proxy of a real-valued target: masked ridge regression on the rank-Gaussianized
    features, as two components of the classifier's form (``proxy.metrics_of_scores``): means
    x̄ ∓ c, c = Cov(x, t) of the target standardized on the fit rows, t = (y − ȳ)/sd, and one
    covariance Σ blended toward the identity by ``shrinkage`` (the ridge), equal priors. The
    held-out rows keep t, weighted (0 on padding)."""
    weighted = w_fit is not None
    w_fit = np.ones(len(y_fit)) if w_fit is None else np.asarray(w_fit, np.float64)
    zf, zv = _gaussianize(X_fit, X_val, w_fit, cfg.seed)
    d = X_fit.shape[1]
    y_fit = np.asarray(y_fit, np.float64)
    center, scale = np.average(y_fit, weights=w_fit), _weighted_sd(y_fit, w_fit)
    t = (y_fit - center) / scale
    xbar = np.average(zf, axis=0, weights=w_fit)
    c = np.average((zf - xbar) * t[:, None], axis=0, weights=w_fit)
    cov = _cov(zf, w_fit, weighted)
    cov = (1 - cfg.shrinkage) * cov + cfg.shrinkage * np.eye(d)
    means, covs = np.stack([xbar - c, xbar + c]), np.stack([cov, cov])
    x, pad = _padded(zv)
    t_val = np.concatenate([(np.asarray(y_val, np.float64) - center) / scale, np.zeros(pad)])
    w = np.ones(len(zv)) if w_val is None else np.asarray(w_val, np.float64)
    return ProxyModel(
        means=_f32(means),
        covs=_f32(covs),
        log_prior=_f32(np.zeros(2)),
        x_outer=_f32(_outer(x)),
        x_val=_f32(x),
        z_val=_f32(x[None, :, :] - means[:, None, :]),
        y_val=_f32(t_val),
        abs_corr=_f32(_abs_corr(X_fit, w_fit, weighted)),
        n_classes=2,
        w_val=_f32(np.concatenate([w, np.zeros(pad)])),
        task="regression",
    )


def _f32(a):
    return jnp.asarray(a, dtype=jnp.float32)


def _weighted_sd(y, w) -> float:
    mean = np.average(y, weights=w)
    return float(np.sqrt(np.average((y - mean) ** 2, weights=w))) or 1.0


def _gaussianize(X_fit, X_val, w_fit, seed: int):
    """Both sides by a normal-output quantile transform fitted on the fit rows of positive
    weight."""
    qt = QuantileTransformer(
        n_quantiles=min(1000, int((w_fit > 0).sum())),
        output_distribution="normal",
        random_state=seed,
    )
    qt.fit(X_fit[w_fit > 0].astype(np.float64))
    return qt.transform(X_fit.astype(np.float64)), qt.transform(X_val.astype(np.float64))


def _padded(zv):
    """Validation rows padded with zero rows to a power of two (at least 64), so that datasets
    of different lengths share compiled programs; and the padding's length."""
    n_val, d = zv.shape
    pad = max(64, 1 << (n_val - 1).bit_length()) - n_val
    return np.concatenate([zv, np.zeros((pad, d))]), pad


def _outer(x):
    """Upper triangle of x xᵀ per row (off-diagonal doubled), then x: the quadratic and linear
    forms of a whole batch of masks become one GEMM. Empty when it would not fit comfortably in
    memory."""
    iu0, iu1 = np.triu_indices(x.shape[1])
    if len(x) * len(iu0) > 32_000_000:
        return np.zeros((len(x), 0))
    return np.concatenate([x[:, iu0] * x[:, iu1] * np.where(iu0 == iu1, 1.0, 2.0), x], axis=1)


def _abs_corr(X_fit, w_fit, weighted: bool):
    """(d, d) |Pearson| of the fit rows (weighted), 0 for a flat column, 1 on the diagonal."""
    d = X_fit.shape[1]
    with np.errstate(invalid="ignore", divide="ignore"):
        if weighted:
            cov = _cov(X_fit.astype(np.float64), w_fit, True)
            sd = np.sqrt(np.diag(cov))
            corr = cov / np.outer(sd, sd)
        else:
            corr = np.corrcoef(X_fit.astype(np.float64), rowvar=False).reshape(d, d)
    corr = np.nan_to_num(np.abs(corr), nan=0.0)
    np.fill_diagonal(corr, 1.0)
    return corr


def _cov(z, w, weighted: bool) -> np.ndarray:
    """(d, d) covariance of the rows ``z``; with row weights ``w`` where ``weighted`` (its
    aweights: 0/1 weights give the covariance of the rows weighted 1)."""
    d = z.shape[1]
    return np.cov(z, rowvar=False, aweights=w if weighted else None).reshape(d, d)
