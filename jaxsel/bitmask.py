"""Feature subsets as packed uint32 bitmasks (bit i of word i // 32 is feature i)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

BITS = 32


def n_words(d: int) -> int:
    return (d + BITS - 1) // BITS


def pack(mask) -> jnp.ndarray:
    """(..., d) bool → (..., n_words(d)) uint32."""
    mask = jnp.asarray(mask, dtype=bool)
    d = mask.shape[-1]
    pad = n_words(d) * BITS - d
    padded = jnp.pad(mask, [(0, 0)] * (mask.ndim - 1) + [(0, pad)])
    bits = padded.reshape(*mask.shape[:-1], n_words(d), BITS).astype(jnp.uint32)
    return (bits << jnp.arange(BITS, dtype=jnp.uint32)).sum(axis=-1, dtype=jnp.uint32)


def unpack(words, d: int) -> jnp.ndarray:
    """(..., W) uint32 → (..., d) bool."""
    words = jnp.asarray(words, dtype=jnp.uint32)
    bits = (words[..., :, None] >> jnp.arange(BITS, dtype=jnp.uint32)) & jnp.uint32(1)
    return bits.reshape(*words.shape[:-1], words.shape[-1] * BITS)[..., :d].astype(bool)


def pack_np(mask) -> np.ndarray:
    """NumPy twin of ``pack`` for host-side code (caches, JSON)."""
    mask = np.asarray(mask, dtype=bool)
    d = mask.shape[-1]
    pad = n_words(d) * BITS - d
    padded = np.pad(mask, [(0, 0)] * (mask.ndim - 1) + [(0, pad)])
    bits = padded.reshape(*mask.shape[:-1], n_words(d), BITS).astype(np.uint64)
    return (bits << np.arange(BITS, dtype=np.uint64)).sum(axis=-1).astype(np.uint32)


def unpack_np(words, d: int) -> np.ndarray:
    words = np.asarray(words, dtype=np.uint32)
    bits = (words[..., :, None] >> np.arange(BITS, dtype=np.uint32)) & np.uint32(1)
    return bits.reshape(*words.shape[:-1], words.shape[-1] * BITS)[..., :d].astype(bool)


def key_of(words) -> bytes:
    """Hashable key of one packed subset (for caches)."""
    return np.asarray(words, dtype=np.uint32).tobytes()
