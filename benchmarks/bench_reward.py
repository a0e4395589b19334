"""Reward benchmark: proxy throughput vs batch and d, RF cost, proxy↔RF agreement.

    python benchmarks/bench_reward.py [--quick] [--json OUT.json]

Prints a table and machine info; ``--json`` writes a list of records: ``{path, d, batch,
subsets_per_s}`` per throughput cell (path ``batch``: any subsets, a fresh masked inverse each;
``rank1``: the env's step, a parent subset's cache plus one feature; ``*_soft_map``: the same
at d = 23, B = 1,024 with a map that reads the proxy's soft accuracy, as one fitted on enough
judged subsets does), ``{rf_s_per_subset}``, and ``{dataset, spearman_before, spearman_after,
...}`` per dataset. Agreement is measured on random subsets
of any size that the calibration never saw (the map is fitted on a separate random set).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxsel import data
from jaxsel.io.atomic import write_json
from jaxsel.reward import RewardConfig, calibration, evaluate
from jaxsel.reward import agreement as rank_agreement
from jaxsel.reward import incremental as inc
from jaxsel.reward.host import Reward
from jaxsel.reward.metrics import classification_metrics


def synthetic(d, n=4000, n_classes=3, seed=0):
    rng = np.random.default_rng(seed)
    y = rng.integers(0, n_classes, n).astype(np.int32)
    X = rng.standard_normal((n, d)).astype(np.float32)
    X[:, : min(d, 8)] += y[:, None] * 0.5
    return table(X, y)


def table(X, y, block_rows=20):
    return data.from_arrays(X, y, block_rows=block_rows, seed=0)


def best_rate(f, args, batch, min_seconds, windows: int = 5):
    """Subsets/s of the fastest of ``windows`` timing windows (min_seconds in all), after the
    compile and an untimed warm-up as long as one window: the first calls after a compile ran
    up to 20 % slower, and this VM's neighbours move single windows by as much."""
    jax.block_until_ready(f(*args))  # compile
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < min_seconds / windows:
        jax.block_until_ready(f(*args))
    best = 0.0
    for _ in range(windows):
        n, t0 = 0, time.perf_counter()
        while True:
            jax.block_until_ready(f(*args))
            n += 1
            if time.perf_counter() - t0 >= min_seconds / windows:
                break
        best = max(best, batch * n / (time.perf_counter() - t0))
    return best


def soft_map_params(reward):
    """The reward params as ``RewardConfig(soft_map=True)`` builds them, with a map that reads
    the soft accuracy (as one fitted on ``calibration_fit.MIN_SOFT_ROWS`` or more judged subsets
    does; its knot values do not change the work)."""
    cal = reward.params.calibration.replace(reads_soft=jnp.float32(1.0))
    return reward.params.replace(calibration=cal, soft_map=True)


def throughput(reward, batch, min_seconds, params=None):
    f = jax.jit(lambda p, m: evaluate(p, m)["reward"])
    masks = jnp.asarray(np.random.default_rng(batch).random((batch, reward.n_features)) < 0.5)
    return best_rate(f, (params or reward.params, masks), batch, min_seconds)


def ridge_reference(reward, batch, min_seconds, alpha=1.0):
    """The yardstick: an untuned closed-form ridge proxy on the same fit and val rows
    (masked Gram + LAPACK solve per subset, argmax of the one-hot regression, the same metrics)
    — linear, so blind to the interactions the RDA proxy sees; timed beside it in one run."""
    mu, sd = reward.X_fit.mean(0), reward.X_fit.std(0) + 1e-12
    xf = jnp.asarray((reward.X_fit - mu) / sd, jnp.float32)
    xv = jnp.asarray((reward.X_val - mu) / sd, jnp.float32)
    y1 = jax.nn.one_hot(reward.y_fit, reward.n_classes)
    gram = xf.T @ xf / len(xf) + alpha / len(xf) * jnp.eye(xf.shape[1])
    xty, bias = xf.T @ (y1 - y1.mean(0)) / len(xf), y1.mean(0)
    yv = jnp.asarray(reward.y_val, jnp.int32)

    def score(m):
        mm = m[:, None] * m[None, :]
        w = jnp.linalg.solve(gram * mm + jnp.diag(1.0 - m), xty * m[:, None])
        pred = jnp.argmax(xv @ w + bias, axis=-1)
        return classification_metrics(yv, pred, reward.n_classes) @ jnp.full(4, 0.25)

    f = jax.jit(jax.vmap(score))
    masks = np.random.default_rng(batch).random((batch, reward.n_features)) < 0.5
    return best_rate(f, (jnp.asarray(masks, jnp.float32),), batch, min_seconds)


