"""Where a run keeps what it may reuse later: the compiled programs (``compile_cache``) and the
judge's verdicts (``reward.verdict_store``).

The CLI keeps both in the user's cache folder unless the environment says otherwise
(``JAXSEL_COMPILATION_CACHE``, ``JAXSEL_VERDICT_CACHE``); ``PPOSelector`` writes nothing unless
given a folder (``cache_dir``), as scikit-learn's estimators write only where told
(``memory=``). ``using(place)`` sets the choice for the code it wraps, in this thread and in
the threads a run starts with ``copy_context``.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
from pathlib import Path

DEFAULT = "default"  # the user's cache folder, as the environment variables say
_PLACE: contextvars.ContextVar = contextvars.ContextVar("jaxsel_cache_place", default=DEFAULT)


@contextlib.contextmanager
def using(place):
    """Caches for the wrapped code: ``DEFAULT``, None (none) or a folder (``place/xla``,
    ``place/verdicts``)."""
    token = _PLACE.set(place if place in (None, DEFAULT) else Path(place).expanduser())
    try:
        yield
    finally:
        _PLACE.reset(token)


def folder(kind: str, env: str) -> Path | None:
    """The folder of the ``kind`` cache (``"xla"``, ``"verdicts"``), None where it is off: a
    folder given to ``using``, else the environment variable ``env`` ("0" off, a folder), else
    ``$XDG_CACHE_HOME/jaxsel/<kind>`` (``~/.cache/jaxsel/<kind>``)."""
    place = _PLACE.get()
    if place is None:
        return None
    if place != DEFAULT:
        return place / kind
    choice = os.environ.get(env, "").strip()
    if choice.lower() in ("0", "off", "false", "no"):
        return None
    if choice:
        return Path(choice).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jaxsel" / kind
