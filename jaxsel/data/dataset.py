"""The feature table with labels, groups and its leak-free train/test split.

A split keeps whole units on one side, stratified on each unit's label: single rows for a
table of independent rows, contiguous blocks of rows for a time series (no stretch of signal
lands on both sides), or whole runs / groups.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

from jaxsel.errors import JaxselError, listed

TASKS = ("classification", "regression")
# What a split keeps whole: "stratified" single rows, "block" consecutive rows, "group" whole
# groups (a time series' runs or recordings); "auto" groups where they are given, else rows.
SPLITS = ("auto", "stratified", "block", "group")


@dataclasses.dataclass(frozen=True)
class Dataset:
    """Feature rows with labels, names, groups and the train/test split."""

    X: np.ndarray  # (n, d) float32
    y: np.ndarray  # (n,) int32, 0..n_classes-1; float64 for a regression target
    feature_names: tuple
    class_names: tuple
    run: np.ndarray  # (n,) recording id
    block: np.ndarray  # (n,) id of the contiguous stretch a row belongs to (unique overall)
    condition: np.ndarray  # (n,) operating-condition id (0 when unknown)
    is_test: np.ndarray  # (n,) bool
    meta: dict = dataclasses.field(default_factory=dict)
    weight: np.ndarray | None = None  # (n,) row weights (``sample_weight``); None: ones
    task: str = "classification"  # or "regression": y real-valued, no classes

    @property
    def n_features(self) -> int:
        return self.X.shape[1]

    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    @property
    def is_regression(self) -> bool:
        return self.task == "regression"

    def strata(self) -> np.ndarray:
        """(n,) int labels a split balances: the classes, or a regression target's quartile."""
        return target_strata(self.y, self.task)

    def rows(self, mask) -> Dataset:
        mask = np.asarray(mask)
        return dataclasses.replace(
            self,
            X=self.X[mask],
            y=self.y[mask],
            run=self.run[mask],
            block=self.block[mask],
            condition=self.condition[mask],
            is_test=self.is_test[mask],
            weight=None if self.weight is None else self.weight[mask],
        )

    def train(self) -> Dataset:
        return self.rows(~self.is_test)

    def test(self) -> Dataset:
        return self.rows(self.is_test)

    def columns(self, names) -> Dataset:
        """Keep the named feature columns, in the given order."""
        index = {n: i for i, n in enumerate(self.feature_names)}
        missing = [n for n in names if n not in index]
        if missing:
            raise JaxselError(f"features not in the dataset: {listed(missing)}")
        cols = [index[n] for n in names]
        return dataclasses.replace(self, X=self.X[:, cols], feature_names=tuple(names))

    def fingerprint(self) -> dict:
        """sha256 over the table, labels, names and split: identifies the data a mask came from."""
        h = hashlib.sha256()
        for arr in (self.X, self.y, self.is_test):
            h.update(np.ascontiguousarray(arr).tobytes())
        if self.weight is not None:
            h.update(np.ascontiguousarray(self.weight, np.float64).tobytes())
        h.update("\x1f".join(self.feature_names).encode())
        h.update("\x1f".join(self.class_names).encode())
        if self.is_regression:
            h.update(b"regression")
        return {
            "sha256": h.hexdigest(),
            "shape": [int(s) for s in self.X.shape],
            "classes": list(self.class_names),
            "n_train": int((~self.is_test).sum()),
            "n_test": int(self.is_test.sum()),
        } | ({"task": "regression"} if self.is_regression else {})


def target_strata(y, task: str = "classification") -> np.ndarray:
    """``y`` itself for classes; for a real-valued target its quartile (0..3), so that a
    block split puts low and high targets on both sides."""
    if task != "regression":
        return np.asarray(y)
    y = np.asarray(y, np.float64)
    edges = np.quantile(y, [0.25, 0.5, 0.75]) if len(y) else []
    return np.searchsorted(edges, y, side="right").astype(np.int64)