def rank1_throughput(reward, batch, min_seconds, params=None):
    """Subsets/s scored by the env's step: a parent subset's cache plus one unchosen feature
    (``incremental.add_feature`` + ``score``), vmapped over a batch of parents."""
    d = reward.n_features
    params = params or reward.params
    rng = np.random.default_rng(batch)
    parents = rng.random((batch, d)) < 0.3
    parents[:, 0] = False
    caches = jax.jit(inc.caches_of_masks)(params, jnp.asarray(parents))
    added = np.array([rng.choice(np.flatnonzero(~m)) for m in parents], np.int32)
    children = parents.copy()
    children[np.arange(batch), added] = True

    def one(params, cache, j, child):
        return inc.score(params, inc.add_feature(params, cache, j), child)

    f = jax.jit(jax.vmap(one, in_axes=(None, 0, 0, 0)))
    args = (params, caches, jnp.asarray(added), jnp.asarray(children))
    got = f(*args).block_until_ready()  # compile; and check it is the batch proxy's score
    want = reward.proxy(children, params)["reward"]
    agree = float(np.mean(np.abs(np.asarray(got) - want) < 1e-5))
    return best_rate(f, args, batch, min_seconds), agree


def random_masks(rng, n, d):
    sizes = rng.integers(1, d + 1, n)
    out = np.zeros((n, d), bool)
    for i, k in enumerate(sizes):
        out[i, rng.choice(d, k, replace=False)] = True
    return out


def judge_self_agreement(rw, masks, rf_reward) -> dict:
    """The RF judge against the same judge with another forest seed on the same rows and
    subsets: Spearman (the ceiling any proxy's agreement with one forest can expect) and the
    standard deviation of their reward differences (the judge's own noise, which sets
    ``PolishConfig.add_margin``)."""
    other = rw.rf_reward(masks, second_forest=True)["reward"]
    return {
        "rf_self_spearman": rank_agreement(other, rf_reward)["spearman"],
        "rf_self_diff_sd": float(np.std(other - rf_reward)),
    }


def agreement(name, ds, n_eval, n_fits, judge_noise=False) -> list:
    """Two records per calibration size in ``n_fits``, ``RewardConfig.soft_map`` off and on:
    the map fitted on the first n of one draw of random subsets (nested, so the curve is one
    draw's), with GP capacity max(``calibration.CAPACITY``, n) so that every judged subset
    is kept."""
    rw = Reward(ds)
    rng = np.random.default_rng(0)
    eval_m, fit_m = (
        random_masks(rng, n_eval, ds.n_features),
        random_masks(rng, max(n_fits), ds.n_features),
    )
    t0 = time.perf_counter()
    rf_eval = rw.rf_reward(eval_m)["reward"]
    rf_s = (time.perf_counter() - t0) / len(eval_m)
    before = rank_agreement(rw.proxy(eval_m)["reward"], rf_eval)
    extra = judge_self_agreement(rw, eval_m, rf_eval) if judge_noise else {}
    records = []
    # The soft-map reward has the same rows and judge: it shares the forest's verdicts.
    rw_soft = Reward(ds, config=RewardConfig(soft_map=True))
    rw_soft.judge.cache = rw.judge.cache
    for n_fit in n_fits:
        capacity = max(calibration.CAPACITY, n_fit)
        for reward in (rw, rw_soft):
            params, info = reward.fit_calibration(fit_m[:n_fit], capacity=capacity)
            after = rank_agreement(reward.proxy(eval_m, params)["reward"], rf_eval)
            records.append(
                extra
                | {
                    "dataset": name,
                    "d": ds.n_features,
                    "n_eval_subsets": n_eval,
                    "n_calibration_subsets": n_fit,
                    "calibration_capacity": capacity,
                    "soft_map": reward.config.soft_map,
                    "map_input": info["map_input"],
                    "spearman_before": before["spearman"],
                    "spearman_after": after["spearman"],
                    "mae_before": before["mae"],
                    "mae_after": after["mae"],
                    "rf_s_per_subset": rf_s,
                }
            )
    return records


# k*: the size selection ends at (bench_quality.py, jaxsel's mean k: robot 1 kg 6.6, breast
# cancer 4.4, digits 23 on its first split); Madelon's default run does not finish, so twice
# its 5 informative columns.
FIDELITY_K = {"robot": 6, "breast_cancer": 4, "digits": 23, "madelon": 10}


