"""The run's first stage: the spec checked against the data. Columns constant on the rows
they are fitted on are screened out, the kept features become a mask, the feature groups a
partition of the screened columns, and a size asked for is checked against what there is to
choose from; all before anything is written or compiled."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxsel import groups as G
from jaxsel.errors import JaxselError
from jaxsel.reward import compact
from jaxsel.reward.checks import check_task
from jaxsel.reward.rows import screen_columns
from jaxsel.run.spec import RunSpec
from jaxsel.search import shadow


@dataclasses.dataclass(frozen=True)
class RunInputs:
    """The data as the run searches it, and what the spec means on it."""

    spec: RunSpec  # with the reward's task set from the data
    whole: object  # the dataset as given
    dataset: object  # its screened columns
    dropped: list  # the screen's left-out columns (``mask.json``'s ``dropped``)
    forced: np.ndarray  # (d,) bool over the screened columns: the kept features
    groups: G.FeatureGroups | None
    screen: dict | None = None  # the shadow screen's counts and seconds, where it ran


def resolve(dataset, spec: RunSpec) -> RunInputs:
    """``spec`` validated and checked against ``dataset`` (every refusal one line)."""
    spec.validate()
    check_task(dataset.task, spec.reward_config)
    rc = dataclasses.replace(spec.reward_config, task=dataset.task)
    spec = dataclasses.replace(spec, reward_config=rc)
    sel = spec.selection
    screened, dropped = screen_columns(dataset, rc, sel.constant_columns)
    check_kept(sel.keep_features, screened.feature_names, dropped)
    screened, dropped, screen = shadow_screened(screened, dropped, rc, sel)
    forced = forced_mask(screened, sel.keep_features, sel.k)
    groups = feature_groups(dataset, screened, sel, forced)
    check_choices(screened, spec, groups)
    return RunInputs(spec, dataset, screened, dropped, forced, groups, screen)


def shadow_screened(dataset, dropped: list, config, sel):
    """``dataset`` without the columns the shadow screen leaves out (``search.shadow``, where
    ``sel.screen`` asks for it), ``dropped`` with them added, and the screen's summary."""
    if not shadow.applies(sel.screen, dataset.n_features, sel.groups is not None):
        return dataset, dropped, None
    forced = np.isin(dataset.feature_names, list(sel.keep_features))
    verdict = shadow.shadow_screen(dataset, config, forced, least=max(2, (sel.k or 0) + 1))
    names = dataset.feature_names
    out = [
        {"name": n, "screened_out": "importance below the shadows'"}
        for n, keep in zip(names, verdict.kept, strict=True)
        if not keep
    ]
    summary = {
        "kept": int(verdict.kept.sum()),
        "left_out": len(out),
        "forests": shadow.FORESTS,
        "trees": shadow.TREES,
        "seconds": round(verdict.seconds, 3),
    }
    kept = [n for n, keep in zip(names, verdict.kept, strict=True) if keep]
    return dataset.columns(kept), [*dropped, *out], summary


def check_kept(names, feature_names, dropped=None) -> None:
    """Refuse ``keep_features`` names that are repeated, not feature columns, or (given the
    screen's ``dropped``) left out as constant."""
    seen = set()
    for n in names:
        if n in seen:
            raise JaxselError(f"keep_features repeats '{n}'", "keep_features")
        seen.add(n)
        if n in feature_names:
            continue
        flat = [x for x in dropped or () if x["name"] == n]
        if flat:
            raise JaxselError(
                f"keep_features: '{n}' is constant on {flat[0]['constant_on']}, so it cannot "
                "be kept; leave it out",
                "keep_features",
            )
        raise JaxselError(f"keep_features: '{n}' is not a feature column", "keep_features")


def forced_mask(dataset, keep_features, k: int | None = None) -> np.ndarray:
    """(d,) bool of ``keep_features`` in the screened ``dataset``; refused where they leave
    nothing to select, outnumber ``k``, or fill a wide table's start."""
    forced = np.isin(dataset.feature_names, list(keep_features))
    n, d = int(forced.sum()), dataset.n_features
    if n == d:
        raise JaxselError(
            "keep_features names every feature column searched: nothing to select",
            "keep_features",
        )
    if k is not None and k < n:
        raise JaxselError(f"k {k} is fewer than the {n} features keep_features forces", "k")
    cap = compact.block_size(d)  # ``EnvParams.start_cap`` on wide data
    if n and cap and cap <= n:
        raise JaxselError(
            f"keep_features forces {n} features; a start on a table of {d} columns holds at "
            f"most {cap}: force fewer",
            "keep_features",
        )
    return forced


def feature_groups(whole, dataset, selection, forced) -> G.FeatureGroups | None:
    """``selection.groups`` over the screened ``dataset``'s columns, checked against every
    column of ``whole`` (a constant column is left out of its group, not reported missing)
    and against the kept features; None without groups."""
    if selection.groups is None:
        return None
    named = G.load_groups(selection.groups, whole.feature_names, whole.meta.get("signals"))
    G.from_named(named, whole.feature_names)  # refusals name the data's own columns
    groups = G.from_named(G.restrict(named, dataset.feature_names), dataset.feature_names)
    G.check_forced(groups, forced)
    if groups.n_groups < 2:
        raise JaxselError("the feature groups leave fewer than 2 groups to choose from", "groups")
    return groups


def check_choices(dataset, spec: RunSpec, groups=None) -> None:
    """Refuse an ``init_size`` or a ``k`` beyond the columns (or the groups) to choose from."""
    choices, what = (
        (dataset.n_features, "feature columns") if groups is None else (groups.n_groups, "groups")
    )
    size, k = spec.config.init_size, spec.selection.k
    if spec.config.init_mode == "fixed" and not 0 <= size <= choices:
        raise JaxselError(
            f"init_size must lie in 0..{choices} (the {what}), got {size}", "init_size"
        )
    if k is not None and not 1 <= k <= choices:
        raise JaxselError(f"k must lie in 1..{choices} (the {what} searched), got {k}", "k")
