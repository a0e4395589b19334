"""Shared pieces of the paper experiments (Table 4, Figs 4-5 and 8-12).

Datasets per load combination, the PPO and classic-selector masks (each a mask.json, cached
under ``<results>/masks`` and reused while the data fingerprint matches), CNN-LSTM scores
(cached by combination, features, seeds and config), and the header that says which command,
date and machine produced a table.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import hashlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent.parent / "benchmarks"))

from machine import cpu_model  # noqa: E402

from jaxsel import data
from jaxsel.agents.config import Hyperparams, TrainConfig
from jaxsel.io.atomic import write_json
from jaxsel.io.export import load_mask, save_mask
from jaxsel.models.cnn_lstm import ClassifierConfig, fit_classifiers
from jaxsel.reward import RewardConfig, RewardWeights
from jaxsel.reward.host import Reward
from jaxsel.run import RunSpec, train_run
from jaxsel.search import classic as B
from jaxsel.search.config import SelectionConfig
from jaxsel.search.heldout import heldout_metrics

HERE = Path(__file__).resolve().parent
COMBOS = {"1": (1.0,), "1+2": (1.0, 2.0), "1+2+3": (1.0, 2.0, 3.0), "1+2+3+5": (1.0, 2.0, 3.0, 5.0)}
PAPER_METHODS = ("skb", "rfe", "rffi")


# The smoke mode's agents: a small network and rollout, which compile in a few seconds.
SMOKE_NETWORK = dict(num_envs=16, num_steps=8, update_epochs=2, num_minibatches=2, hidden=(32,))


@dataclasses.dataclass(frozen=True)
class Mode:
    """How big an experiment run is: ``full`` (the results), ``quick`` (≤ 5 min), ``smoke``."""

    name: str
    ppo_steps: int
    seeds: tuple
    classifier: ClassifierConfig
    combos: tuple
    methods: tuple
    updates_per_chunk: int = TrainConfig.updates_per_chunk
    selection: SelectionConfig = SelectionConfig()
    reward_config: RewardConfig = RewardConfig(seed=0)
    network: dict = dataclasses.field(default_factory=dict)  # TrainConfig fields, if not default

    def train_config(self, **kw) -> TrainConfig:
        return TrainConfig(
            total_steps=self.ppo_steps,
            updates_per_chunk=self.updates_per_chunk,
            **self.network,
            **kw,
        )

    @classmethod
    def of(cls, quick: bool, combos=None, methods=None, seeds=None, epochs=None, smoke=False):
        if smoke:  # the test that keeps the scripts working: seconds of work, no meaning
            mode = cls(
                "smoke",
                ppo_steps=512,
                seeds=(0,),
                classifier=ClassifierConfig(max_epochs=1, patience=1, train_stride=8),
                combos=("1",),
                methods=("skb",),
                updates_per_chunk=1,
                selection=SelectionConfig(selection_starts=2, verify_top=2, polish_fits=2),
                reward_config=RewardConfig(seed=0, rf_trees=20, rf_max_fit_rows=1000, teacher="rf"),
                network=SMOKE_NETWORK,
            )
        elif quick:
            mode = cls(
                "quick",
                ppo_steps=8192,
                seeds=(0,),
                classifier=ClassifierConfig(max_epochs=6, patience=3, train_stride=4),
                combos=("1",),
                methods=B.METHODS,
            )
        else:
            mode = cls("full", 81_920, (0, 1, 2), ClassifierConfig(), tuple(COMBOS), B.METHODS)
        if combos:
            unknown = [c for c in combos if c not in COMBOS]
            if unknown:
                raise SystemExit(f"error: unknown combination(s) {unknown}; use {list(COMBOS)}")
            mode = dataclasses.replace(mode, combos=tuple(combos))
        if methods:
            unknown = [m for m in methods if m not in B.METHODS]
            if unknown:
                raise SystemExit(f"error: unknown selector(s) {unknown}; use {list(B.METHODS)}")
            mode = dataclasses.replace(mode, methods=tuple(methods))
        if seeds:
            mode = dataclasses.replace(mode, seeds=tuple(seeds))
        if epochs:
            cfg = dataclasses.replace(mode.classifier, max_epochs=epochs)
            mode = dataclasses.replace(mode, classifier=cfg)
        return mode


def add_mode_arguments(ap) -> None:
    ap.add_argument("--quick", action="store_true", help="small run (≤ 5 min on 2 cores)")
    ap.add_argument("--results", help="output folder (default experiments/results[/quick])")
    ap.add_argument("--combos", help="load combinations, e.g. 1,1+2 (default: the mode's)")
    ap.add_argument("--methods", help="classic selectors, e.g. skb,rfe (default: all six)")
    ap.add_argument("--seeds", help="classifier seeds, e.g. 0,1,2 (default: the mode's)")
    ap.add_argument("--epochs", type=int, help="max CNN-LSTM epochs (default: the mode's)")
    ap.add_argument("--smoke", action="store_true", help="a tiny run for the smoke test")


def add_combo_argument(ap) -> None:
    ap.add_argument("--combo", help="one load combination (default: the mode's largest)")


def combo_from_args(args, mode: Mode) -> str:
    combo = args.combo or mode.combos[-1]
    if combo not in COMBOS:
        raise SystemExit(f"error: unknown combination '{combo}'; use {list(COMBOS)}")
    return combo


def mode_from_args(args) -> tuple[Mode, Path]:
    split = lambda s: [p.strip() for p in s.split(",") if p.strip()] if s else None  # noqa: E731
    seeds = [int(s) for s in split(args.seeds)] if args.seeds else None
    mode = Mode.of(
        args.quick, split(args.combos), split(args.methods), seeds, args.epochs, args.smoke
    )
    sub = "smoke" if args.smoke else "quick" if args.quick else ""
    results = Path(args.results) if args.results else HERE / "results" / sub
    results.mkdir(parents=True, exist_ok=True)
    return mode, results


def header(argv=None) -> str:
    """Command, date and machine, written above every table."""
    import jax
    import sklearn

    cpu = cpu_model()
    cmd = " ".join(["python", *(argv or sys.argv)])
    return (
        f"<!-- produced by `{cmd}` on {dt.date.today().isoformat()}; "
        f"{cpu}, {os.cpu_count()} cores; jax {jax.__version__}, "
        f"scikit-learn {sklearn.__version__}, python {platform.python_version()} -->"
    )


_DATASETS: dict = {}


def dataset(combo: str, salt_pepper: float = 0.0) -> data.Dataset:
    key = (combo, salt_pepper)
    if key not in _DATASETS:
        _DATASETS[key] = data.robot_dataset(COMBOS[combo], seed=0, test_salt_pepper=salt_pepper)
    return _DATASETS[key]


def _cached_mask(path: Path, fingerprint: dict):
    if path.exists():
        doc = load_mask(path)
        if doc["dataset"]["sha256"] == fingerprint["sha256"]:
            return doc
    return None


def ppo_mask(combo: str, mode: Mode, results: Path) -> dict:
    """The PPO selector's mask.json for one combination (default training, seed 0)."""
    ds = dataset(combo)
    path = results / "masks" / combo / "ppo.json"
    doc = _cached_mask(path, ds.fingerprint())
    if doc is not None and doc["config"]["train"]["total_steps"] == mode.ppo_steps:
        return doc
    spec = RunSpec(
        config=mode.train_config(),
        base=Hyperparams(),
        grid={},
        seeds=[0],
        weights=RewardWeights.default(),
        reward_config=mode.reward_config,
        selection=mode.selection,
    )
    doc = train_run(ds, spec, out=None, progress=False)
    save_mask(path, doc)
    return doc