def fidelity_table(args) -> list:
    """Spearman with the RF judge by model, on random subsets of sizes k*/2 … 2k*."""
    from quality_datasets import table as quality_table
    from reward_fidelity import fidelity
    from sklearn.datasets import load_breast_cancer, load_digits

    from jaxsel.reward.masked_net import MaskedNetConfig

    n_eval, n_calib, n_teacher = (
        (12, 12, 24) if args.smoke else (60, 60, 200) if args.quick else (150, 150, 500)
    )
    names = args.datasets.split(",") if args.datasets else list(FIDELITY_K)
    print(
        "\nSpearman with the RF(100) judge on held-out inner rows, random subsets of k*/2 … 2k*"
        " features; 'after': map fitted on RF-judged subsets; rda→net: the RDA proxy's map"
        " fitted on network-scored subsets only"
        "\n\n| dataset | d | band | rda | rda after | net | net after | rda→net | judge vs itself | net train s |"
        " net ms/subset | RF ms/subset |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    out = []
    for name in names:
        if name == "robot":
            ds = data.robot_dataset(seed=0)
        elif name == "madelon":
            t = quality_table("madelon")
            ds = table(t.X, t.y)
        else:
            X, y = {"breast_cancer": load_breast_cancer, "digits": load_digits}[name](
                return_X_y=True
            )
            order = np.random.default_rng(0).permutation(len(y))
            ds = table(X[order], y[order])
        net = MaskedNetConfig(hidden=(32,), steps=200) if args.smoke else MaskedNetConfig()
        r = fidelity(name, ds, FIDELITY_K[name], n_eval, n_calib, n_teacher, net)
        out.append(r)
        print(
            f"| {name} | {r['d']} | {r['band'][0]}–{r['band'][1]} | {r['rda_before']:.3f} "
            f"| {r['rda_after']:.3f} | {r['net_before']:.3f} | {r['net_after']:.3f} "
            f"| {r['rda_from_net']:.3f} | {r['rf_self']:.3f} | {r['net_train_s']:.1f} | {1e3 * r['net_s_per_subset']:.1f} "
            f"| {1e3 * r['rf_s_per_subset']:.0f} |",
            flush=True,
        )
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer cells and subsets (about a minute)")
    ap.add_argument(
        "--smoke",
        action="store_true",
        help="a tiny budget, for the test that keeps this script working",
    )
    ap.add_argument(
        "--only",
        choices=("throughput", "agreement", "fidelity"),
        help="run one part (e.g. the long RF agreement apart from the timed throughput)",
    )
    ap.add_argument(
        "--judge-noise",
        action="store_true",
        help="also score the subsets with a second forest seed (the judge's own agreement)",
    )
    ap.add_argument("--datasets", help="comma-separated subset of robot,breast_cancer,digits")
    ap.add_argument(
        "--calibration",
        help="random subsets the map is fitted on, comma-separated for a curve from one draw"
        " (default 150,500,1000; --quick 40); each subset is one RF fit",
    )
    ap.add_argument("--json", help="write the records here")
    args = ap.parse_args()
    print(
        f"# jax {jax.__version__} · {platform.machine()} · {os.cpu_count()} CPUs · {platform.python_version()} · {jax.default_backend()}"
    )
    records = []
    dims = (23,) if args.smoke else (23, 128, 512) if args.quick else (23, 128, 512, 1024)
    if args.only in ("agreement", "fidelity"):
        dims = ()
    min_s = 0.2 if args.smoke else 0.5 if args.quick else 2.0
    if dims:
        print(
            "\nbatch: a fresh masked inverse per subset (any subsets); rank-1: the env's step, a"
            " parent's cache plus one feature (agree: share within 1e-5 of the batch score)"
        )
        print("\n| path | d | batch | subsets/s | µs/subset | agree |\n|---|---|---|---|---|---|")
    for d in dims:
        ds = data.robot_dataset(seed=0) if d == 23 else synthetic(d)
        rw = Reward(ds)
        batches = (64, 256, 1024, 4096) if d <= 128 else (64,)
        if args.quick:
            batches = (64, 1024) if d <= 128 else (64,)
        if args.smoke:
            batches = (64,)
        for b in batches:
            sps = throughput(rw, b, min_s)
            records.append({"path": "batch", "d": d, "batch": b, "subsets_per_s": sps})
            print(f"| batch | {d} | {b} | {sps:,.0f} | {1e6 / sps:,.1f} | – |", flush=True)
            if d == 23 and b == 1024:
                ref = ridge_reference(rw, b, min_s)
                records.append(
                    {"path": "ridge_reference", "d": d, "batch": b, "subsets_per_s": ref}
                )
                print(f"| ridge reference | {d} | {b} | {ref:,.0f} | {1e6 / ref:,.1f} | – |")
            if d == 23 and b == batches[-1]:  # 1,024 (64 in --smoke)
                soft = throughput(rw, b, min_s, soft_map_params(rw))
                records.append(
                    {"path": "batch_soft_map", "d": d, "batch": b, "subsets_per_s": soft}
                )
                print(f"| batch, soft map | {d} | {b} | {soft:,.0f} | {1e6 / soft:,.1f} | – |")
        # rank-1 caches hold G·d² floats per subset: at most 64 of them for d ≥ 512
        for b in batches if d <= 128 else (64,):
            sps, agree = rank1_throughput(rw, b, min_s)
            records.append(
                {"path": "rank1", "d": d, "batch": b, "subsets_per_s": sps, "agree": agree}
            )
            print(
                f"| rank-1 | {d} | {b} | {sps:,.0f} | {1e6 / sps:,.1f} | {agree:.3f} |", flush=True
            )
            if d == 23 and b == batches[-1]:
                sps, agree = rank1_throughput(rw, b, min_s, soft_map_params(rw))
                records.append(
                    {
                        "path": "rank1_soft_map",
                        "d": d,
                        "batch": b,
                        "subsets_per_s": sps,
                        "agree": agree,
                    }
                )
                print(
                    f"| rank-1, soft map | {d} | {b} | {sps:,.0f} | {1e6 / sps:,.1f} | {agree:.3f} |"
                )
    n_eval, n_fits = (
        (12, [8]) if args.smoke else (60, [40]) if args.quick else (500, [150, 500, 1000])
    )
    if args.calibration:
        try:
            n_fits = sorted({int(v) for v in args.calibration.split(",")})
        except ValueError:
            ap.error(f"--calibration: not a comma-separated list of integers: {args.calibration!r}")
        if n_fits[0] < 1:
            ap.error("--calibration: subset counts must be positive")
    if args.only == "fidelity":
        records += fidelity_table(args)
        if args.json:
            write_json(args.json, records)
        return
    from sklearn.datasets import load_breast_cancer, load_digits

    sets = [] if args.only == "throughput" else [("robot", data.robot_dataset(seed=0))]
    for name, loader in (
        ()
        if args.smoke or args.only == "throughput"
        else (("breast_cancer", load_breast_cancer), ("digits", load_digits))
    ):
        X, y = loader(return_X_y=True)
        order = np.random.default_rng(0).permutation(len(y))  # the bundled tables are sorted
        sets.append((name, table(X[order], y[order])))
    print(
        "\n| dataset | d | calibration subsets | map reads | Spearman before | after | MAE before | after | RF s/subset |"
        "\n|---|---|---|---|---|---|---|---|---|"
    )
    rf_times = []
    if args.datasets:
        sets = [(n, ds) for n, ds in sets if n in args.datasets.split(",")]
    for name, ds in sets:
        recs = agreement(name, ds, n_eval, n_fits, args.judge_noise)
        records.extend(recs)
        rf_times.append(recs[0]["rf_s_per_subset"])
        for rec in recs:
            print(
                f"| {name} | {rec['d']} | {rec['n_calibration_subsets']} | {rec['map_input']} | "
                f"{rec['spearman_before']:.3f} | {rec['spearman_after']:.3f} | "
                f"{rec['mae_before']:.4f} | {rec['mae_after']:.4f} | {rec['rf_s_per_subset']:.3f} |",
                flush=True,
            )
        if "rf_self_spearman" in recs[0]:
            print(
                f"  judge vs itself (forest seed +1): Spearman {recs[0]['rf_self_spearman']:.3f}, "
                f"sd of reward differences {recs[0]['rf_self_diff_sd']:.4f}"
            )
    if rf_times:
        records.append({"rf_s_per_subset": float(np.mean(rf_times))})
        print(f"\nRF(100) judge: {np.mean(rf_times):.3f} s per subset (mean over datasets)")
    if args.json:
        write_json(args.json, records)


if __name__ == "__main__":
    main()
