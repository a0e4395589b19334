"""Weight initializers the agents' networks and the CNN-LSTM share."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def orthogonal(scale: float = 1.0):
    """Orthogonal initializer by modified Gram–Schmidt in plain ops.

    ``flax.linen.initializers.orthogonal`` calls LAPACK's QR, whose batched FFI kernel
    deadlocked on 2 CPU cores when the init is vmapped over a grid of agents (jaxlib 0.10.2,
    as ``potrf`` did; see ``reward.sweep.sweep_inverse``)."""

    def init(key, shape, dtype=jnp.float32):
        rows, cols = shape
        n, m = max(rows, cols), min(rows, cols)
        a = jax.random.normal(key, (n, m), jnp.float32)

        def body(j, q):
            v = q[:, j]
            earlier = (jnp.arange(m) < j).astype(q.dtype)
            v = v - q @ ((q.T @ v) * earlier)
            return q.at[:, j].set(v / jnp.linalg.norm(v))

        q = jax.lax.fori_loop(0, m, body, a)
        q = q if rows >= cols else q.T
        return (scale * q).astype(dtype)

    return init
