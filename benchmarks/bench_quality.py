"""Selection quality on data the selection never saw: jaxsel, its ablations and the classic
selectors over repeated outer splits of many datasets, at every subset size.

    python benchmarks/bench_quality.py --quick            # ≤ 10 min on 2 cores
    python benchmarks/bench_quality.py                    # every dataset, 5 splits
    python benchmarks/bench_quality.py --datasets wine,parity --methods jaxsel,skb --splits 5
    python benchmarks/bench_quality.py --core             # jaxsel's variants, then the report

Protocol. For each dataset, ``--splits`` outer splits (``quality_datasets``: by blocks/runs
for the robot, stratified shuffles elsewhere). Every selector sees only the outer training
part. The judge is RandomForest(200 trees, seed 0) fitted on the outer training part (a fixed
sample of at most 8,000 rows) with the selected columns and scored by macro-F1 on the whole
outer test part; nothing else ever looks at the outer test part. Results are mean ± standard
error over splits; jaxsel against a selector is the paired per-split difference, a tie when
it lies within one standard error.

Methods: ``jaxsel`` (``PPOSelector(n_jobs=-1)``, defaults otherwise); its ablations on the same reward and
budget: ``jaxsel_no_ppo`` (no training: random starts, as many as one agent's candidates,
down the same hill-climb → RF verification → polish path; without training there is no RF
calibration either), ``jaxsel_no_polish`` (``polish_fits=0``: read off the jaxsel run of the
same split, whose training and selection are the same up to the polish; its seconds are that
run's less the polish), ``greedy_forward`` (forward
selection on the RF-judged reward); the classic selectors of ``jaxsel.search.classic`` — SKB,
RFE, RFFI, mRMR, Boruta (its order; its confirmed set as its own size) and SFS (its forward
path) — each judged at every k in 1..min(d, 30) and at jaxsel's k. Constant columns are
screened out for every method alike (``jaxsel.reward.rows.screen_columns``); jaxsel's shadow
screen (``jaxsel.search.shadow``, on tables of 200 columns or more) is jaxsel's own, shared by
its no-PPO ablation.

Each (dataset, split, method) runs in a worker process under ``--time-limit`` seconds (``WIDE_LIMIT`` for jaxsel's variants where d ≥ ``WIDE_D``)
(wall-clock, compile included; a method that runs out on a split is not run on that dataset's
later splits, and the table says so). Results are kept under ``--out`` as they finish, so an
interrupted run continues where it stopped. Writes ``--json`` (default
``benchmarks/results/quality.json``), ``quality.md`` and ``quality_<dataset>.png`` beside it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing as mp
import os
import queue
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

import quality_datasets as Q  # noqa: E402
from machine import machine_line  # noqa: E402

from jaxsel.io.atomic import write_json, write_text  # noqa: E402

JAXSEL = ("jaxsel", "jaxsel_no_ppo", "jaxsel_no_polish", "greedy_forward")
CLASSIC = ("skb", "rfe", "rffi", "mrmr", "boruta", "sfs")
# jaxsel at the default run's k of the same split (``PPOSelector(n_features_to_select=)``), and its front over
# count penalties (``PPOSelector(front=True)``), each point judged beside the classic fronts.
SIZED = ("jaxsel_k", "jaxsel_front")
METHODS = (*JAXSEL, *CLASSIC, *SIZED)
FRONT_MAX = 30
JUDGE_TREES = 200
JUDGE_ROWS = 8000
# Every dataset but "tiny": the small and fast first, then the robot at one load, so an
# interrupted run has covered the most.
FULL_DATASETS = (
    "wine", "breast_cancer", "parity", "robot_1", "mixed", "digits", "robot_1+2+3+5",
    "robot_1+2", "robot_1+2+3", "madelon", "wide",
)  # fmt: skip
FULL = {"datasets": FULL_DATASETS, "splits": 5, "time_limit": 300.0}
QUICK = {"datasets": ("wine", "parity"), "splits": 3, "time_limit": 240.0}
# ``--core``: jaxsel's variants where the search matters most, then the report over every
# dataset's kept results (the classic selectors' do not change when jaxsel does).
CORE_DATASETS = ("parity", "mixed", "robot_1", "digits", "madelon", "wide")
CORE_METHODS = ("jaxsel", "jaxsel_no_ppo", "jaxsel_front")
# jaxsel's variants on tables of WIDE_D columns or more get 15 minutes a run (the protocol's
# per-run limit) instead of this script's 300 s: their default run takes 235 s on the whole
# Madelon table (d = 500) and 471 s at d = 1,000, alone on 2 cores.
WIDE_D, WIDE_LIMIT = 500, 900.0
JAXSEL_METHODS = ("jaxsel", "jaxsel_no_ppo", "jaxsel_no_polish", "jaxsel_k", "jaxsel_front")
RESULTS = Path(__file__).parent / "results"


# --------------------------------------------------------------------------- the methods


def run_method(
    name: str, r: int, method: str, k_max: int, params: dict, k_jaxsel: int | None = None
) -> dict:
    """One method on outer split ``r``'s training part: its mask (jaxsel and its ablations),
    its order (classic) or its front's masks by count penalty (``jaxsel_front``), the columns
    screened out, and its wall-clock seconds. ``jaxsel_k`` selects ``k_jaxsel`` features."""
    from jaxsel import PPOSelector, data
    from jaxsel import env as E
    from jaxsel.reward.host import Reward
    from jaxsel.reward.rows import screen_columns
    from jaxsel.run.inputs import shadow_screened
    from jaxsel.search import classic
    from jaxsel.search.select import select_from_random_starts
    from jaxsel.search.teacher_trial import teacher_trial

    sp = Q.split(name, r)
    d = sp.X_train.shape[1]
    params = {"n_jobs": -1, **params}  # every core, as the classic selectors' forests
    if method == "jaxsel_k":
        params = {**params, "n_features_to_select": k_jaxsel}
    elif method == "jaxsel_front":
        params = {**params, "front": True}
    sel = PPOSelector(**params)
    t0 = time.perf_counter()
    ds = sel.make_dataset(sp.X_train, sp.y_train, sp.groups_train)
    spec = sel.run_spec()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        screened, dropped = screen_columns(ds, spec.reward_config)
    kept = np.array([ds.feature_names.index(n) for n in screened.feature_names])
    out: dict = {"dropped": [x["name"] for x in dropped]}
    if method in ("jaxsel", *SIZED):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sel.fit(sp.X_train, sp.y_train, groups=sp.groups_train)
        out["mask"] = sel.get_support().tolist()
        if "teacher" in sel.mask_document_["provenance"]:
            out["teacher"] = sel.mask_document_["provenance"]["teacher"]
        if method == "jaxsel_front":
            names = sel.mask_document_["feature_names"]
            out["front"] = {
                f"{lam:g}": [n in set(p["selected"]) for n in names]
                for p in sel.front_
                for lam in p["count_penalty"]
            }
        if method != "jaxsel":
            out["seconds"] = time.perf_counter() - t0
            return out
        polish = sel.mask_document_["reward"]["polish"]
        before = set(polish["selected_before"])
        out["no_polish"] = {
            "mask": [n in before for n in sel.mask_document_["feature_names"]],
            "seconds": time.perf_counter()
            - t0
            - sel.mask_document_["provenance"]["polish_seconds"],
        }
    elif method in ("jaxsel_no_ppo", "greedy_forward"):
        # The columns jaxsel searches: its shadow screen runs here too (on wide tables).
        rc = dataclasses.replace(spec.reward_config, task=screened.task)
        screened = shadow_screened(screened, dropped, rc, spec.selection)[0]
        kept = np.array([ds.feature_names.index(n) for n in screened.feature_names])
        reward = Reward(screened, spec.weights, spec.reward_config)
        if spec.reward_config.teacher == "auto":  # the trial a run makes before training
            teacher_trial(reward, spec.reward_config.seed)
        if method == "greedy_forward":
            m, _ = classic.greedy_forward(reward)
        else:
            m = select_from_random_starts(
                reward,
                seed=spec.reward_config.seed,
                n_starts=spec.selection.selection_starts + 2,
                init_p=float(
                    E.start_probability(
                        spec.base.init_p, screened.n_features, spec.config.start_features
                    )
                ),
                verify_top=spec.selection.verify_top,
                polish_fits=spec.selection.polish_fits,
            )
        full = np.zeros(d, bool)
        full[kept[np.asarray(m, bool)]] = True
        out["mask"] = full.tolist()
    else:
        train = data.from_arrays(sp.X_train[:, kept], sp.y_train, block=screened.block)
        if method == "sfs":
            order = classic.sfs_order(train, k_max)
        elif method == "boruta":
            own, order = classic.boruta(train)
            out["own"] = kept[np.flatnonzero(own)].tolist() or kept[order[:1]].tolist()
        else:
            order = classic.ranking(method, train)
        out["order"] = kept[np.asarray(order, int)].tolist()
    out["seconds"] = time.perf_counter() - t0
    return out


class Runner:
    """Runs methods in a spawned worker under a wall-clock limit (``workers=0``: in this
    process, no limit). The worker is a plain (non-daemonic) process, so scikit-learn's
    ``n_jobs=-1`` still runs in parallel inside it, and it is kept between calls so jaxsel
    compiles once per shape; one that runs out of time is killed and a fresh one started."""

    def __init__(self, workers: int, limit: float):
        self.workers, self.limit, self.proc = workers, limit, None

    def __call__(self, *args, limit: float | None = None) -> dict:
        if not self.workers:
            return _attempt(args)
        limit = limit or self.limit
        if self.proc is None:
            ctx = mp.get_context("spawn")
            self.jobs, self.done = ctx.Queue(), ctx.Queue()
            self.proc = ctx.Process(target=_serve, args=(self.jobs, self.done))
            self.proc.start()
        self.jobs.put(args)
        try:
            return self.done.get(timeout=limit)
        except queue.Empty:
            self.close(kill=True)
            return {"status": "timeout", "limit_s": limit}

    def close(self, kill: bool = False):
        if self.proc is None:
            return
        if not kill:
            self.jobs.put(None)
            self.proc.join(30)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join()
        for q in (self.jobs, self.done):
            q.close()
            q.join_thread()
        self.proc = None


def _attempt(args) -> dict:
    """A method's result, or the one-line reason it failed (a result too)."""
    try:
        return {"status": "ok", **run_method(*args)}
    except Exception as exc:  # noqa: BLE001 — the table reports it
        return {"status": "error", "why": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}