def validate(ds: Dataset) -> Dataset:
    """Raise a one-line JaxselError for data no selector can learn from. Constant columns pass:
    a run leaves them out (``jaxsel.reward.rows.flat_columns``)."""
    if ds.X.ndim != 2:
        raise JaxselError(f"feature table must be 2-D (rows × features), got shape {ds.X.shape}")
    n, d = ds.X.shape
    if d == 0:
        raise JaxselError("feature table has no feature columns")
    if n == 0:
        raise JaxselError("feature table has no rows")
    if len(ds.feature_names) != d or len(set(ds.feature_names)) != d:
        raise JaxselError("feature names must be unique and one per column")
    bad = ~np.isfinite(ds.X)
    if bad.any():
        col = ds.feature_names[int(np.flatnonzero(bad.any(axis=0))[0])]
        raise JaxselError(
            f"feature column '{col}' holds NaN or inf values ({int(bad.sum())} cells)"
        )
    if ds.is_regression:
        if not np.isfinite(ds.y).all():
            raise JaxselError("the regression target holds NaN or inf values")
        for side, rows in (("train", ~ds.is_test), ("test", ds.is_test)):
            if len(np.unique(ds.y[rows])) < 2:
                raise JaxselError(f"the {side} split's target takes fewer than 2 values")
        return ds
    classes = np.unique(ds.y)
    if len(classes) < 2:
        raise JaxselError(f"need at least 2 classes, found {len(classes)}")
    check_split_sides(ds)
    for side, rows in (("train", ~ds.is_test), ("test", ds.is_test)):
        missing = sorted(set(range(ds.n_classes)) - set(np.unique(ds.y[rows]).tolist()))
        if missing:
            names = listed(ds.class_names[m] for m in missing)
            raise JaxselError(
                f"the {side} split has no rows of class {names}; use more data or another split"
            )
    return ds


def resolve_split(split: str, has_groups: bool) -> str:
    """``split`` with "auto" resolved: "group" where groups are given, else "stratified"."""
    if split not in SPLITS:
        raise JaxselError(f"split must be one of {', '.join(SPLITS)}, got {split!r}", "split")
    if split == "auto":
        return "group" if has_groups else "stratified"
    return split


def split_units(split: str, n: int, groups=None, block_rows: int = 50) -> np.ndarray:
    """(n,) ids of the units a split keeps whole: every row its own (``"stratified"``),
    consecutive runs of ``block_rows`` rows within each group, in row order (``"block"``), or
    each group (``"group"``). ``"auto"``: groups where given, else rows."""
    split = resolve_split(split, groups is not None)
    if groups is not None:
        groups = np.unique(np.asarray(groups), return_inverse=True)[1].astype(np.int64)
        if len(groups) != n:
            raise JaxselError(f"groups has {len(groups)} entries for {n} rows", "groups")
    if split == "stratified":
        if groups is not None:
            raise JaxselError(
                "split 'stratified' would put rows of one group on both sides; use split "
                "'group' (or 'block') with groups",
                "split",
                mentions=("groups",),
            )
        return np.arange(n, dtype=np.int64)
    if split == "group":
        if groups is None:
            raise JaxselError(
                "split 'group' needs groups (a group per row)", "split", mentions=("groups",)
            )
        return groups
    if not isinstance(block_rows, int | np.integer) or block_rows < 1:
        raise JaxselError(
            f"block_rows must be a positive integer, got {block_rows!r}", "block_rows"
        )
    return contiguous_blocks(np.zeros(n, np.int64) if groups is None else groups, int(block_rows))


def from_arrays(
    X,
    y,
    block=None,
    feature_names=None,
    class_names=None,
    test_size=0.3,
    block_rows=20,
    seed=0,
    task="classification",
    split=None,
) -> Dataset:
    """A Dataset from in-memory arrays (y already coded 0..C−1, or real-valued for
    ``task="regression"``). ``block``: the ids of the units the split keeps whole; without
    them, rows are taken in time order and cut into consecutive blocks of ``block_rows``.
    ``split`` names what the units are (recorded in ``meta``)."""
    X = np.asarray(X, np.float32)
    regression = task == "regression"
    y = np.asarray(y, np.float64 if regression else np.int32)
    n = len(y)
    if block is None:
        block, split = np.arange(n, dtype=np.int64) // max(1, block_rows), split or "block"
    block = np.asarray(block, np.int64)
    return Dataset(
        X=X,
        y=y,
        feature_names=tuple(feature_names or (f"f{i}" for i in range(X.shape[1]))),
        class_names=()
        if regression
        else tuple(class_names or (str(c) for c in range(int(y.max()) + 1))),
        run=np.zeros(n, np.int64),
        block=block,
        condition=np.zeros(n, np.int64),
        is_test=block_split(target_strata(y, task), block, test_size, seed),
        meta={"split": split, "test_size": test_size} if split else {},
        task=task,
    )


