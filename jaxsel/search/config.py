"""``SelectionConfig``: how a run picks its subset from the trained agents, in one frozen,
validated place. Its fields are the TOML ``[selection]`` keys and the resolved config's
``selection`` section; each field's metadata names the ``PPOSelector`` parameter and the
``python -m jaxsel.train`` flag that set it (``tests/test_config_homes.py`` holds them to it).
"""

from __future__ import annotations

import dataclasses
import numbers

from jaxsel.errors import JaxselError
from jaxsel.groups import COUNT_BY
from jaxsel.reward.config import CONSTANT_COLUMNS

SCREENS = ("auto", "shadow", "off")  # ``search.shadow.SCREENS``
POLISH_FITS = 20  # the polish's judge budget in full fits (``PolishConfig.max_fits``)


def _field(default, *, estimator: str | None, flag: str | None, least=None, **kw):
    """A field with its ``PPOSelector`` parameter and CLI flag (None: there is none) and, for
    an integer, its least value."""
    meta = {"estimator": estimator, "flag": flag, "least": least}
    return dataclasses.field(default=default, metadata=meta, **kw)


@dataclasses.dataclass(frozen=True)
class SelectionConfig:
    """The selection stage's settings (``search.select``), the polish's budgets among them."""

    # Random starts for the policy's greedy rollouts (plus the empty set).
    starts: int = _field(16, estimator="selection_starts", flag=None, least=0)
    # Candidates per agent re-scored by the judge (2 per agent in a grid).
    verify_top: int = _field(6, estimator="verify_top", flag=None, least=1)
    # Judge fits of the local search that polishes the winner (``PolishConfig.max_fits``).
    polish_fits: int = _field(POLISH_FITS, estimator="polish_fits", flag="--polish-fits", least=0)
    # A front's other points' polish (the reward's own λ's gets ``polish_fits``): 0 keeps the
    # front's judge cost near one run's (``docs/decisions.md``).
    front_polish_fits: int = _field(
        0, estimator="front_polish_fits", flag="--front-polish-fits", least=0
    )
    # A column flat on the rows it is fitted on: drop it (with a warning) or refuse the table.
    constant_columns: str = _field("drop", estimator="constant_columns", flag="--constant-columns")
    # Select exactly k features (k groups with groups); None: as many as pay.
    k: int | None = _field(None, estimator="n_features_to_select", flag="--k", least=1)
    # Column names every subset holds, counted in its size.
    keep_features: tuple = _field((), estimator="keep_features", flag="--keep-features")
    # The selection repeated on this many block bootstrap resamples; 0: off.
    stability: int = _field(0, estimator="stability", flag="--stability", least=2)
    # Feature groups selected whole: "prefix" (one per signal of a signal log) or
    # {name: [column, ...]}; None: every column alone (``jaxsel.groups``).
    groups: object = _field(None, estimator="feature_groups", flag="--groups")
    # What the count penalty counts where there are groups.
    count_by: str = _field("groups", estimator="count_by", flag="--count-by")
    # Leave out the columns whose forest importance does not beat shadow columns'
    # (``search.shadow``) before the search: "auto" on tables of 200 columns or more.
    screen: str = _field("auto", estimator="screen", flag="--screen")
    # The size rule's tolerance in paired standard errors: the smallest judged subset within
    # this many of the best judged one (1: the one-standard-error rule; 0: the best itself).
    size_tolerance: float = _field(1.0, estimator="size_tolerance", flag="--size-tolerance")

    def validate(self) -> SelectionConfig:
        """Itself, or a ``JaxselError`` naming the field (``param``) that is wrong."""
        for f in dataclasses.fields(self):
            least, v = f.metadata["least"], getattr(self, f.name)
            if least is None or (v is None and f.name == "k") or (v == 0 and f.name == "stability"):
                continue
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < least:
                what = (
                    f"0 (off) or an integer ≥ {least}"
                    if f.name == "stability"
                    else (f"an integer ≥ {least}")
                )
                raise JaxselError(f"{f.name} must be {what}, got {v!r}", f.name)
        for name, choices in (
            ("constant_columns", CONSTANT_COLUMNS),
            ("count_by", COUNT_BY),
            ("screen", SCREENS),
        ):
            if getattr(self, name) not in choices:
                raise JaxselError(
                    f"{name} must be one of {', '.join(choices)}, got {getattr(self, name)!r}",
                    name,
                )
        tol = self.size_tolerance
        if isinstance(tol, bool) or not isinstance(tol, numbers.Real) or not 0 <= tol < 100:
            raise JaxselError(
                f"size_tolerance must be a number in [0, 100), got {tol!r}", "size_tolerance"
            )
        keep = self.keep_features
        if not isinstance(keep, tuple | list) or not all(isinstance(n, str) for n in keep):
            raise JaxselError(
                f"keep_features must be a list of column names, got {keep!r}", "keep_features"
            )
        return self

    def section(self, front: bool = False) -> dict:
        """The resolved config's ``selection`` section: the fields always recorded, and the
        others where they are set (``front_polish_fits`` with a front)."""
        out = {
            "starts": self.starts,
            "verify_top": self.verify_top,
            "polish_fits": self.polish_fits,
            "constant_columns": self.constant_columns,
            "screen": self.screen,
            "size_tolerance": self.size_tolerance,
        }
        if self.k is not None:
            out["k"] = self.k
        if self.keep_features:
            out["keep_features"] = list(self.keep_features)
        if self.stability:
            out["stability"] = self.stability
        if self.groups:
            out |= {"groups": self.groups, "count_by": self.count_by}
        if front:
            out["front_polish_fits"] = self.front_polish_fits
        return out

    @classmethod
    def from_section(cls, section: dict) -> SelectionConfig:
        """From a TOML ``[selection]`` table (or a resolved config's); unknown keys refused."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(section) - known)
        if unknown:
            raise JaxselError(f"unknown selection key(s): {', '.join(unknown)}")
        kw = dict(section)
        if isinstance(kw.get("keep_features"), list):
            kw["keep_features"] = tuple(kw["keep_features"])
        return cls(**kw).validate()


def estimator_names() -> dict:
    """Field → the ``PPOSelector`` parameter that sets it."""
    return {f.name: f.metadata["estimator"] for f in dataclasses.fields(SelectionConfig)}


def flag_names() -> dict:
    """Field → the ``python -m jaxsel.train`` flag that sets it (fields with one)."""
    return {
        f.name: f.metadata["flag"]
        for f in dataclasses.fields(SelectionConfig)
        if f.metadata["flag"] is not None
    }
