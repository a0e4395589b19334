"""A run's output folder: refused when it holds something else, cleared of this run's own
files on a fresh start, ``run.json`` (the run's identity and config) written first, and
``metrics.jsonl`` appended one line per chunk and read back on ``--resume``."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

from jaxsel import distributed
from jaxsel.errors import JaxselError, JaxselWarning
from jaxsel.io.atomic import check_writable, write_json, write_text
from jaxsel.io.checkpoint import finished_steps

OWN_FILES = {"mask.json", "metrics.jsonl", "run.json", "checkpoints", "diagnostics"}


def prepare_out(out: Path, identity: str, resume: bool, clear: bool = True) -> bool:
    """Refuse a folder that holds something else; on a fresh start (and with ``clear``) clear
    this run's own files. Whether the run resumes: a resume of this run where it wrote no
    checkpoint (it trained too briefly to need one) starts over, and says so."""
    if out.exists() and not out.is_dir():
        raise JaxselError(f"out {out} exists and is not a folder", "out")
    check_writable(out / "run.json", "out")
    entries = {p.name for p in out.iterdir()} if out.exists() else set()
    marker = out / "run.json"
    if entries and not marker.exists():
        raise JaxselError(
            f"out {out} is not empty and holds no jaxsel run; choose another folder", "out"
        )
    if marker.exists():
        try:
            other = json.loads(marker.read_text()).get("identity")
        except (json.JSONDecodeError, AttributeError):
            raise JaxselError(
                f"out {out}: run.json is corrupt; choose another folder", "out"
            ) from None
        if other != identity:
            raise JaxselError(
                f"out {out} holds another run (different config or dataset, id {other}); "
                "choose another folder",
                "out",
            )
    if resume and finished_steps(out / "checkpoints"):
        return True
    if resume and not marker.exists():
        raise JaxselError(f"resume: no checkpoint in {out / 'checkpoints'}", "resume")
    if resume and clear:
        warnings.warn(
            f"resume: {out} holds this run but no finished checkpoint (a run writes them once "
            "it has trained for a while): it starts over",
            JaxselWarning,
            stacklevel=2,
        )
    if not clear:
        return False
    for name in entries:
        p = out / name
        if name in OWN_FILES or name.endswith(".png"):
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    return False


def open_out(out: Path, identity: str, run_doc: dict, resume: bool) -> bool:
    """Check the output folder (every process), then clear it and write ``run.json``
    (``run_doc``, process 0); every process waits for that before going on. Whether the run
    resumes (``prepare_out``)."""
    asked = resume
    resume = prepare_out(out, identity, asked, clear=False)
    distributed.barrier("jaxsel-out-checked")
    if distributed.is_primary():
        prepare_out(out, identity, asked)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "run.json", run_doc)
    distributed.barrier("jaxsel-out-written")
    return resume


def append_metrics(out: Path | None, line: dict) -> None:
    """One chunk's line at the end of ``metrics.jsonl`` (process 0; none without a folder)."""
    if out is not None and distributed.is_primary():
        with open(out / "metrics.jsonl", "a") as f:
            f.write(json.dumps(line) + "\n")


def read_metrics(path: Path, upto: int, rewrite: bool = True) -> list:
    """Lines of a metrics.jsonl for chunks before ``upto``; a torn last line is dropped. With
    ``rewrite``, the file is rewritten with exactly those lines, so appends continue cleanly."""
    lines = []
    if path.exists():
        for raw in path.read_text().splitlines():
            try:
                line = json.loads(raw)
            except json.JSONDecodeError:
                continue
            if line.get("chunk", upto) < upto:
                lines.append(line)
    if rewrite:
        write_text(path, "".join(json.dumps(x) + "\n" for x in lines))
    return lines
