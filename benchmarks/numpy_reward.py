"""jaxsel's composite proxy reward, one mask at a time in NumPy: what a Gymnasium env for
Stable-Baselines3 would compute per step. Used by ``gym_env.py``; tested against
``jaxsel.reward.evaluate``."""

from __future__ import annotations

import numpy as np

from jaxsel.reward import calibration
from jaxsel.reward.metrics import classification_metrics_np


class NumpyProxy:
    """Host copy of a ``RewardParams``: per-mask NumPy evaluation of the jaxsel reward."""

    def __init__(self, params):
        p = params.proxy
        self.covs = np.asarray(p.covs, np.float64)
        self.log_prior = np.asarray(p.log_prior, np.float64)
        self.z = np.asarray(p.z_val, np.float64)
        self.y = np.asarray(p.y_val)
        self.valid = self.y >= 0
        self.n_classes = p.n_classes
        self.abs_corr = np.asarray(p.abs_corr, np.float64)
        self.calibration = params.calibration
        w = params.weights
        self.metric_w = np.asarray(w.metric_weights, np.float64)
        self.lam = (
            float(w.lambda_cls),
            float(w.lambda_count) * float(w.count_penalty),
            float(w.lambda_corr) * float(w.corr_penalty),
        )

    def __call__(self, mask) -> float:
        mask = np.asarray(mask, bool)
        idx = np.flatnonzero(mask)
        G = len(self.covs)
        scores = np.empty((G, self.z.shape[1]))
        for g in range(G):
            zz = self.z[g][:, idx]
            if len(idx):
                s = self.covs[g][np.ix_(idx, idx)]
                sign, logdet = np.linalg.slogdet(s)
                quad = np.einsum("ni,ij,nj->n", zz, np.linalg.inv(s), zz)
            else:
                logdet, quad = 0.0, np.zeros(self.z.shape[1])
            scores[g] = self.log_prior[g] - 0.5 * logdet - 0.5 * quad
        per_class = np.logaddexp.reduce(scores.reshape(self.n_classes, -1, scores.shape[1]), axis=1)
        pred = per_class.argmax(0)
        metrics = classification_metrics_np(self.y[self.valid], pred[self.valid], self.n_classes)
        raw = float(metrics @ self.metric_w)
        post = np.exp(per_class - np.logaddexp.reduce(per_class, axis=0))
        y = self.y[self.valid]
        soft = float(post[:, self.valid][y, np.arange(len(y))].mean())
        m = mask.astype(np.float64)
        cls = float(calibration.apply_np(self.calibration, raw, m, soft))
        n = m.sum()
        corr = (m @ self.abs_corr @ m - n) / (n * (n - 1)) if n >= 2 else 0.0
        return self.lam[0] * cls - self.lam[1] * n - self.lam[2] * corr