def fewest_units(test_size: float) -> int:
    """The fewest units of one class for which ``block_split`` puts one on the test side and
    two on the training side (so that the reward's inner split can hold one on each of its)."""
    m = 3
    while m - int(np.clip(np.ceil(test_size * m), 1, m - 1)) < 2:
        m += 1
    return m


UNIT_WORDS = {"stratified": "rows", "block": "blocks", "group": "groups", "run": "runs"}


def check_split_sides(ds: Dataset) -> None:
    """One line when a class lacks a test row or two training units (the reward's inner split
    needs one on each of its sides): how many units (rows, blocks, groups) each class has and
    how many a split of ``meta["test_size"]`` needs. Datasets without it are left to
    ``validate``'s per-side check."""
    test_size = ds.meta.get("test_size")
    if ds.is_regression or test_size is None:
        return
    y, block, is_test = ds.y, ds.block, ds.is_test
    classes = np.unique(y)
    short = [
        c
        for c in classes
        if not is_test[y == c].any() or len(np.unique(block[(y == c) & ~is_test])) < 2
    ]
    if not short:
        return
    units = UNIT_WORDS.get(ds.meta.get("split"), "blocks")
    counts = {int(c): len(np.unique(block[y == c])) for c in classes}
    fewest = sorted(counts, key=lambda c: (counts[c], c))
    listing = listed(f"{ds.class_names[c]}: {counts[c]}" for c in fewest)
    first = int(short[0])
    raise JaxselError(
        f"too few {units} for the split: class {ds.class_names[first]} has {counts[first]} "
        f"({len(counts)} classes, the fewest {units}: {listing}); a split with test_size {test_size:g} needs at "
        f"least {fewest_units(test_size)} {units} of every class",
        mentions=("test_size",),
    )


def block_split(y, blocks, test_size: float = 0.3, seed: int = 0) -> np.ndarray:
    """Boolean is_test: whole blocks go to test, stratified by each block's majority label.

    Every label's blocks are shuffled and taken into the test side until ``test_size`` of that
    label's rows are there, so each class lands on both sides whenever it has two blocks.
    """
    if not 0.0 < test_size < 1.0:
        raise JaxselError(f"test size must be between 0 and 1, got {test_size}")
    y = np.asarray(y)
    blocks = np.asarray(blocks)
    rng = np.random.default_rng([seed, 7])
    uniq, inverse, counts = np.unique(blocks, return_inverse=True, return_counts=True)
    majority = np.array([np.bincount(y[inverse == b]).argmax() for b in range(len(uniq))])
    test_blocks = np.zeros(len(uniq), dtype=bool)
    for label in np.unique(majority):
        members = rng.permutation(np.flatnonzero(majority == label))
        if len(members) < 2:
            continue
        target = test_size * counts[members].sum()
        taken = np.cumsum(counts[members])
        n_take = int(np.clip(np.searchsorted(taken, target) + 1, 1, len(members) - 1))
        test_blocks[members[:n_take]] = True
    return test_blocks[inverse]


def contiguous_blocks(run, block_rows: int) -> np.ndarray:
    """Block id per row: consecutive runs of ``block_rows`` rows inside each run."""
    run = np.asarray(run)
    out = np.empty(len(run), dtype=np.int64)
    next_id = 0
    for r in np.unique(run):
        rows = np.flatnonzero(run == r)
        out[rows] = next_id + np.arange(len(rows)) // block_rows
        next_id = out[rows].max() + 1
    return out