def _serve(jobs, done):
    threading.Thread(target=_exit_with_parent, daemon=True).start()
    while (args := jobs.get()) is not None:
        done.put(_attempt(args))


def _exit_with_parent():
    """A worker whose parent was killed stops too, instead of computing for nobody."""
    parent = mp.parent_process()
    while parent is None or parent.is_alive():
        time.sleep(5)
    os._exit(1)


# --------------------------------------------------------------------------- the judge


class Judge:
    """RandomForest(200) on outer split ``r``'s training part → macro-F1 on its test part,
    cached by (split, subset) in ``path``."""

    def __init__(self, name: str, path: Path):
        self.name, self.path = name, path
        self.cache = json.loads(path.read_text()) if path.exists() else {}
        self.fresh = 0

    def __call__(self, r: int, mask) -> float:
        from sklearn.ensemble import RandomForestClassifier
        from sklearn.metrics import f1_score

        mask = np.asarray(mask, bool)
        key = f"{r}:{np.packbits(mask).tobytes().hex()}:{mask.size}"
        if key not in self.cache:
            sp = Q.split(self.name, r)
            rng = np.random.default_rng([r, 31])
            n = len(sp.y_train)
            rows = (
                np.sort(rng.choice(n, JUDGE_ROWS, replace=False))
                if n > JUDGE_ROWS
                else np.arange(n)
            )
            if mask.any():
                forest = RandomForestClassifier(JUDGE_TREES, random_state=0, n_jobs=-1)
                forest.fit(sp.X_train[rows][:, mask], sp.y_train[rows])
                pred = forest.predict(sp.X_test[:, mask])
            else:  # the empty subset predicts the training majority
                pred = np.full(len(sp.y_test), np.bincount(sp.y_train).argmax())
            self.cache[key] = float(f1_score(sp.y_test, pred, average="macro"))
            self.fresh += 1
            if self.fresh % 20 == 0:
                self.save()
        return self.cache[key]

    def save(self):
        write_json(self.path, self.cache)


