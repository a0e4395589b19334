"""One run over several processes (and hosts) on JAX's distributed runtime.

``start(Cluster)`` joins the processes in two steps. First a jaxsel rendezvous on the
coordinator's port + 1, which refuses what JAX's runtime would answer with an abort after a
long wait: an unreachable coordinator, process ids out of range or repeated, mismatched process
counts, a process that never joins, each a one-line ``JaxselError`` after at most
``timeout`` seconds. Then ``jax.distributed.initialize`` on the coordinator's port, which
makes every process's devices one global mesh.

The rendezvous connections stay open as a watchdog: a process that dies (even by SIGKILL)
closes them, and every other process then prints one line and exits with code 2 at once
instead of waiting in a collective for JAX's heartbeat timeout. A process that finishes says so
first (``finish``), so its exit is not taken for a failure.

The rest is what the run needs of several processes (``collective``): which process this is,
the agents' arrays placed on the global mesh (``to_global``) and brought back whole
(``gather``), and host work spread over the processes with every process getting every result
(``spread_rows``).
"""

from jaxsel.distributed.collective import (
    barrier,
    check_same,
    each_process,
    gather,
    global_devices,
    is_primary,
    multi_process,
    process_count,
    replicated,
    spread_rows,
    to_global,
)
from jaxsel.distributed.rendezvous import (
    COORDINATOR_ENV,
    NUM_PROCESSES_ENV,
    PROCESS_ID_ENV,
    Cluster,
    cluster_from,
    finish,
    start,
)

__all__ = [
    "COORDINATOR_ENV",
    "NUM_PROCESSES_ENV",
    "PROCESS_ID_ENV",
    "Cluster",
    "barrier",
    "check_same",
    "cluster_from",
    "each_process",
    "finish",
    "gather",
    "global_devices",
    "is_primary",
    "multi_process",
    "process_count",
    "replicated",
    "spread_rows",
    "start",
    "to_global",
]
