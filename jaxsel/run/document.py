"""The run's last stage: ``mask.json``'s document of a selection, its agents, front,
stability and groups, with the provenance every writer shares (``io.export.provenance``)."""

from __future__ import annotations

import numpy as np

from jaxsel.io.export import jsonable, mask_document, provenance, reward_parts
from jaxsel.reward.metrics import headline
from jaxsel.search.heldout import names_of


def agents_section(run, sel) -> list[dict]:
    """Each agent's seed, grid row, best verified subset and final episode return."""
    head = headline(run.reward.task)
    last = run.lines[-1]["episode_return_per_agent"] if run.lines else None
    return [
        {
            "agent": a["agent"],
            "seed": int(run.seeds[a["agent"]]),
            "hyperparams": run.grid_rows[a["agent"]],
            "rf_reward": a["rf_reward"],
            f"rf_{head}": a[f"rf_{head}"],
            "selected": names_of(run.inputs.dataset, a["mask"]),
            "final_episode_return": last[a["agent"]] if last else None,
        }
        for a in sel.agents
    ]


def run_document(run, sel, metrics: dict, identity: str, wall_s: float, **sections) -> dict:
    """The mask document of the ``Training`` ``run``'s selection ``sel`` on the screened
    columns; ``sections``: ``fingerprint``, and the optional ``front``, ``stability`` and
    ``rf_seconds`` (each process's judge seconds)."""
    spec, dataset = run.spec, run.inputs.dataset
    rf_seconds = sections.get("rf_seconds") or [run.reward.judge.seconds]
    polish_s = sum(p.polish["seconds"] for p in sel.front) if sel.front else sel.polish["seconds"]
    many = (
        {"processes": len(rf_seconds), "rf_seconds_per_process": [round(x, 3) for x in rf_seconds]}
        if len(rf_seconds) > 1
        else {}
    )
    weights = spec.resolved()["reward"] | {
        "metric_weights": [float(x) for x in np.asarray(run.reward.weights.metric_weights)]
    }
    groups = run.inputs.groups
    return mask_document(
        dataset.feature_names,
        sel.mask,
        sel.feature_scores,
        metrics=metrics,
        reward={
            "rf": reward_parts(sel.rf),
            "proxy": reward_parts(sel.proxy),
            "weights": weights,
            "verdict": run.reward.judge.kind,
            "polish": _polish_section(dataset, sel),
        },
        config=spec.resolved() | {"run_id": identity, "dataset_meta": jsonable(dataset.meta)},
        dataset=sections["fingerprint"],
        provenance=provenance(
            spec.seeds,
            wall_s,
            rf_seconds=round(rf_seconds[0], 3),
            polish_seconds=round(polish_s, 3),
            **many,
            **({"shadow_screen": run.inputs.screen} if run.inputs.screen else {}),
            **({"teacher": run.teacher} if run.teacher else {}),
        ),
        agents=agents_section(run, sel),
        front=sections.get("front"),
        stability=sections.get("stability"),
        groups=None
        if groups is None
        else groups.section(dataset.feature_names, sel.mask, spec.selection.count_by),
        size_curve=size_curve_section(dataset, sel.size_curve),
    )


def _polish_section(dataset, sel) -> dict:
    """``reward.polish``: the polish's log, its start's names, and the size rule's report with
    the columns that failed the noise null by name."""
    out = {k: v for k, v in sel.polish.items() if k != "seconds"}
    rule = out.get("size_rule")
    if rule and "failed_null" in rule:
        names = dataset.feature_names
        out["size_rule"] = rule | {"failed_null": [names[i] for i in rule["failed_null"]]}
    return out | {"selected_before": names_of(dataset, sel.start)}


def size_curve_section(dataset, curve: list) -> list[dict]:
    """``mask.json``'s ``size_curve``: per size the columns and the scores (``search.size_curve``)."""
    return [
        {
            "k": p["k"],
            "selected": names_of(dataset, p["mask"]),
            "searched": round(p["searched"], 6),
            "fresh": round(p["fresh"], 6),
            "standard_error": round(p["standard_error"], 6),
            "best": bool(p["best"]),
            "chosen": bool(p["chosen"]),
        }
        for p in curve
    ]
