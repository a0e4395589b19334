"""A training run, as stages: ``inputs`` (the spec checked against the data), ``training``
(the reward and agents, trained in chunks with calibration), ``selection``, ``document``;
``pipeline.train_run`` runs them top-down. ``RunSpec`` (``spec``) defines a run."""

__all__ = ["RunSpec", "train_run"]


def __getattr__(name):  # imported on first use: a command's --help needs neither
    if name == "train_run":
        from jaxsel.run.pipeline import train_run

        return train_run
    if name == "RunSpec":
        from jaxsel.run.spec import RunSpec

        return RunSpec
    raise AttributeError(f"module 'jaxsel.run' has no attribute {name!r}")
