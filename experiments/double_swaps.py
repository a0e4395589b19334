"""Can the calibrated proxy point the polish two swaps away? Seed 0's default run, measured.

    python experiments/double_swaps.py

Trains the default run (``python -m jaxsel.train``, seed 0) in-process, keeps its RF verdicts and
its polished winner, refits the proxy→RF map on every subset the judge scored, and ranks all
double swaps of the winner (two chosen features out, two others in) by the calibrated proxy,
with that refit map and with the run's own. Printed: where the agent-seeds-1/2 subset (two swaps
away, 0.6690 by the judge) ranks, the 5 best swaps, the judge's verdicts on the 16 best, and
the second forest's on the judge's 3 best of them.
"""

from __future__ import annotations

import itertools

import numpy as np

from jaxsel import select as S
from jaxsel.train import build_parser, dataset_from_args, spec_from_args, train_run

TARGET = "max,min,skewness,mean_abs,autocorr_lag3,median_freq,max_psd"


def double_swaps(mask) -> np.ndarray:
    on, off = np.flatnonzero(mask), np.flatnonzero(~mask)
    out = []
    for (a, b), (c, e) in itertools.combinations([(i, j) for i in on for j in off], 2):
        if a != c and b != e:
            m = mask.copy()
            m[[a, c]], m[[b, e]] = False, True
            out.append(m)
    return np.unique(np.array(out), axis=0)


def main():
    args = build_parser().parse_args(["--no-progress"])
    ds = dataset_from_args(args)
    names = np.array(ds.feature_names)
    real, caught = S.polish, {}

    def grab(reward, mask, max_fits, **kw):
        out = real(reward, mask, max_fits, **kw)
        caught["reward"], caught["end"] = reward, out[0]
        return out

    S.polish = grab
    try:
        train_run(ds, spec_from_args(args), out=None, progress=False)
    finally:
        S.polish = real
    reward, end = caught["reward"], caught["end"]
    print(f"winner {', '.join(names[end])}: {reward.rf_reward(end[None])['reward'][0]:.4f}")
    judged = reward.rf_scored_masks()
    refit, info = reward.fit_calibration(judged)
    print(f"map refitted on {len(judged)} judged subsets (GP rows {info['gp_rows']})")
    cands, target = double_swaps(end), np.isin(names, TARGET.split(","))
    for label, params in (("refitted map", refit), ("the run's map", reward.params)):
        score = reward.proxy(cands, params)["reward"]
        order = np.argsort(-score, kind="stable")
        rank = int(np.flatnonzero((cands[order] == target).all(1))[0]) + 1
        print(f"\n{label}: {len(cands)} double swaps; the seeds-1/2 subset ranks {rank}")
        for k in order[:5]:
            print(f"  {', '.join(names[cands[k] ^ end])}: proxy {score[k]:.4f}")
        top = cands[order[:16]]
        judge = reward.rf_reward(top)["reward"]
        print(f"  the 16 best by the judge: {', '.join(f'{x:.4f}' for x in np.sort(judge)[::-1])}")
        second = reward.rf_reward(np.concatenate([end[None], top]), second_forest=True)["reward"]
        print(f"  the second forest: winner {second[0]:.4f}; the judge's 3 best of the 16:")
        for k in np.argsort(-judge, kind="stable")[:3]:
            swap = ", ".join(names[top[k] ^ end])
            print(f"    {swap}: judge {judge[k]:.4f}, second forest {second[k + 1]:.4f}")


if __name__ == "__main__":
    main()
