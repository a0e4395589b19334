"""JAX's persistent compilation cache, on by default in a user cache folder, so that a second
run (another process, another fit of the same shapes) loads the programs the first compiled
instead of compiling them again.

``JAXSEL_COMPILATION_CACHE=0`` turns it off; ``JAXSEL_COMPILATION_CACHE=DIR`` puts it in DIR;
``caches.using`` decides for a library call (``PPOSelector(cache_dir=...)``). A cache folder
the user gave JAX itself (``JAX_COMPILATION_CACHE_DIR`` or
``jax.config.update("jax_compilation_cache_dir", ...)``) is left as it is. JAX's cache is the
process's: once a folder is set, later compiles in the process use it.
"""

from __future__ import annotations

from pathlib import Path

from jaxsel import caches

ENV = "JAXSEL_COMPILATION_CACHE"
MAX_BYTES = 2 * 1024**3  # JAX evicts the least recently used entries past this size


def enable() -> Path | None:
    """Point JAX's persistent cache at jaxsel's folder unless it is off or already set;
    returns the folder in use (None when off). Call before the first compile."""
    import jax

    current = jax.config.jax_compilation_cache_dir
    if current:
        return Path(current)
    folder = caches.folder("xla", ENV)
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None  # an unwritable home: run without the cache rather than fail
    jax.config.update("jax_compilation_cache_dir", str(folder))
    if jax.config.jax_compilation_cache_max_size < 0:
        jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    return folder
