"""mask.json: the selected subset for downstream consumers, validated by the schema in io/schemas."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import jsonschema
import numpy as np

from jaxsel.errors import JaxselError
from jaxsel.io.atomic import write_json
from jaxsel.reward.metrics import metric_names

SCHEMA_VERSION = 2  # 2 adds the optional ``front``
READS_VERSIONS = (1, 2)


def schema() -> dict:
    return json.loads(resources.files("jaxsel").joinpath("io/schemas/mask.schema.json").read_text())


def _finite_or_none(x):
    x = float(x)
    return x if np.isfinite(x) else None


def mask_document(
    feature_names,
    mask,
    feature_scores,
    metrics: dict,
    reward: dict,
    config: dict,
    dataset: dict,
    provenance: dict,
    agents: list | None = None,
    dropped: list | None = None,
    front: list | None = None,
    stability: dict | None = None,
    groups: dict | None = None,
    size_curve: list | None = None,
) -> dict:
    """Assemble (and validate) the mask JSON document."""
    mask = [bool(b) for b in np.asarray(mask, dtype=bool)]
    names = [str(n) for n in feature_names]
    if len(mask) != len(names):
        raise JaxselError(f"mask has {len(mask)} entries for {len(names)} feature names")
    doc = {
        "schema_version": SCHEMA_VERSION,
        "feature_names": names,
        "mask": mask,
        "selected": [n for n, m in zip(names, mask, strict=True) if m],
        "selected_indices": [i for i, m in enumerate(mask) if m],
        "feature_scores": {
            n: _finite_or_none(s) for n, s in zip(names, feature_scores, strict=True)
        },
        "metrics": metrics,
        "reward": reward,
        "config": config,
        "dataset": dataset,
        "provenance": provenance,
    }
    if agents is not None:
        doc["agents"] = agents
    if dropped:
        doc["dropped"] = dropped
    if front:
        doc["front"] = front
    if stability:
        doc["stability"] = stability
    if groups:
        doc["groups"] = groups
    if size_curve:
        doc["size_curve"] = size_curve
    validate_document(doc, "mask document")
    return doc


def widen_document(doc: dict, names, dropped: list, fingerprint: dict | None = None) -> dict:
    """A document made on the screened columns (``jaxsel.reward.rows.screen_columns``), over
    all the dataset's columns ``names``: a left-out column is unselected, unscored and listed
    under ``dropped``; ``fingerprint``, the whole dataset's, replaces the screened one's."""
    if not dropped:
        return doc
    chosen = set(doc["selected"])
    mask = [n in chosen for n in names]
    scores = [doc["feature_scores"].get(n) for n in names]
    return mask_document(
        names,
        mask,
        [np.nan if v is None else v for v in scores],
        **{k: doc[k] for k in ("metrics", "reward", "config", "provenance")},
        dataset=fingerprint or doc["dataset"],
        agents=doc.get("agents"),
        dropped=dropped,
        front=doc.get("front"),
        stability=doc.get("stability"),
        groups=doc.get("groups"),
        size_curve=doc.get("size_curve"),
    )


def validate_document(doc, where) -> dict:
    try:
        jsonschema.validate(doc, schema())
    except jsonschema.ValidationError as exc:
        path = "/".join(str(p) for p in exc.absolute_path) or "(top level)"
        raise JaxselError(f"{where} is not a valid jaxsel mask: at {path}: {exc.message}") from None
    if not isinstance(doc, dict):
        raise JaxselError(f"{where} is not a JSON object")
    n = len(doc["feature_names"])
    if len(doc["mask"]) != n:
        raise JaxselError(f"{where}: mask has {len(doc['mask'])} entries for {n} feature names")
    chosen = [nm for nm, m in zip(doc["feature_names"], doc["mask"], strict=True) if m]
    if chosen != doc["selected"]:
        raise JaxselError(f"{where}: 'selected' does not match 'mask'")
    return doc


def save_mask(path, doc: dict) -> None:
    validate_document(doc, "mask document")
    write_json(path, doc)


def load_mask(path) -> dict:
    """Read and validate a mask JSON; a one-line JaxselError for anything wrong with it."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise JaxselError(f"mask file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise JaxselError(f"cannot read mask file {path}: {exc.__class__.__name__}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise JaxselError(
            f"mask file {path} is not valid JSON (line {exc.lineno}: {exc.msg})"
        ) from None
    if isinstance(doc, dict) and doc.get("schema_version") not in READS_VERSIONS:
        raise JaxselError(
            f"mask file {path} has schema_version {doc.get('schema_version')!r}; this jaxsel "
            f"reads versions {', '.join(map(str, READS_VERSIONS))}"
        )
    return validate_document(doc, f"mask file {path}")


def at_front_point(doc: dict, k: int, where: str = "mask") -> dict:
    """``doc`` with its selection replaced by its front's point of ``k`` features (one-line
    errors for a mask without a front, or a front without that size)."""
    front = doc.get("front")
    if not front:
        raise JaxselError(f"k: {where} has no front (it was not trained with a front)", "k")
    points = [p for p in front if p["k"] == k]
    if not points:
        sizes = ", ".join(str(p["k"]) for p in front)
        raise JaxselError(f"k: {where}'s front has no point with k = {k} (its sizes: {sizes})", "k")
    chosen = set(points[0]["selected"])
    mask = [n in chosen for n in doc["feature_names"]]
    return doc | {
        "mask": mask,
        "selected": [n for n, m in zip(doc["feature_names"], mask, strict=True) if m],
        "selected_indices": [i for i, m in enumerate(mask) if m],
    }


def named_metrics(vals, task: str = "classification") -> dict:
    """The task's metrics (``metric_names`` order: the four classifier metrics, or R² and
    the MAE skill) as a name → value dict."""
    return {k: float(v) for k, v in zip(metric_names(task), np.asarray(vals), strict=True)}


def reward_parts(r) -> dict:
    """A reward's total and its three parts, for the document's ``reward`` section."""
    return {
        "total": float(r["reward"]),
        "classification": float(r["classification"]),
        "n_features": float(r["n_features"]),
        "correlation": float(r["correlation"]),
    }


def jsonable(obj):
    """``obj`` as plain JSON types (arrays as lists, anything else as its string)."""
    return json.loads(
        json.dumps(obj, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    )


def provenance(seeds, wall_s: float, **extra) -> dict:
    """``mask.json``'s provenance, for every writer (a PPO run, a classic selector): the
    versions, the seeds, when, how long and on which JAX platform; ``extra`` appended."""
    import datetime as dt
    import sys

    import jax

    from jaxsel import __version__

    seeds = [int(s) for s in seeds]
    return {
        "jaxsel_version": __version__,
        "jax_version": jax.__version__,
        "seed": seeds[0],
        "seeds": seeds,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "wall_clock_s": round(float(wall_s), 3),
        "python": sys.version.split()[0],
        "platform": jax.default_backend(),
    } | extra
