"""``SelectionConfig``: how a run picks its subset from the trained agents, in one frozen,
validated place. Its fields are the TOML ``[selection]`` keys and the resolved config's
``selection`` section; each is an ``options.option`` with its help, flag and ``PPOSelector``
parameter.
"""

from __future__ import annotations

import dataclasses
import numbers
import warnings

from jaxsel.errors import JaxselError
from jaxsel.groups import COUNT_BY
from jaxsel.options import option
from jaxsel.reward.config import CONSTANT_COLUMNS

SCREENS = ("auto", "shadow", "off")  # ``search.shadow.SCREENS``
POLISH_FITS = 20  # the polish's judge budget in full fits (``PolishConfig.max_fits``)
# A former key of the [selection] table → the present one (read, with a warning, one release).
FORMER_KEYS = {"starts": "selection_starts"}


@dataclasses.dataclass(frozen=True)
class SelectionConfig:
    """The selection stage's settings (``search.select``), the polish's budgets among them."""

    selection_starts: int = option(
        16,
        help="random starts of each agent's greedy rollouts (besides the empty set)",
        flag="--selection-starts",
        estimator="selection_starts",
        least=0,
    )
    verify_top: int = option(
        6,
        help="candidates per agent the judge re-scores (2 per agent in a grid)",
        flag="--verify-top",
        estimator="verify_top",
        least=1,
    )
    polish_fits: int = option(
        POLISH_FITS,
        help="budget, in judge fits (~0.4 s each on the robot data; a 10-tree screen counts "
        "15/105 of one), of the local search that polishes the selected subset; 0: off",
        flag="--polish-fits",
        estimator="polish_fits",
        least=0,
    )
    # 0 keeps a front's judge cost near one run's (``docs/decisions.md``).
    front_polish_fits: int = option(
        0,
        help="judge fits of the polish of each front point but the reward's own penalty's, "
        "which gets the polish budget (0: those points are their agents' verified best, or a "
        "point's subset that scores better under their penalty)",
        flag="--front-polish-fits",
        estimator="front_polish_fits",
        least=0,
    )
    constant_columns: str = option(
        "drop",
        help="a feature column with no variance on the rows it is fitted on (the training "
        "split or the reward's inner split): leave it out with a warning and list it under "
        "mask.json's 'dropped', or refuse the table",
        flag="--constant-columns",
        estimator="constant_columns",
        choices=CONSTANT_COLUMNS,
    )
    k: int | None = option(
        None,
        help="select exactly K features (K groups with groups): the candidates brought to K "
        "and searched by swaps; unset, the size the evidence supports",
        flag="--k",
        estimator="n_features_to_select",
        estimator_spelling="auto",
        least=1,
    )
    keep_features: tuple = option(
        (),
        help="feature columns every subset holds (never offered to the agent; counted in the "
        "subset's size and its count penalty)",
        flag="--keep-features",
        estimator="keep_features",
        estimator_spelling=None,
        metavar="A,B,...",
    )
    stability: int = option(
        0,
        help="repeat the selection on B block bootstrap resamples of the training rows: each "
        "feature's selection frequency and Nogueira's stability index in mask.json, "
        "stability.png (B more runs' time); 0: off",
        flag="--stability",
        estimator="stability",
        metavar="B",
        least=2,
    )
    groups: object = option(
        None,
        help="select feature groups whole: 'prefix', one group per signal of a --signals log "
        "(its '<signal>_' columns), or a JSON file of {name: [columns]} (or a list of column "
        "lists); other columns stay alone. The agent's actions add a group, every search flips "
        "groups, mask.json lists the groups chosen",
        flag="--groups",
        estimator="feature_groups",
        metavar="prefix|FILE.json",
    )
    count_by: str = option(
        "groups",
        help="with groups, what the count penalty counts: each group once, or each of its columns",
        flag="--count-by",
        estimator="count_by",
        choices=COUNT_BY,
    )
    screen: str = option(
        "auto",
        help="leave out, before the search, the columns whose forest importance does not beat "
        "that of shadow columns (each column permuted across rows; 3 forests of 200 trees on "
        "the reward's fit rows): 'auto' on tables of 200 columns or more, 'shadow' always, "
        "'off' never",
        flag="--screen",
        estimator="screen",
        choices=SCREENS,
    )
    size_tolerance: float = option(
        1.0,
        help="the size rule without a set size: the smallest size of the size curve whose fresh "
        "score is within this many paired standard errors of the best size's (capped by "
        "max_loss; 1: the one-standard-error rule, 0: the best size)",
        flag="--size-tolerance",
        estimator="size_tolerance",
    )
    max_loss: float = option(
        0.01,
        help="the size rule's cap, in the metric's own units (macro-F1, R²): the subset kept "
        "scores at most this much below the best size's fresh score, whatever the standard "
        "error (0: the best size)",
        flag="--max-loss",
        estimator="max_loss",
    )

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
        loss = self.max_loss
        if isinstance(loss, bool) or not isinstance(loss, numbers.Real) or not 0 <= loss <= 1:
            raise JaxselError(f"max_loss must be a number in [0, 1], got {loss!r}", "max_loss")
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
            "selection_starts": self.selection_starts,
            "verify_top": self.verify_top,
            "polish_fits": self.polish_fits,
            "constant_columns": self.constant_columns,
            "screen": self.screen,
            "size_tolerance": self.size_tolerance,
            "max_loss": self.max_loss,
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
        kw = dict(section)
        for old, new in FORMER_KEYS.items():
            if old in kw and new not in kw:
                warnings.warn(
                    f"selection key {old} is now {new}; {old} will not be read in a later release",
                    FutureWarning,
                    stacklevel=2,
                )
                kw[new] = kw.pop(old)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kw) - known)
        if unknown:
            raise JaxselError(f"unknown selection key(s): {', '.join(unknown)}")
        if isinstance(kw.get("keep_features"), list):
            kw["keep_features"] = tuple(kw["keep_features"])
        return cls(**kw).validate()
