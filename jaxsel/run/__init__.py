"""A training run, as stages: ``inputs`` (the spec checked against the data), ``training``
(the reward and agents, trained in chunks with calibration), ``selection``, ``document``;
``pipeline.train_run`` runs them top-down. ``RunSpec`` (``spec``) defines a run."""

from jaxsel.run.pipeline import train_run
from jaxsel.run.spec import RunSpec

__all__ = ["RunSpec", "train_run"]
