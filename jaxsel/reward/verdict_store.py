"""The forest judge's verdicts kept between runs, so that a second run on the same rows (another
count penalty, more steps, a rerun, a grid search's next candidate on the same fold) does not
fit again a forest the first already fitted.

A verdict depends only on the judge's rows, its forest (trees, seed, task) and the subset, so a
store file is named by a hash of exactly those inputs and the library versions that fit the
forests; inside, each verdict is keyed by which forest gave it (the judge, its second opinion,
or the screen of its first ``trees`` trees) and the packed subset, and the judge's verdicts
keep their per-row predictions (its standard errors are read off them). ``JAXSEL_VERDICT_CACHE=0``
turns the store off; ``JAXSEL_VERDICT_CACHE=DIR`` puts it in DIR (default
``$XDG_CACHE_HOME/jaxsel/verdicts``).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import tempfile
import threading
import warnings
import zipfile
from pathlib import Path

import numpy as np

from jaxsel import caches
from jaxsel.errors import JaxselWarning

ENV = "JAXSEL_VERDICT_CACHE"
FIRST, SECOND, SCREEN, TEST = 0, 1, 2, 3  # the forest a verdict came from (TEST: the test
# split's, fitted on the whole training split)
MAX_FILES = 256  # store files kept (a few kB each), the least recently written go first


def folder() -> Path | None:
    """The store's folder, or None where it is off (``caches.folder``)."""
    return caches.folder("verdicts", ENV)


def judge_key(arrays, settings: dict) -> str:
    """A hash of the judge's rows (``arrays``, None for an absent weight), its ``settings`` and
    the versions of the libraries that fit and score its forests."""
    import sklearn

    h = hashlib.sha256()
    for a in arrays:
        if a is None:
            h.update(b"none")
            continue
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    versions = {"sklearn": sklearn.__version__, "numpy": np.__version__}
    h.update(repr(sorted({**settings, **versions, "machine": platform.machine()}.items())).encode())
    return h.hexdigest()[:32]


# What a damaged store file (truncated by a full disk or a copy cut short) raises on reading.
_DAMAGED = (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile)
_WARNED: set = set()


def _skipped(path: Path) -> None:
    """One warning per store folder: a damaged file is read as empty and rewritten by the
    next save."""
    if path.parent not in _WARNED and path.exists():
        _WARNED.add(path.parent)
        warnings.warn(
            f"skipped damaged verdict store files in {path.parent} (they are rewritten)",
            JaxselWarning,
            stacklevel=3,
        )


def load(path: Path) -> dict[tuple[int, int, bytes], np.ndarray]:
    """The verdicts in the store file ``path``: {(forest, trees, packed subset): metrics}; an
    absent or unreadable file holds none (the store only saves work, it never decides)."""
    try:
        with open(path, "rb") as fh, np.load(fh) as f:  # closed whatever np.load raises
            kinds, trees, words, metrics = f["kinds"], f["trees"], f["words"], f["metrics"]
    except _DAMAGED:
        _skipped(path)
        return {}
    return {
        (int(k), int(t), w.tobytes()): m
        for k, t, w, m in zip(kinds, trees, words, metrics, strict=True)
    }


def load_predictions(path: Path) -> dict[bytes, np.ndarray]:
    """The judge's per-row predictions in the store file ``path``: {packed subset: (n,)}."""
    try:
        with open(path, "rb") as fh, np.load(fh) as f:
            if "pred_words" not in f.files:
                return {}
            words, preds = f["pred_words"], f["predictions"]
    except _DAMAGED:
        _skipped(path)
        return {}
    return {w.tobytes(): p for w, p in zip(words, preds, strict=True)}


def save(
    path: Path,
    verdicts: dict[tuple[int, int, bytes], np.ndarray],
    predictions: dict[bytes, np.ndarray] | None = None,
) -> None:
    """Write ``verdicts`` (every key's subset packed to the same number of words) and the
    judge's ``predictions`` (by packed subset, all of one length) to ``path`` through a
    temporary file; a store that cannot be written is skipped, not an error."""
    if not verdicts:
        return
    keys = list(verdicts)
    extra = {}
    if predictions:
        subsets = list(predictions)
        extra = {
            "pred_words": np.stack([np.frombuffer(w, np.uint32) for w in subsets]),
            "predictions": np.stack([predictions[w] for w in subsets]),
        }
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(
                f,
                kinds=np.array([k for k, _, _ in keys], np.int8),
                trees=np.array([t for _, t, _ in keys], np.int32),
                words=np.stack([np.frombuffer(w, np.uint32) for _, _, w in keys]),
                metrics=np.stack([verdicts[k] for k in keys]).astype(np.float64),
                **extra,
            )
        os.replace(tmp, path)
    except OSError:  # a full disk or a read-only home must not fail a run
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        return
    _prune(path.parent)


_LOCK = threading.Lock()  # the test split's two forests are fitted on two threads at once


def add(path: Path, key: tuple[int, int, bytes], row) -> None:
    """Add one verdict to the store file ``path`` (read again first, so that two threads adding
    to one file both keep theirs)."""
    with _LOCK:
        verdicts = load(path)
        verdicts[key] = np.asarray(row, np.float64)
        save(path, verdicts, load_predictions(path))


def _prune(folder: Path) -> None:
    """Keep the ``MAX_FILES`` newest store files, and as many kept trial outcomes
    (``search.teacher_trial.keep_trial``)."""
    try:
        for pattern in ("*.npz", "trial-*.json"):
            files = sorted(folder.glob(pattern), key=lambda p: p.stat().st_mtime)
            for old in files[:-MAX_FILES]:
                old.unlink()
    except OSError:
        return