def selector_masks(combo: str, k: int, mode: Mode, results: Path) -> dict:
    """label → mask.json of every classic selector, at the PPO size k and at its own best k."""
    ds = dataset(combo)
    fp = ds.fingerprint()
    reward = Reward(ds, config=mode.reward_config)
    out = {}
    for method in mode.methods:
        for size, tag in ((k, "PPO's k"), (None, "own k")):
            path = results / "masks" / combo / f"{method}_{'own' if size is None else size}.json"
            doc = _cached_mask(path, fp)
            if doc is None:
                t0 = time.perf_counter()
                mask = B.selector_mask(method, ds, reward, size, seed=0)
                doc = B.mask_doc(method, ds, reward, mask, size, 0, time.perf_counter() - t0)
                save_mask(path, doc)
            out[f"{method.upper()} ({tag})"] = doc
    return out


def rf_test_f1(combo: str, doc: dict) -> float:
    ds = dataset(combo)
    return heldout_metrics(ds, np.asarray(doc["mask"], dtype=bool), seed=0)["f1"]


class ScoreCache:
    """CNN-LSTM reports by (combination, noise, features, seeds, config), kept in a JSON file."""

    def __init__(self, path: Path):
        self.path = path
        self.rows = json.loads(path.read_text()) if path.exists() else {}

    def key(self, combo, names, seeds, config, noise=()) -> str:
        blob = json.dumps(
            [combo, list(names), list(seeds), dataclasses.asdict(config), list(noise)]
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def scores(self, combo: str, names, mode: Mode, noise=(0.0,)) -> list[dict]:
        """Per seed, per noise level: the CNN-LSTM report (trained once on clean data)."""
        k = self.key(combo, names, mode.seeds, mode.classifier, noise)
        if k not in self.rows:
            fitted = fit_classifiers(dataset(combo), names, mode.classifier, mode.seeds)
            rows = []
            for f in fitted:
                for p in noise:
                    rep = f.evaluate(dataset(combo, p))
                    rows.append({"seed": f.config.seed, "noise": p, **rep})
            self.rows[k] = rows
            write_json(self.path, self.rows)
        return self.rows[k]


def mean_std(xs) -> tuple[float, float]:
    xs = np.asarray(xs, dtype=float)
    return float(xs.mean()), float(xs.std())
