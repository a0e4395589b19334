"""Feature groups: whole sensors or one-hot blocks selected or left out together.

A ``FeatureGroups`` partitions the d feature columns: each named group holds its columns, and
every column no group names is a group of its own. The env's actions add a group
(``EnvParams.groups``), the host searches flip groups (``GroupSpace``), and the count penalty
counts groups or features (``count_weights``).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from jaxsel.errors import JaxselError

COUNT_BY = ("groups", "features")


@dataclasses.dataclass(frozen=True)
class FeatureGroups:
    """A partition of d columns, groups ordered by their first column."""

    names: tuple  # (G,) group names; a lone column's group is named by the column
    members: tuple  # (G,) tuples of column indices, together each column exactly once
    n_features: int

    @property
    def n_groups(self) -> int:
        return len(self.members)

    @property
    def matrix(self) -> np.ndarray:
        """(G, d) bool: group g holds column j."""
        m = np.zeros((self.n_groups, self.n_features), bool)
        for g, cols in enumerate(self.members):
            m[g, list(cols)] = True
        return m

    def padded(self) -> np.ndarray:
        """(G, m) int32 column indices, −1 after a group's last (m: the largest group)."""
        width = max(len(c) for c in self.members)
        out = np.full((self.n_groups, width), -1, np.int32)
        for g, cols in enumerate(self.members):
            out[g, : len(cols)] = cols
        return out

    def expand(self, group_masks) -> np.ndarray:
        """(..., G) bool → (..., d) bool: the columns of the chosen groups."""
        g = np.asarray(group_masks, bool)
        return (g.astype(np.int32) @ self.matrix.astype(np.int32)) > 0

    def project(self, masks) -> np.ndarray:
        """(..., d) bool → (..., G) bool: the groups all of whose columns are chosen."""
        m = np.asarray(masks, bool).astype(np.int32)
        sizes = self.matrix.sum(1)
        return (m @ self.matrix.T.astype(np.int32)) == sizes

    def whole(self, masks) -> np.ndarray:
        """(...,) bool: whether each (..., d) subset is a union of whole groups."""
        return (self.expand(self.project(masks)) == np.asarray(masks, bool)).all(-1)

    def count_weights(self, count_by: str) -> np.ndarray | None:
        """(d,) each column's share of the subset's size in the count penalty: 1/|group| to
        count groups, None (each column 1) to count features."""
        if count_by not in COUNT_BY:
            raise JaxselError(f"count_by must be one of {', '.join(COUNT_BY)}, got {count_by!r}")
        if count_by == "features":
            return None
        w = np.zeros(self.n_features, np.float32)
        for cols in self.members:
            w[list(cols)] = 1.0 / len(cols)
        return w

    def section(self, feature_names, mask, count_by: str) -> dict:
        """mask.json's ``groups``: the groups of two or more columns (by column name), how the
        count penalty counted, and the groups wholly in the (d,) ``mask``."""
        return {
            "count_by": count_by,
            "groups": [
                {"name": n, "features": [feature_names[j] for j in c]}
                for n, c in zip(self.names, self.members, strict=True)
                if len(c) > 1
            ],
            "selected": [n for n, on in zip(self.names, self.project(mask), strict=True) if on],
        }


def from_named(groups: dict, feature_names) -> FeatureGroups:
    """``{name: [column, ...]}`` over ``feature_names``; every other column alone. Refused: a
    column in two groups, a column not in the data, an empty group."""
    index = {n: i for i, n in enumerate(feature_names)}
    owner: dict[int, str] = {}
    for name, cols in groups.items():
        if not isinstance(cols, list | tuple) or not cols:
            raise JaxselError(f"feature group '{name}' must be a non-empty list of column names")
        for c in cols:
            if c not in index:
                raise JaxselError(f"feature group '{name}': '{c}' is not a feature column")
            j = index[c]
            if j in owner:
                where = "twice" if owner[j] == name else f"in '{owner[j]}' and '{name}'"
                raise JaxselError(f"feature groups: '{c}' is {where}; a column has one group")
            owner[j] = name
    named = {name: tuple(sorted(index[c] for c in cols)) for name, cols in groups.items()}
    rest = [(feature_names[j], (j,)) for j in range(len(feature_names)) if j not in owner]
    parts = sorted([*named.items(), *rest], key=lambda p: p[1][0])
    return FeatureGroups(
        names=tuple(str(p[0]) for p in parts),
        members=tuple(p[1] for p in parts),
        n_features=len(feature_names),
    )


def by_prefix(feature_names, signals) -> dict:
    """``{signal: [columns named '<signal>_…']}``: one group per recorded signal, as the
    signal-log path names its columns (``dataset_from_signals``)."""
    if not signals or len(signals) < 2:
        raise JaxselError(
            "groups 'prefix' needs columns named '<signal>_…' from a log of two or more "
            "signals; give the groups as a JSON file instead",
            "groups",
        )
    out = {}
    for s in sorted(signals, key=len, reverse=True):  # 'gyro_a' before 'gyro'
        cols = [n for n in feature_names if n.startswith(f"{s}_") and not _owned(n, out)]
        if cols:
            out[s] = cols
    return {s: out[s] for s in signals if s in out}


def _owned(name, groups: dict) -> bool:
    return any(name in cols for cols in groups.values())


def load_groups(spec, feature_names, signals=None) -> dict:
    """The named groups ``spec`` gives: ``"prefix"``, a JSON file's path (an object of
    ``name: [columns]``, or a list of column lists, named ``group_1``…), or such a mapping or
    list itself."""
    if spec == "prefix":
        return by_prefix(feature_names, signals)
    if isinstance(spec, str | Path):
        path = Path(spec)
        if not path.is_file():
            raise JaxselError(f"groups: '{spec}' is neither 'prefix' nor a JSON file", "groups")
        try:
            spec = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise JaxselError(f"groups: {path} is not valid JSON ({e})", "groups") from None
    if isinstance(spec, list | tuple):
        spec = {f"group_{i + 1}": cols for i, cols in enumerate(spec)}
    if not isinstance(spec, dict) or not spec:
        raise JaxselError(
            "feature groups must be an object of name: [columns] or a list of column lists"
        )
    return {
        str(k): [str(c) for c in v] if isinstance(v, list | tuple) else v for k, v in spec.items()
    }


def restrict(groups: dict, kept_names) -> dict:
    """``groups`` over the columns that remain (constant ones left out); emptied groups go."""
    kept = set(kept_names)
    out = {name: [c for c in cols if c in kept] for name, cols in groups.items()}
    return {name: cols for name, cols in out.items() if cols}


def check_forced(groups: FeatureGroups, forced) -> None:
    """Refuse a forced column (``keep_features``) whose group also holds unforced ones: a
    group is in or out whole."""
    forced = np.asarray(forced, bool)
    for name, cols in zip(groups.names, groups.members, strict=True):
        some = forced[list(cols)]
        if some.any() and not some.all():
            raise JaxselError(
                f"keep_features keeps part of feature group '{name}'; keep all of its "
                "columns or none",
                "keep_features",
            )
