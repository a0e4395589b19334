"""Fitting the proxy (``jaxsel.reward.proxy``) on the reward's rows: per-class (optionally
per-component) means and RDA-regularized covariances of rank-Gaussianized features, and the
held-out rows in the packed forms its batched scoring reads."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from sklearn.cluster import KMeans
from sklearn.preprocessing import QuantileTransformer

from jaxsel.reward.config import RewardConfig
from jaxsel.reward.proxy import ProxyModel


def fit_proxy(X_fit, y_fit, X_val, y_val, n_classes: int, cfg: RewardConfig) -> ProxyModel:
    """The proxy's class statistics from the reward's fit rows, and its held-out rows
    (rank-Gaussianized by a quantile transform fitted on the fit rows)."""
    qt = QuantileTransformer(
        n_quantiles=min(1000, len(X_fit)),
        output_distribution="normal",
        random_state=cfg.seed,
    )
    zf = qt.fit_transform(X_fit.astype(np.float64))
    zv = qt.transform(X_val.astype(np.float64))
    d, C = X_fit.shape[1], n_classes
    prior = np.bincount(y_fit, minlength=C) / len(y_fit)
    class_covs = np.stack([np.cov(zf[y_fit == c], rowvar=False).reshape(d, d) for c in range(C)])
    pooled = np.tensordot(prior, class_covs, axes=1)
    means, covs, log_w = [], [], []
    for c in range(C):
        zc = zf[y_fit == c]
        k = cfg.components
        if k > 1 and len(zc) >= k * (d + 2):
            labels = KMeans(k, n_init=3, random_state=cfg.seed).fit_predict(zc)
        else:
            labels = np.arange(len(zc)) % k  # too few rows to cluster: equal copies
        for j in range(k):
            zj = zc[labels == j]
            if len(zj) < d + 2 or k == 1 or len(zc) < k * (d + 2):
                zj = zc
            means.append(zj.mean(0))
            covs.append(np.cov(zj, rowvar=False).reshape(d, d))
            log_w.append(np.log(prior[c]) + np.log(max((labels == j).mean(), 1e-12)))
    means, covs = np.stack(means), np.stack(covs)
    covs = (1 - cfg.rda_gamma) * covs + cfg.rda_gamma * pooled
    covs = (1 - cfg.shrinkage) * covs + cfg.shrinkage * np.eye(d)
    # Validation rows padded to a power of two (label −1, zero rows) so that datasets of
    # different lengths share compiled programs.
    n_val = len(zv)
    n_pad = max(64, 1 << (n_val - 1).bit_length()) - n_val
    x = np.concatenate([zv, np.zeros((n_pad, d))])
    z = x[None, :, :] - means[:, None, :]  # (G, n_val, d)
    y_val = np.concatenate([y_val, np.full(n_pad, -1)])
    # Upper triangle of x xᵀ per row (off-diagonal doubled), then x: the quadratic and
    # linear forms of a whole batch of masks become one GEMM. Skipped when it would not fit
    # comfortably in memory.
    iu0, iu1 = np.triu_indices(d)
    small = len(x) * len(iu0) <= 32_000_000
    x_outer = (
        np.concatenate([x[:, iu0] * x[:, iu1] * np.where(iu0 == iu1, 1.0, 2.0), x], axis=1)
        if small
        else np.zeros((len(x), 0))
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.corrcoef(X_fit.astype(np.float64), rowvar=False).reshape(d, d)
    corr = np.nan_to_num(np.abs(corr), nan=0.0)
    np.fill_diagonal(corr, 1.0)
    f32 = lambda a: jnp.asarray(a, dtype=jnp.float32)  # noqa: E731
    return ProxyModel(
        means=f32(means),
        covs=f32(covs),
        log_prior=f32(np.array(log_w)),
        x_outer=f32(x_outer),
        x_val=f32(x),
        z_val=f32(z),
        y_val=jnp.asarray(y_val, dtype=jnp.int32),
        abs_corr=f32(corr),
        n_classes=C,
    )
