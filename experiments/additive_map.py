"""Does an additive per-feature term in the proxy→RF map rank subsets more like the judge?

    python experiments/additive_map.py

On the default run's reward rows (robot data, seed 0): 150 random subsets of 4–8 of the 17
real features are held out (``proxy_families.py``'s); the map is fitted on K random subsets
judged by the RF (K = 20, 40, 80; sizes 2–12 or 4–8 of all 23 features) as an isotonic curve
of the raw proxy score alone, or with a ridge term on the mask (alpha by RidgeCV) fitted to
its residual. Printed: Spearman with the judge's composite reward on the held-out subsets, and
the features the ridge term raises and lowers most. ``warm_calibration.patch`` tries the
additive term inside training.
"""

from __future__ import annotations

import numpy as np
from scipy import stats
from sklearn.isotonic import IsotonicRegression
from sklearn.linear_model import RidgeCV

from jaxsel.reward import Reward
from jaxsel.train import build_parser, dataset_from_args


def random_masks(rng, count: int, d: int, lo: int, hi: int, pool: int) -> np.ndarray:
    masks = np.zeros((count, d), bool)
    for i in range(count):
        masks[i, rng.choice(pool, rng.integers(lo, hi + 1), replace=False)] = True
    return masks


def main():
    ds = dataset_from_args(build_parser().parse_args([]))
    reward, d, names = Reward(ds), ds.n_features, np.array(ds.feature_names)
    test = random_masks(np.random.default_rng(0), 150, d, 4, 8, 17)
    judged = reward.rf_reward(test)
    judge, penalty = judged["reward"], judged["reward"] - judged["classification"]
    raw = reward.proxy(test)["raw_classification"]
    print(f"raw proxy: Spearman {stats.spearmanr(raw + penalty, judge)[0]:.3f}")
    print("\n| K | sizes | isotonic only | isotonic + additive | ridge alpha |")
    print("|---|---|---|---|---|")
    rng, notes = np.random.default_rng(1), []
    for k in (20, 40, 80):
        for lo, hi in ((2, 12), (4, 8)):
            fit = random_masks(rng, k, d, lo, hi, d)
            target = reward.rf_reward(fit)["classification"]
            fit_raw = reward.proxy(fit)["raw_classification"]
            iso = IsotonicRegression(out_of_bounds="clip").fit(fit_raw, target)
            ridge = RidgeCV(alphas=np.logspace(-3, 3, 25)).fit(
                fit.astype(float), target - iso.predict(fit_raw)
            )
            base = iso.predict(raw)
            rho0 = stats.spearmanr(base + penalty, judge)[0]
            rho = stats.spearmanr(base + ridge.predict(test.astype(float)) + penalty, judge)[0]
            print(f"| {k} | {lo}–{hi} | {rho0:.3f} | {rho:.3f} | {ridge.alpha_:.3g} |", flush=True)
            order = np.argsort(ridge.coef_)
            notes.append(
                f"K = {k}, sizes {lo}–{hi}: up {', '.join(names[order[::-1][:4]])}; "
                f"down {', '.join(names[order[:4]])}"
            )
    print("\n" + "\n".join(notes))


if __name__ == "__main__":
    main()