# --------------------------------------------------------------------------- the protocol


def collect(name: str, args, runner: Runner, work: Path) -> dict:
    """Every method on every split of ``name`` (kept under ``work`` as they finish)."""
    runs: dict = {m: [] for m in args.methods}
    d = Q.n_features(name)
    for r in range(args.splits):
        k_jaxsel = None
        for method in args.methods:
            path = work / name / str(r) / f"{method}.json"
            if path.exists():
                res = json.loads(path.read_text())
            elif method == "jaxsel_no_polish":
                # The same training and selection as jaxsel's (same seed, same budget) up to
                # the polish: its winner before the polish is what polish_fits=0 selects.
                j = runs["jaxsel"][r]
                res = (
                    {"status": "ok", **j["no_polish"], "from": "jaxsel"}
                    if "no_polish" in j
                    else {"status": "skipped", "why": "the jaxsel run of this split did not finish"}
                )
            elif any(x["status"] not in ("ok", "not run") for x in runs[method]):
                res = {"status": "skipped", "why": "ran out of time on an earlier split"}
            elif args.report_only:
                res = {"status": "not run"}
            elif method == "jaxsel_k" and k_jaxsel is None:
                res = {"status": "skipped", "why": "the jaxsel run of this split did not finish"}
            else:
                k_max = max(min(d, FRONT_MAX), k_jaxsel or 0)
                wide = d >= WIDE_D and method in JAXSEL_METHODS
                limit = max(runner.limit, WIDE_LIMIT) if wide else None
                res = runner(name, r, method, k_max, args.jaxsel_params, k_jaxsel, limit=limit)
                write_json(path, res)
            runs[method].append(res)
            if method == "jaxsel" and res["status"] == "ok":
                k_jaxsel = int(sum(res["mask"]))
            shown = f"{res['seconds']:.1f} s" if res["status"] == "ok" else res["status"]
            if not (args.report_only and res["status"] == "not run"):
                print(f"  {name} split {r} {method:17s} {shown}", flush=True)
    return runs


