"""Files out: atomic writes, ``mask.json`` (export and schema), orbax checkpoints."""
