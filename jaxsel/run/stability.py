"""``mask.json``'s ``stability`` section: the selection repeated on block bootstrap resamples
of the training rows (``jaxsel.stability``), each feature's frequency and Nogueira's index."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxsel.errors import JaxselError
from jaxsel.progress import progress_bar
from jaxsel.run.selection import select_subset
from jaxsel.stability import nogueira, resample_blocks


def stability_section(dataset, spec, progress: bool = False) -> dict:
    """The selection of ``spec`` repeated on ``spec.selection.stability`` block bootstrap
    resamples of ``dataset`` (seeds 0…B−1 of the resampling; the agents' seeds unchanged)."""
    resamples = spec.selection.stability
    if resamples < 2:
        raise JaxselError(f"stability needs at least 2 resamples, got {resamples}", "stability")
    names = list(dataset.feature_names)
    inner = dataclasses.replace(spec, selection=dataclasses.replace(spec.selection, stability=0))
    selected = []
    with progress_bar(resamples, 0, progress, desc="stability", unit="resample") as bar:
        for b in range(resamples):
            selected.append(select_subset(resample_blocks(dataset, b), inner))
            bar.update(1)
    masks = np.array([[n in set(s) for n in names] for s in selected], bool)
    est = nogueira(masks)
    return {
        "resamples": resamples,
        "frequency": dict(zip(names, masks.mean(0).round(6).tolist(), strict=True)),
        "sizes": masks.sum(1).tolist(),
        "index": est["index"],
        "index_ci95": est["ci"],
        "selected": selected,
    }