def mean_se(xs) -> tuple[float, float, int]:
    xs = np.asarray([x for x in xs if x is not None], float)
    if not len(xs):
        return float("nan"), float("nan"), 0
    se = float(xs.std(ddof=1) / np.sqrt(len(xs))) if len(xs) > 1 else float("nan")
    return float(xs.mean()), se, len(xs)


def _top(order, k, d) -> np.ndarray:
    m = np.zeros(d, bool)
    m[np.asarray(order[:k], int)] = True
    return m


def judge_dataset(name: str, runs: dict, judge: Judge, splits: int) -> dict:
    """Per method: its outer-test macro-F1 per split (and per k for the classic fronts), its
    size, its seconds; jaxsel against each method at jaxsel's k, paired by split."""
    d = Q.n_features(name)
    ks = list(range(1, min(d, FRONT_MAX) + 1))
    jax_k = [int(sum(x["mask"])) if x["status"] == "ok" else None for x in runs.get("jaxsel", [])]
    roles = Q.roles(name)
    out: dict = {"d": d, "methods": {}}
    for method, res in runs.items():
        entry: dict = {
            "status": [x["status"] for x in res],
            "seconds": [x.get("seconds") for x in res],
            "dropped": sorted({c for x in res for c in x.get("dropped", [])}),
        }
        ok = [(r, x) for r, x in enumerate(res) if x["status"] == "ok"]
        if method in (*JAXSEL, *SIZED):
            masks = {r: np.asarray(x["mask"], bool) for r, x in ok}
            if method == "jaxsel_front":
                entry["points"] = _front_points(ok, judge, splits)
        else:
            front = {
                k: [judge(r, _top(x["order"], k, d)) for r, x in ok if k <= len(x["order"])]
                for k in ks
            }
            entry["front"] = {k: mean_se(v)[:2] for k, v in front.items() if v}
            masks = {
                r: _top(x["order"], jax_k[r], d)
                for r, x in ok
                if r < len(jax_k) and jax_k[r] is not None and jax_k[r] <= len(x["order"])
            }
            if method == "boruta":
                own = {r: np.isin(np.arange(d), x["own"]) for r, x in ok}
                entry["own_k"] = [int(m.sum()) for m in own.values()]
                entry["own_f1"] = [judge(r, m) for r, m in own.items()]
        f1 = [judge(r, masks[r]) if r in masks else None for r in range(splits)]
        entry["f1"] = f1
        entry["k"] = [int(masks[r].sum()) if r in masks else None for r in range(splits)]
        if roles is not None:
            entry["roles"] = [_role_counts(masks[r], roles) for r in sorted(masks)]
        out["methods"][method] = entry
    if roles is not None:
        n = len(roles.informative)
        noise = np.isin(np.arange(d), roles.noise[:n])
        out["oracle"] = {
            "informative": [
                judge(r, np.isin(np.arange(d), roles.informative)) for r in range(splits)
            ],
            "noise": [judge(r, noise) for r in range(splits)],
        }
    judge.save()
    return out


