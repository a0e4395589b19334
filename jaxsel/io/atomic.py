"""Atomic file writes: write to a temp file beside the target, then rename."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path

from jaxsel.errors import JaxselError


@contextlib.contextmanager
def atomic_path(path, suffix=""):
    """Yield a temp path next to ``path``; rename it over ``path`` only if the block succeeds."""
    path = Path(path)
    check_writable(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix + ".tmp", dir=path.parent)
    except OSError as exc:
        raise JaxselError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a plain open would not
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def check_writable(path, param: str | None = None) -> None:
    """A one-line error, before any work, if ``path`` cannot be written as a file: it is a
    folder, or its nearest existing ancestor is a file or lets nothing be created in it (not
    writable, a read-only mount: a file is made there and removed to find out). ``param``:
    the parameter that named ``path``, for the message."""
    path = Path(path)
    lead = f"{param} {path}: cannot write it" if param else f"cannot write {path}"
    if path.is_dir():
        raise JaxselError(f"{lead}: it is a folder", param)
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise JaxselError(f"{lead}: {parent} is not a folder", param)
    try:
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        reason = (exc.strerror or type(exc).__name__).lower()
        raise JaxselError(f"{lead}: {parent}: {reason}", param) from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path, text):
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json(path, obj):
    write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")
