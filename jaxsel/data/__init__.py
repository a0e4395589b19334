"""Data in: the simulated robot, raw signal logs and feature tables, as a ``Dataset`` with a
leak-free split."""

from jaxsel.data.dataset import (
    SPLITS,
    Dataset,
    block_split,
    contiguous_blocks,
    from_arrays,
    resolve_split,
    split_units,
    validate,
)
from jaxsel.data.readers import load_signals, load_table, read_columns
from jaxsel.data.robot import parse_loads, robot_dataset
from jaxsel.data.signals import (
    SignalLog,
    dataset_from_signals,
    make_label_windows,
    salt_and_pepper,
    signal_log_from_simulation,
)

__all__ = [
    "Dataset",
    "SignalLog",
    "SPLITS",
    "block_split",
    "resolve_split",
    "split_units",
    "contiguous_blocks",
    "dataset_from_signals",
    "from_arrays",
    "load_signals",
    "load_table",
    "make_label_windows",
    "parse_loads",
    "read_columns",
    "robot_dataset",
    "salt_and_pepper",
    "signal_log_from_simulation",
    "validate",
]