def _front_points(ok: list, judge: Judge, splits: int) -> dict:
    """The front's points by count penalty: per split, the size and the outer-test macro-F1
    of the subset that penalty selected (None where the split did not finish)."""
    lams = sorted({lam for _, x in ok for lam in x["front"]}, key=float)
    points = {}
    for lam in lams:
        k, f1 = [None] * splits, [None] * splits
        for r, x in ok:
            if lam in x["front"]:
                m = np.asarray(x["front"][lam], bool)
                k[r], f1[r] = int(m.sum()), judge(r, m)
        points[lam] = {"k": k, "f1": f1}
    return points


def front_versus_classic(result: dict, runs: dict, judge: Judge, d: int) -> dict:
    """Each front point against the best classic selector at the same k, split by split: the
    classic's subset of that split's k on that split, the paired difference mean ± SE."""
    points = result["methods"]["jaxsel_front"].get("points", {})
    out = {}
    for lam, p in points.items():
        best = None
        for m in CLASSIC:
            pairs = [
                (f, judge(r, _top(runs[m][r]["order"], k, d)))
                for r, (k, f) in enumerate(zip(p["k"], p["f1"], strict=True))
                if k is not None and r < len(runs.get(m, [])) and runs[m][r]["status"] == "ok"
                and k <= len(runs[m][r]["order"])
            ]  # fmt: skip
            if len(pairs) < 2:
                continue
            theirs = mean_se([b for _, b in pairs])[0]
            if best is None or theirs > best[1]:
                best = (m, theirs, [a - b for a, b in pairs])
        if best is None:
            continue
        mean, se, n = mean_se(best[2])
        out[lam] = {
            "best_classic": best[0],
            "its_f1": best[1],
            "mean": mean,
            "se": se,
            "splits": n,
            "verdict": verdict(mean, se, n),
        }
    judge.save()
    return out


def _role_counts(mask, roles: Q.Roles) -> dict:
    chosen = set(np.flatnonzero(mask).tolist())
    return {
        "informative_recall": len(chosen & set(roles.informative)) / len(roles.informative),
        "useful": len(chosen & set(roles.useful)),
        "noise": len(chosen & set(roles.noise)),
    }


def versus(result: dict, a: str, b: str) -> dict | None:
    """``a`` − ``b`` on the splits both finished: mean ± SE of the paired difference."""
    fa, fb = result["methods"][a]["f1"], result["methods"][b]["f1"]
    diffs = [x - y for x, y in zip(fa, fb, strict=True) if x is not None and y is not None]
    if not diffs:
        return None
    mean, se, n = mean_se(diffs)
    return {"mean": mean, "se": se, "splits": n, "verdict": verdict(mean, se, n)}


def verdict(mean: float, se: float, splits: int) -> str:
    """A tie within one SE; one split has no SE, so it decides nothing."""
    if splits < 2:
        return "one split"
    tie = not np.isfinite(se) or abs(mean) <= se * (1 + 1e-9)
    return "tie" if tie else ("win" if mean > 0 else "loss")


def summarize(result: dict) -> dict:
    """jaxsel against the best classic selector at its k, and against each ablation."""
    methods = result["methods"]
    if "jaxsel" not in methods:
        return {}
    classic = [m for m in CLASSIC if m in methods and mean_se(methods[m]["f1"])[2]]
    best = max(classic, key=lambda m: mean_se(methods[m]["f1"])[0], default=None)
    out = {"best_classic_at_k": best}
    for other in (best, *[m for m in JAXSEL[1:] if m in methods]):
        if other is not None:
            out[f"vs_{other}"] = versus(result, "jaxsel", other)
    if "jaxsel_k" in methods:
        out["k_vs_jaxsel"] = versus(result, "jaxsel_k", "jaxsel")
    if "jaxsel_front" in methods:
        pairs = [
            (a, b)
            for a, b in zip(
                methods["jaxsel_front"]["seconds"], methods["jaxsel"]["seconds"], strict=True
            )
            if a is not None and b is not None
        ]
        out["front_cost"] = float(np.mean([a / b for a, b in pairs])) if pairs else None
    return out


