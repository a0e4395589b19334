"""Which classifier family ranks small subsets like the RF judge? A guide for the next proxy.

    python experiments/proxy_families.py [--subsets 150] [--rf-subsets 60]

On the default run's reward rows (robot data, seed 0), ``--subsets`` random subsets of 4–8 of
the 17 real features (the size of the subsets selection ends at) are scored by the RF judge
and by other classifiers fitted on the proxy's fit rows and scored on its 1,000 validation
rows, each turned into the same composite reward (the count and correlation terms are the
judge's). Printed: each family's Spearman correlation with the judge and its mean
classification score, and the three subsets the selection lands on most (greedy forward's,
the default run's and agent seeds 1–2's) by the judge, the shipped proxy and the copula model.

- the shipped masked RDA proxy (raw, no calibration map);
- naive Bayes on per-class histogram marginals (32 quantile bins of the fit rows);
- a Gaussian copula per class: those marginals plus a masked Gaussian on the class's normal
  scores (the RDA's structure on class-wise, not pooled, rank transforms);
- k-nearest neighbours on rank-Gaussianized features (k = 15, 50; 4,000 fit rows);
- a forest fitted once on all features (30 trees, depth 8, one random feature per split) and
  scored for a subset by marginalizing the splits on the other features (a row goes both
  ways, weighted by the training fractions): any mask scored without a refit;
- a RandomForest of another seed (``--rf-subsets`` of the subsets; the judge's own family).
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy import stats
from sklearn.ensemble import RandomForestClassifier
from sklearn.neighbors import KNeighborsClassifier
from sklearn.preprocessing import QuantileTransformer

from jaxsel.reward import Reward, classification_metrics_np
from jaxsel.train import build_parser, dataset_from_args

BINS = 32
LANDMARKS = {
    "greedy forward": "mean,std,min,skewness,autocorr_lag3",
    "default run (seed 0)": "std,max,min,skewness,mean_abs,autocorr_lag3,mean_power_freq",
    "agent seeds 1-2": "max,min,skewness,mean_abs,autocorr_lag3,median_freq,max_psd",
}


class CopulaModel:
    """Per class: histogram marginal log-densities and a shrunk correlation of normal scores."""

    def __init__(self, X, y, n_classes: int, copula: bool = True):
        self.X, self.y, self.C, self.copula = X, y, n_classes, copula
        self.edges = [
            np.unique(np.quantile(X[:, j], np.linspace(0, 1, BINS + 1))) for j in range(X.shape[1])
        ]
        self.log_prior = np.log(np.bincount(y, minlength=n_classes) / len(y))
        self.corr = []
        for c in range(n_classes):
            z = self._scores(X[y == c], c)[1]
            self.corr.append(0.9 * np.corrcoef(z, rowvar=False) + 0.1 * np.eye(X.shape[1]))

    def _scores(self, X, c):
        """(log marginal densities, normal scores) of the rows of ``X`` under class ``c``."""
        Xc = self.X[self.y == c]
        logf, z = np.empty(X.shape), np.empty(X.shape)
        for j, edges in enumerate(self.edges):
            h = np.histogram(Xc[:, j], edges)[0] + 0.5
            dens = h / h.sum() / np.diff(edges)
            b = np.clip(np.searchsorted(edges, X[:, j], side="right") - 1, 0, len(h) - 1)
            logf[:, j] = np.log(dens[b])
            srt = np.sort(Xc[:, j])
            z[:, j] = stats.norm.ppf(
                (np.searchsorted(srt, X[:, j], side="right") + 0.5) / (len(srt) + 1)
            )
        return logf, z

    def predictor(self, Xv):
        parts = [self._scores(Xv, c) for c in range(self.C)]

        def predict(m):
            idx, out = np.flatnonzero(m), []
            for c, (logf, z) in enumerate(parts):
                s = logf[:, idx].sum(1) + self.log_prior[c]
                if self.copula:
                    r = self.corr[c][np.ix_(idx, idx)]
                    p = np.linalg.inv(r) - np.eye(len(idx))
                    zi = z[:, idx]
                    s = (
                        s
                        - 0.5 * np.einsum("ni,ij,nj->n", zi, p, zi)
                        - 0.5 * np.linalg.slogdet(r)[1]
                    )
                out.append(s)
            return np.argmax(out, axis=0)

        return predict


def marginalized_forest(X, y, Xv, masks, n_classes: int, seed: int = 0) -> np.ndarray:
    """(S, n_val) predicted classes of a forest fitted on all features, each subset's
    unselected features marginalized out of every split."""
    rf = RandomForestClassifier(30, max_depth=8, max_features=1, random_state=seed, n_jobs=-1)
    rf.fit(X, y)
    proba = np.zeros((len(masks), len(Xv), n_classes))
    for est in rf.estimators_:
        t = est.tree_
        value = t.value[:, 0, :] / t.value[:, 0, :].sum(1, keepdims=True)
        w = np.zeros((len(masks), len(Xv), t.node_count))
        w[:, :, 0] = 1.0
        for i in range(t.node_count):  # sklearn numbers a node's children after it
            left, right = t.children_left[i], t.children_right[i]
            if left < 0:
                proba += w[:, :, i, None] * value[i]
                continue
            go = (Xv[:, t.feature[i]] <= t.threshold[i])[None].astype(np.float64)
            frac = t.weighted_n_node_samples[left] / t.weighted_n_node_samples[i]
            on = masks[:, t.feature[i], None]
            w[:, :, left] = w[:, :, i] * np.where(on, go, frac)
            w[:, :, right] = w[:, :, i] * np.where(on, 1 - go, 1 - frac)
    return proba.argmax(-1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subsets", type=int, default=150)
    ap.add_argument("--rf-subsets", type=int, default=60)
    args = ap.parse_args(argv)
    ds = dataset_from_args(build_parser().parse_args([]))
    reward, d, C = Reward(ds), ds.n_features, ds.n_classes
    names = list(ds.feature_names)
    Xf, yf = reward.X_fit.astype(np.float64), reward.y_fit
    Xv, yv = reward.X_val.astype(np.float64), reward.y_val
    rng = np.random.default_rng(0)
    masks = np.zeros((args.subsets, d), bool)
    for i in range(args.subsets):
        masks[i, rng.choice(17, rng.integers(4, 9), replace=False)] = True
    judged = reward.rf_reward(masks)
    judge, penalty = judged["reward"], judged["reward"] - judged["classification"]
    w = np.asarray(reward.weights.metric_weights, np.float64)

    def cls_of(predict, ms):
        return np.array([classification_metrics_np(yv, predict(m), C) @ w for m in ms])

    def row(label, cls, n=None):
        n = n or len(cls)
        rho = stats.spearmanr(cls + penalty[:n], judge[:n])[0]
        print(f"| {label} | {n} | {rho:.3f} | {cls.mean():.3f} |", flush=True)

    print("| classifier | subsets | Spearman with the RF judge | mean classification score |")
    print("|---|---|---|---|")
    row("masked RDA proxy (shipped, raw)", reward.proxy(masks)["raw_classification"])
    nb, cop = CopulaModel(Xf, yf, C, copula=False), CopulaModel(Xf, yf, C)
    row("naive Bayes, histogram marginals", cls_of(nb.predictor(Xv), masks))
    copula = cop.predictor(Xv)
    row("Gaussian copula per class", cls_of(copula, masks))
    qt = QuantileTransformer(output_distribution="normal", n_quantiles=1000, random_state=0).fit(Xf)
    zf, zv, sub = qt.transform(Xf), qt.transform(Xv), rng.choice(len(Xf), 4000, replace=False)
    for k in (15, 50):

        def knn(m, k=k):
            return KNeighborsClassifier(k).fit(zf[sub][:, m], yf[sub]).predict(zv[:, m])

        row(f"kNN, k = {k}", cls_of(knn, masks))
    preds = np.concatenate(
        [
            marginalized_forest(Xf, yf, Xv, masks[c], C)
            for c in np.array_split(np.arange(len(masks)), 6)
        ]
    )
    row(
        "one forest, other features marginalized",
        np.array([classification_metrics_np(yv, p, C) @ w for p in preds]),
    )
    n = min(args.rf_subsets, len(masks))

    def forest(m):
        rf = RandomForestClassifier(100, random_state=reward.config.seed + 1, n_jobs=-1)
        return rf.fit(reward.X_rf_fit[:, m], reward.y_rf_fit).predict(Xv[:, m])

    row("RandomForest(100), another seed", cls_of(forest, masks[:n]), n)
    print("\n| subset | RF judge | shipped proxy (raw) | Gaussian copula |\n|---|---|---|---|")
    for label, subset in LANDMARKS.items():
        m = np.isin(names, subset.split(","))
        j = reward.rf_reward(m[None])
        pen = j["reward"][0] - j["classification"][0]
        raw = reward.proxy(m[None])["raw_classification"][0]
        c = cls_of(copula, m[None])[0]
        print(f"| {label} | {j['reward'][0]:.4f} | {raw + pen:.4f} | {c + pen:.4f} |")


if __name__ == "__main__":
    main()
