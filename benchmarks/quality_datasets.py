"""The datasets of ``bench_quality.py`` and their repeated outer splits, all offline.

Each dataset gives, for split ``r``, the outer training part (with the groups a time series is
split by) and the outer test part; synthetic designs also say which columns are informative,
useful (informative or built from them) and noise. The simulated robot is split by its
block/run split (``robot_dataset(split_seed=r)``: the low-pass is applied on each side after
the split), every other table by a stratified shuffle split (its rows are independent draws).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
from sklearn import datasets as skd
from sklearn.model_selection import StratifiedShuffleSplit

from jaxsel.data.robot import robot_dataset

TEST_SIZE = 0.3


@dataclasses.dataclass(frozen=True)
class Split:
    X_train: np.ndarray
    y_train: np.ndarray
    groups_train: np.ndarray | None  # blocks/runs of a time series; None for independent rows
    X_test: np.ndarray
    y_test: np.ndarray
    feature_names: tuple


@dataclasses.dataclass(frozen=True)
class Roles:
    """Column roles of a synthetic design (indices into the feature columns)."""

    informative: tuple
    useful: tuple  # informative, or a linear combination / copy of informative columns
    noise: tuple


@dataclasses.dataclass(frozen=True)
class Table:
    """A whole table whose outer splits are stratified shuffle splits."""

    X: np.ndarray
    y: np.ndarray
    feature_names: tuple
    roles: Roles | None = None


ROBOT_COMBOS = {
    "robot_1": (1.0,),
    "robot_1+2": (1.0, 2.0),
    "robot_1+2+3": (1.0, 2.0, 3.0),
    "robot_1+2+3+5": (1.0, 2.0, 3.0, 5.0),  # all loads
}
# The robot with the magnitude and every sensor axis as signals (``axes="both"``): 4 × 23
# columns named ``a_…``, ``ax_…``, ``ay_…``, ``az_…``, for feature groups by signal
# (``bench_groups.py``).
ROBOT_SIGNALS = {"robot_1_signals": (1.0,)}


def _with_roles(prefix: str, X, y, n_inf: int, n_useful: int) -> Table:
    d = X.shape[1]
    roles = Roles(tuple(range(n_inf)), tuple(range(n_useful)), tuple(range(n_useful, d)))
    return Table(X.astype(np.float32), y, tuple(f"{prefix}{i:03d}" for i in range(d)), roles)


def _classification(prefix: str, **design) -> Table:
    """``make_classification`` unshuffled (informative, redundant, repeated, then noise
    columns), seed 0."""
    X, y = skd.make_classification(**design, shuffle=False, random_state=0)
    useful = design["n_informative"] + design["n_redundant"] + design.get("n_repeated", 0)
    return _with_roles(prefix, X, y, design["n_informative"], useful)


def _parity() -> Table:
    """3-bit parity: each informative column is useless alone (the label is the XOR of their
    signs), plus 17 noise columns."""
    rng = np.random.default_rng(0)
    n = 1500
    bits = rng.integers(0, 2, (n, 3))
    informative = (2 * bits - 1) + 0.35 * rng.standard_normal((n, 3))
    y = bits.sum(axis=1) % 2
    X = np.concatenate([informative, rng.standard_normal((n, 17))], axis=1)
    return _with_roles("p", X, y, 3, 3)


# NIPS 2003 Madelon's design: 5 informative columns on the vertices of a 5-D hypercube (32
# clusters, 16 a class), 15 linear combinations of them, 480 noise; 2 classes.
MADELON = dict(
    n_samples=2000, n_features=500, n_informative=5, n_redundant=15, n_repeated=0,
    n_classes=2, n_clusters_per_class=16, flip_y=0.01, class_sep=1.0,
)  # fmt: skip
# 6 informative, 6 redundant (linear combinations), 4 repeated, 24 noise; 3 classes.
MIXED = dict(
    n_samples=1500, n_features=40, n_informative=6, n_redundant=6, n_repeated=4, n_classes=3,
    n_clusters_per_class=2,
)  # fmt: skip
# d = 1,000: 10 informative, 10 redundant, 980 noise; 2 classes.
WIDE = dict(n_samples=1000, n_features=1000, n_informative=10, n_redundant=10, n_classes=2)
# The test suite's: 2 informative columns among 6, 300 rows.
TINY = dict(n_samples=300, n_features=6, n_informative=2, n_redundant=0, n_classes=2)


def _sklearn(loader) -> Table:
    b = loader()
    names = getattr(b, "feature_names", None)
    names = tuple(str(n) for n in names) if names is not None else None
    if names is None or len(set(names)) != b.data.shape[1]:
        names = tuple(f"px{i:02d}" for i in range(b.data.shape[1]))
    return Table(b.data.astype(np.float32), b.target, names)


TABLES = {
    "breast_cancer": lambda: _sklearn(skd.load_breast_cancer),
    "wine": lambda: _sklearn(skd.load_wine),
    "digits": lambda: _sklearn(skd.load_digits),
    "madelon": lambda: _classification("m", **MADELON),
    "parity": _parity,
    "mixed": lambda: _classification("x", **MIXED),
    "wide": lambda: _classification("w", **WIDE),
    "tiny": lambda: _classification("t", **TINY),
}
DATASETS = (*ROBOT_COMBOS, *ROBOT_SIGNALS, *TABLES)


@functools.lru_cache(maxsize=4)
def table(name: str) -> Table:
    return TABLES[name]()


def roles(name: str) -> Roles | None:
    return table(name).roles if name in TABLES else None


def n_features(name: str) -> int:
    if name in ROBOT_SIGNALS:
        return 92
    return 23 if name in ROBOT_COMBOS else table(name).X.shape[1]


@functools.lru_cache(maxsize=8)
def split(name: str, r: int) -> Split:
    """Outer split ``r`` of dataset ``name``: the same for every method and every process."""
    if name in ROBOT_COMBOS or name in ROBOT_SIGNALS:
        loads = ROBOT_COMBOS.get(name) or ROBOT_SIGNALS[name]
        ds = robot_dataset(
            loads,
            seed=0,
            split_seed=r,
            test_size=TEST_SIZE,
            axes="both" if name in ROBOT_SIGNALS else "magnitude",
        )
        tr, te = ds.train(), ds.test()
        return Split(tr.X, tr.y, tr.block, te.X, te.y, tuple(ds.feature_names))
    t = table(name)
    sss = StratifiedShuffleSplit(n_splits=r + 1, test_size=TEST_SIZE, random_state=0)
    train, test = list(sss.split(t.X, t.y))[r]
    return Split(t.X[train], t.y[train], None, t.X[test], t.y[test], t.feature_names)
