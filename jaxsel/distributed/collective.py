"""What a run needs of several processes once they are joined: which process this is, the
agents' arrays placed on the global mesh (``to_global``) and brought back whole (``gather``),
host work spread over the processes with every process getting every result
(``spread_rows``), and the checks that every process decided the same."""

from __future__ import annotations

import jax
import numpy as np

from jaxsel.errors import JaxselError


def process_count() -> int:
    return jax.process_count()


def multi_process() -> bool:
    return jax.process_count() > 1


def is_primary() -> bool:
    """Process 0: the one that writes the run's files."""
    return jax.process_index() == 0


def global_devices(count: int | None) -> list:
    """``count`` devices of the global mesh, the same number from every process (all of them
    where ``count`` is None)."""
    available = jax.devices()
    n_proc = jax.process_count()
    count = len(available) if count is None else count
    if count > len(available):
        raise JaxselError(
            f"devices {count}: only {len(available)} device(s) in the global mesh of "
            f"{n_proc} process(es) (on CPU, more per process: "
            "XLA_FLAGS=--xla_force_host_platform_device_count=N)",
            "devices",
        )
    if count % n_proc:
        raise JaxselError(
            f"devices {count} does not split evenly over {n_proc} processes: give a multiple "
            f"of {n_proc}",
            "devices",
        )
    per = count // n_proc
    by_process: dict[int, list] = {}
    for d in available:
        by_process.setdefault(d.process_index, []).append(d)
    return [d for p in sorted(by_process) for d in by_process[p][:per]]


def to_global(tree, sharding):
    """Host values (the same on every process) placed on ``sharding``; one process:
    ``jax.device_put``."""
    if not multi_process():
        return jax.device_put(tree, sharding)

    def place(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

    return jax.tree_util.tree_map(place, tree)


def gather(tree):
    """Numpy copies of ``tree``'s arrays, whole on every process (a collective where the run
    spans processes: every process must call it at the same point)."""
    if not multi_process():
        return jax.tree_util.tree_map(np.asarray, tree)
    from jax.experimental import multihost_utils

    def whole(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(x)

    return jax.tree_util.tree_map(whole, tree)


def replicated(tree):
    """``tree``'s arrays as numpy, so that a program over the global mesh takes them as the
    same value on every process; one process: unchanged."""
    if not multi_process():
        return tree
    return jax.tree_util.tree_map(
        lambda x: np.asarray(x) if isinstance(x, jax.Array | np.ndarray) else x, tree
    )


def spread_rows(items: list, owners: list[int], compute, width: int) -> np.ndarray:
    """(len(items), width) rows, row i computed as ``compute(items[i])`` by process
    ``owners[i]`` alone and then known to every process (a collective: every process calls it
    with the same ``items`` and ``owners``). One process computes them all."""
    out = np.zeros((len(items), width))
    if not multi_process():
        for i, item in enumerate(items):
            out[i] = compute(item)
        return out

    me = jax.process_index()
    for i, item in enumerate(items):
        if owners[i] == me:
            out[i] = compute(item)
    every = _allgather_exact(out)  # (P, n, width)
    return every[np.asarray(owners, int), np.arange(len(items))]


def _allgather_exact(x: np.ndarray) -> np.ndarray:
    """(P, *x.shape) float64 from every process, bit for bit: sent as uint32 words, since JAX
    without x64 would carry float64 as float32."""
    from jax.experimental import multihost_utils

    words = np.ascontiguousarray(x, np.float64).view(np.uint32)  # last axis doubled
    every = np.asarray(multihost_utils.process_allgather(words))
    return np.ascontiguousarray(every, np.uint32).view(np.float64)


def barrier(name: str) -> None:
    """Every process waits here for the others; one process: nothing."""
    if multi_process():
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)


def check_same(value, what: str) -> None:
    """Refuse, on every process, a ``value`` that is not the same on all of them (a collective):
    decisions each process makes on the gathered verdicts must agree, which holds where every
    host runs the same software on the same kind of CPU."""
    if not multi_process():
        return

    every = _allgather_exact(np.asarray(value, np.float64).reshape(1, -1))
    if not (every == every[:1]).all():
        raise JaxselError(
            f"the processes disagree on {what}: run every process with the same jaxsel, jax and "
            "data, on hosts of the same kind"
        )


def each_process(value: float) -> list[float]:
    """Every process's ``value``, in process order (a collective); one process: [value]."""
    if not multi_process():
        return [float(value)]

    return [float(x) for x in _allgather_exact(np.asarray([value], np.float64)).ravel()]
