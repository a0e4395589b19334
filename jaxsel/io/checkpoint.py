"""Orbax checkpoints of the training loop: device state plus host-side state, atomic, last few kept.

Each checkpoint holds ``state`` (the stacked PPO runner state and the reward calibration, as a
pytree) and ``host`` (JSON: chunk index, the RF cache, the run identity). Orbax writes into a
temp directory and renames it, so a kill mid-save leaves the previous checkpoint intact. A
checkpoint that fails to restore is skipped in favour of the next older one.

Where the run spans processes, every process saves and restores together (orbax's
multi-process mode, into a folder they share): each writes its own agents' shards of the
global arrays, process 0 the rest, and a restore puts the agents back on the same mesh.
"""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp

from jaxsel import distributed
from jaxsel.errors import JaxselError, StorageError, no_space

logging.getLogger("absl").setLevel(logging.ERROR)

# A checkpoint is refused where the disk has less room than this many times its expected size.
SPACE_MARGIN = 1.5


class Checkpoints:
    """A run's checkpoint folder, made on the first save (a run that saves none leaves none)."""

    def __init__(self, directory, keep: int = 3):
        self.directory = Path(directory).absolute()
        self.keep = max(1, keep)
        self._manager = None

    @property
    def manager(self) -> ocp.CheckpointManager:
        if self._manager is None:
            self._manager = ocp.CheckpointManager(
                self.directory,
                options=ocp.CheckpointManagerOptions(max_to_keep=self.keep, create=True),
            )
        return self._manager

    def save(self, step: int, state, host: dict) -> None:
        """Write checkpoint ``step``; on a full disk, the unfinished one is removed (the last
        finished ones stay, for ``--resume`` once there is space) and a ``StorageError``
        names the folder."""
        state = jax.tree_util.tree_map(_storable, state)
        self._check_space(step, state, host)
        absl_logger = logging.getLogger("absl")
        level = absl_logger.level
        absl_logger.setLevel(logging.CRITICAL)  # orbax's writer threads log each failure
        try:
            self.manager.save(
                step,
                args=ocp.args.Composite(
                    state=ocp.args.StandardSave(state), host=ocp.args.JsonSave(host)
                ),
                force=True,
            )
            self.manager.wait_until_finished()
        except Exception as exc:
            if not no_space(exc):
                raise
            level = logging.CRITICAL  # the writer threads still failing stay quiet
            self._abandon()
            self._remove_unfinished()
            raise self._no_space(step) from None
        finally:
            absl_logger.setLevel(level)

    def _check_space(self, step: int, state, host: dict) -> None:
        """Refuse, before orbax starts writing, a checkpoint the disk has no room for (the
        largest finished one's size, or the state's bytes, with a margin): a writer that runs
        out of space mid-save leaves its threads reporting tracebacks after the error."""
        need = max(
            [_bytes_under(self.directory / str(s)) for s in finished_steps(self.directory)]
            + [sum(getattr(x, "nbytes", 0) for x in jax.tree_util.tree_leaves(state))]
        )
        need = int(need * SPACE_MARGIN) + len(json.dumps(host, default=str)) + (1 << 16)
        where = self.directory
        while not where.exists():
            where = where.parent
        room = shutil.disk_usage(where).free >= need
        if min(distributed.each_process(float(room))) < 1:  # every process refuses together
            raise self._no_space(step)

    def _no_space(self, step: int) -> StorageError:
        kept = [s for s in finished_steps(self.directory) if s != step]
        where = (
            f"checkpoint {max(kept)} is kept: free space and resume the run"
            if kept
            else "no checkpoint was finished: free space and resume (it starts over)"
        )
        return StorageError(
            f"no space left on the device for checkpoint {step} in {self.directory}; " + where
        )

    def _abandon(self) -> None:
        """Close the manager after a failed save, waiting for its writer threads to end."""
        with contextlib.suppress(Exception):
            self._manager.close()
        self._manager = None

    def _remove_unfinished(self) -> None:
        if distributed.is_primary():
            for tmp in self.directory.glob("*.orbax-checkpoint-tmp*"):
                shutil.rmtree(tmp, ignore_errors=True)

    def steps(self) -> list[int]:
        self.manager.reload()
        return sorted(self.manager.all_steps(), reverse=True)

    def restore_latest(self, like):
        """(step, state, host) from the newest checkpoint that restores; skipped ones are
        reported in ``host['skipped']``. Raises JaxselError when none does."""
        like = jax.tree_util.tree_map(_storable, like)
        skipped = []
        absl_logger = logging.getLogger("absl")
        level = absl_logger.level
        absl_logger.setLevel(logging.CRITICAL)  # orbax logs each unreadable file; we report once
        try:
            return self._restore(like, skipped)
        finally:
            absl_logger.setLevel(level)

    def _restore(self, like, skipped):
        for step in self.steps():
            try:
                out = self.manager.restore(
                    step,
                    args=ocp.args.Composite(
                        state=ocp.args.StandardRestore(like), host=ocp.args.JsonRestore()
                    ),
                )
                host = dict(out["host"])
                host["skipped"] = skipped
                self._drop_newer_than(step)
                return step, out["state"], host
            except Exception as exc:  # a corrupt or foreign checkpoint: try the older one
                skipped.append(f"{step}: {exc.__class__.__name__}")
        if skipped:
            raise JaxselError(
                f"no checkpoint in {self.directory} could be restored ({'; '.join(skipped)})"
            )
        raise JaxselError(f"resume: no checkpoint in {self.directory}", "resume")

    def _drop_newer_than(self, step):
        """Remove unreadable checkpoints newer than the one restored, so training can save
        those steps again."""
        if distributed.is_primary():
            for other in self.steps():
                if other > step:
                    shutil.rmtree(self.directory / str(other), ignore_errors=True)
        distributed.barrier("jaxsel-checkpoints-pruned")
        self.manager.reload()

    def close(self):
        if self._manager is not None:
            self._manager.close()


def _bytes_under(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def finished_steps(directory: Path) -> list[int]:
    """The steps of the finished checkpoints in ``directory`` (orbax's step folders), newest
    first; none where it does not exist."""
    if not Path(directory).is_dir():
        return []
    return sorted(
        (int(p.name) for p in Path(directory).iterdir() if p.name.isdigit()), reverse=True
    )


def _storable(x):
    """Numpy, except an array spread over processes, which orbax saves (and restores) shard by
    shard from each."""
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
        return x
    return np.asarray(x)