# --------------------------------------------------------------------------- the report


def _fmt(xs) -> str:
    mean, se, n = mean_se(xs)
    if not n:
        return "—"
    return f"{mean:.3f} ± {se:.3f}" if np.isfinite(se) else f"{mean:.3f}"


def _k(ks) -> str:
    mean, _, n = mean_se(ks)
    return f"{mean:.1f}" if n else "—"


def _status(entry) -> str:
    n = len(entry["status"])
    idle = sum(s == "not run" for s in entry["status"])
    bad = sum(s not in ("ok", "not run") for s in entry["status"])
    parts = [f"{bad} of {n} not finished"] * bool(bad) + [f"{idle} of {n} not run"] * bool(idle)
    return f" ({', '.join(parts)})" if parts else ""


def _secs(entry) -> str:
    s = [x for x in entry["seconds"] if x is not None]
    return f"{np.mean(s):.1f}" if s else "—"


def _kf(m: dict, method: str) -> str:
    """'mean k, F1 ± SE' of a method, or a dash."""
    if method not in m:
        return "—"
    e = m[method]
    if not mean_se(e["k"])[2]:
        return "—" + _status(e)
    return f"{_k(e['k'])}, {_fmt(e['f1'])}{_status(e)}"


def markdown(results: dict, header: str, limit: float) -> str:
    lines = [
        header,
        "",
        "Outer-test macro-F1 (RandomForest(200) judge), mean ± SE over outer splits; seconds",
        "are each method's mean wall-clock per split (compile included; the first split of a",
        "jaxsel variant also compiles). jaxsel − other: paired per split; a tie when within",
        f"one SE. A method that did not finish within {limit:.0f} s ({WIDE_LIMIT:.0f} s for jaxsel's",
        f"variants where d ≥ {WIDE_D}) is marked.",
        "",
        "| dataset | d | jaxsel k | jaxsel F1 | s | best classic at k | its F1 | jaxsel − it "
        "| no PPO: k, F1 | no polish: k, F1 | greedy fwd: k, F1 |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, res in results.items():
        m, s = res["methods"], res.get("summary", {})
        if "jaxsel" not in m:
            continue
        j = m["jaxsel"]
        best = s.get("best_classic_at_k")
        vs = s.get(f"vs_{best}") if best else None

        lines.append(
            f"| {name} | {res['d']} | {_k(j['k'])} | {_fmt(j['f1'])}{_status(j)} "
            f"| {_secs(j)} | {best or '—'} | {_fmt(m[best]['f1']) if best else '—'} "
            f"| {_vs(vs)} | {_kf(m, 'jaxsel_no_ppo')} | {_kf(m, 'jaxsel_no_polish')} "
            f"| {_kf(m, 'greedy_forward')} |"
        )
    for name, res in results.items():
        lines += ["", f"### {name} (d = {res['d']})", ""]
        lines += [
            "| method | k (mean) | F1 at jaxsel's k | s per split | best on the front (k: F1) "
            "| jaxsel − method |",
            "|---|---|---|---|---|---|",
        ]
        for method, e in res["methods"].items():
            front = e.get("front") or {}
            top = max(front.items(), key=lambda kv: kv[1][0], default=None)
            top_s = f"{top[0]}: {top[1][0]:.3f}" if top else "—"
            vs = (
                versus(res, "jaxsel", method)
                if method != "jaxsel" and "jaxsel" in res["methods"]
                else None
            )
            lines.append(
                f"| {method} | {_k(e['k'])} | {_fmt(e['f1'])}{_status(e)} "
                f"| {_secs(e)} | {top_s} | {_vs(vs)} |"
            )
        lines += _front_lines(res)
        if "oracle" in res:
            o = res["oracle"]
            lines += [
                "",
                f"Known informative columns: {_fmt(o['informative'])}; as many noise columns: "
                f"{_fmt(o['noise'])}.",
            ]
            roles = [
                f"{method} {np.mean([x['informative_recall'] for x in e['roles']]):.2f} / "
                f"{np.mean([x['noise'] for x in e['roles']]):.1f}"
                for method, e in res["methods"].items()
                if e.get("roles")
            ]
            if roles:
                lines.append("Informative recall / noise columns kept: " + "; ".join(roles) + ".")
    return "\n".join(lines) + "\n"


def _front_lines(res: dict) -> list[str]:
    """The front's table: per count penalty, k and F1 beside the best classic at those k."""
    points = res["methods"].get("jaxsel_front", {}).get("points")
    if not points:
        return []
    s = res.get("summary", {})
    cost = s.get("front_cost")
    k_vs = s.get("k_vs_jaxsel")
    lines = [
        "",
        "jaxsel's front (`PPOSelector(front=True)`), per count penalty λ: k and F1 per split's "
        "point; the best classic selector at the same k on the same split, paired"
        + (f"; the front costs {cost:.1f}× the default run's seconds" if cost else "")
        + (f". `jaxsel_k` (the default's k) − jaxsel: {_vs(k_vs)}" if k_vs else "")
        + ".",
        "",
        "| λ | k (mean) | F1 | best classic at k | its F1 | front − it |",
        "|---|---|---|---|---|---|",
    ]
    versus_ = res.get("front_vs_classic", {})
    for lam, p in points.items():
        v = versus_.get(lam)
        best, theirs = (v["best_classic"], f"{v['its_f1']:.3f}") if v else ("—", "—")
        lines.append(f"| {lam} | {_k(p['k'])} | {_fmt(p['f1'])} | {best} | {theirs} | {_vs(v)} |")
    return lines


def _vs(v) -> str:
    if not v:
        return "—"
    se = f" ± {v['se']:.3f}" if np.isfinite(v["se"]) else ""
    return f"{v['mean']:+.3f}{se} ({v['verdict']})"


def plot(name: str, res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for method, e in res["methods"].items():
        front = e.get("front")
        if front:
            ks = sorted(int(k) for k in front)
            mean = np.array([front[k][0] if k in front else front[str(k)][0] for k in ks])
            se = np.nan_to_num(
                np.array([front[k][1] if k in front else front[str(k)][1] for k in ks])
            )
            ax.plot(ks, mean, label=method, lw=1.2)
            ax.fill_between(ks, mean - se, mean + se, alpha=0.15)
    for method, marker in zip(JAXSEL, ("*", "o", "s", "^"), strict=True):
        e = res["methods"].get(method)
        if e and mean_se(e["f1"])[2]:
            k, f = mean_se(e["k"]), mean_se(e["f1"])
            ax.errorbar(
                k[0], f[0], xerr=np.nan_to_num(k[1]), yerr=np.nan_to_num(f[1]), fmt=marker,
                ms=11 if method == "jaxsel" else 7, color="k" if method == "jaxsel" else None,
                label=f"{method} (mean k)", capsize=3,
            )  # fmt: skip
    points = res["methods"].get("jaxsel_front", {}).get("points", {})
    at = [(mean_se(p["k"]), mean_se(p["f1"])) for p in points.values() if mean_se(p["k"])[2]]
    if at:
        ax.errorbar(
            [k[0] for k, _ in at], [f[0] for _, f in at],
            xerr=[np.nan_to_num(k[1]) for k, _ in at], yerr=[np.nan_to_num(f[1]) for _, f in at],
            fmt="D-", color="k", lw=1.5, ms=5, capsize=2, label="jaxsel front (per λ, mean k)",
        )  # fmt: skip
    ax.set_xlabel("subset size k")
    ax.set_ylabel("outer-test macro-F1 (RF(200) judge)")
    ax.set_title(f"{name}: d = {res['d']}, mean ± SE over outer splits")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


# --------------------------------------------------------------------------- main


def _names(text: str, known: tuple, what: str) -> tuple:
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise SystemExit(
            f"error: unknown {what} {', '.join(bad) or '(none)'}; choose from {', '.join(known)}"
        )
    return names


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick",
        action="store_true",
        help=f"{', '.join(QUICK['datasets'])}, {QUICK['splits']} splits",
    )
    ap.add_argument(
        "--core",
        action="store_true",
        help=f"run {', '.join(CORE_METHODS)} on {', '.join(CORE_DATASETS)} (their kept runs "
        "deleted first), then report every dataset's kept results",
    )
    ap.add_argument("--datasets", help=f"comma-separated, from {', '.join(Q.DATASETS)}")
    ap.add_argument("--methods", help=f"comma-separated, from {', '.join(METHODS)}")
    ap.add_argument("--splits", type=int, help="outer splits (default 5; --quick 3)")
    ap.add_argument(
        "--time-limit", type=float, help="seconds per method and split (default 300; --quick 240)"
    )
    ap.add_argument("--workers", type=int, default=1, help="0: run in this process, no time limit")
    ap.add_argument(
        "--report-only",
        action="store_true",
        help="run no method: judge and report the results kept under --out (a method without "
        "one is 'not run')",
    )
    ap.add_argument(
        "--jaxsel-params",
        type=json.loads,
        default={},
        help="PPOSelector parameters over its defaults, as JSON (smoke tests)",
    )
    ap.add_argument(
        "--out", help="folder for per-run results (default benchmarks/results/quality_runs[_quick])"
    )
    ap.add_argument(
        "--json", help="the results JSON (default benchmarks/results/quality[_quick].json)"
    )
    args = ap.parse_args(argv)
    if args.core:
        return core_tier(args)
    mode = QUICK if args.quick else FULL
    args.datasets = (
        _names(args.datasets, Q.DATASETS, "dataset") if args.datasets else mode["datasets"]
    )
    args.methods = _names(args.methods, METHODS, "method") if args.methods else METHODS
    if "jaxsel" in args.methods:  # first: the others are judged at its k, split by split
        args.methods = ("jaxsel", *[m for m in args.methods if m != "jaxsel"])
    elif "jaxsel_no_polish" in args.methods:
        raise SystemExit("error: jaxsel_no_polish is read off the jaxsel runs; add jaxsel")
    args.splits = args.splits or mode["splits"]
    if args.splits < 2:
        raise SystemExit("error: --splits must be at least 2 (a standard error needs two)")
    limit = args.time_limit or mode["time_limit"]
    suffix = "_quick" if args.quick else ""
    json_path = Path(args.json or RESULTS / f"quality{suffix}.json")
    work = Path(args.out or RESULTS / f"quality_runs{suffix}")
    header = f"{machine_line()}\n# python benchmarks/bench_quality.py {' '.join(argv if argv is not None else sys.argv[1:])}"
    print(header, flush=True)
    runner = Runner(args.workers, limit)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # so that the worker is closed
    results, t0 = {}, time.perf_counter()
    try:
        for name in args.datasets:
            runs = collect(name, args, runner, work)
            judge = Judge(name, work / name / "judge.json")
            results[name] = judge_dataset(name, runs, judge, args.splits)
            results[name]["summary"] = summarize(results[name])
            if "jaxsel_front" in results[name]["methods"]:
                results[name]["front_vs_classic"] = front_versus_classic(
                    results[name], runs, judge, Q.n_features(name)
                )
            plot(name, results[name], json_path.parent / f"{json_path.stem}_{name}.png")
    finally:
        runner.close()
    wall = time.perf_counter() - t0
    doc = {
        "header": header,
        "protocol": {
            "splits": args.splits,
            "judge": f"RandomForest({JUDGE_TREES}), seed 0, ≤ {JUDGE_ROWS} train rows",
            "front_max_k": FRONT_MAX,
            "time_limit_s": limit,
            "test_size": Q.TEST_SIZE,
        },  # fmt: skip
        "wall_clock_s": wall,
        "datasets": results,
    }
    write_json(json_path, doc)
    write_text(
        json_path.with_suffix(".md"),
        markdown(results, header, limit)
        + f"\nThis invocation: {wall / 60:.1f} min (results already kept under {work.name}/ are read, "
        "not rerun).\n",
    )
    print(json_path.with_suffix(".md").read_text())
    return doc


def core_tier(args) -> dict:
    """``--core``: jaxsel's variants rerun on the core datasets, then the full report."""
    if args.quick or args.datasets or args.methods or args.report_only:
        raise SystemExit("error: --core chooses the datasets and methods itself")
    work = Path(args.out or RESULTS / "quality_runs")
    for name in CORE_DATASETS:
        for path in (work / name).glob("*/*.json"):
            if path.stem in CORE_METHODS:
                path.unlink()
    common = ["--workers", str(args.workers), "--out", str(work)]
    if args.time_limit:
        common += ["--time-limit", str(args.time_limit)]
    t0 = time.perf_counter()
    main(["--datasets", ",".join(CORE_DATASETS), "--methods", ",".join(CORE_METHODS), *common])
    print(f"core tier: {(time.perf_counter() - t0) / 60:.1f} min", flush=True)
    return main(["--report-only", *common, *(["--json", args.json] if args.json else [])])


if __name__ == "__main__":
    main()
