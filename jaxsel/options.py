"""``option``: a typed config's field with its help, the ``python -m jaxsel.train`` flag and
the ``PPOSelector`` parameter that set it, and, where the estimator's default differs on
purpose, that default (``run.options`` reads them for the CLI, the estimator and the docs).
A field with neither flag nor parameter is a config-file key only."""

from __future__ import annotations

import dataclasses

SAME = object()  # the estimator's default is the field's


def option(
    default=dataclasses.MISSING,
    *,
    help: str,
    flag: str | None = None,
    estimator: str | None = None,
    estimator_default=SAME,
    estimator_spelling=SAME,
    default_factory=dataclasses.MISSING,
    choices: tuple | None = None,
    metavar: str | None = None,
    least: int | None = None,
    shown_default: str | None = None,
):
    """A config field: ``help`` (the flag's, the docs'), ``flag`` and ``estimator`` (None:
    there is none), ``estimator_default`` (the value ``PPOSelector`` uses where it differs on
    purpose, a parameter's default or, without one, the value it sets; the docs' table lists
    them), ``estimator_spelling`` (the estimator's spelling of the same default: "auto" for
    None), ``choices``, ``metavar``, ``least`` (an integer's least value) and
    ``shown_default`` (how help shows a default that is not a number or a word)."""
    if estimator_default is not SAME and estimator_spelling is not SAME:
        raise TypeError("estimator_default and estimator_spelling exclude each other")
    meta = {
        "help": help,
        "flag": flag,
        "estimator": estimator,
        "estimator_default": estimator_default,
        "estimator_spelling": estimator_spelling,
        "choices": choices,
        "metavar": metavar,
        "least": least,
        "shown_default": shown_default,
    }
    return dataclasses.field(default=default, default_factory=default_factory, metadata=meta)


def shown(value) -> str:
    """A default as the help and the docs print it."""
    if isinstance(value, tuple):
        return ",".join(map(str, value)) if value else "none"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)
