"""Inverse and log-determinant of batches of SPD matrices by the sweep operator, in plain
elementwise ops (no LAPACK custom call), batch-last."""

from __future__ import annotations

import jax
import jax.numpy as jnp

SWEEP_BLOCK = 3  # pivots per pass of the blocked sweep (d = 23: 3 and 4 best of 2-12; 3 has
# a closed-form block inverse)
# Batches (matrices × components) up to this size sweep in a rolled loop (``block_sweep``):
# each env's reset (3 at d = 23 with 3 classes), the reset pool (192), a rescore, the host
# proxy's 64-subset chunks. The loop runs slower (a pool 3.5 against 2.1 ms) but compiles in a
# third of the time, which a run of fewer than ~1,000 updates gains; the batch proxy's
# 1,536-matrix chunks stay unrolled.
ROLLED_MAX_BATCH = 512


def _scalar_sweep(a):
    """One pivot per pass: (d, d, N) SPD → (−A⁻¹, logdet)."""
    d = a.shape[0]
    eye = jnp.eye(d, dtype=a.dtype)

    def body(k, carry):
        a, logdet = carry
        e = eye[k]
        col, row, p = a[:, k, :], a[k, :, :], a[k, k, :]
        inv_p = 1.0 / p
        a = a - col[:, None, :] * (row * inv_p)[None, :, :]
        a = a + (e[:, None, None] * row[None, :, :] + col[:, None, :] * e[None, :, None]) * inv_p
        a = a - (e[:, None] * e[None, :])[:, :, None] * (inv_p + 2.0)
        return a, logdet + jnp.log(p)

    init = (a, jnp.zeros(a.shape[-1], a.dtype))
    return jax.lax.fori_loop(0, d, body, init, unroll=d <= 32)


def _small_neg_inverse(a):
    """(s, s, N) SPD blocks → (−A⁻¹, logdet): in closed form (cofactors over the determinant)
    for s ≤ 3, by a scalar sweep beyond. A scalar sweep of a 3 × 3 block is a chain of tiny
    kernels: the whole d = 23 inverse ran ~1.5× faster in closed form (1,536 matrices)."""
    s = a.shape[0]
    if s > 3:
        return _scalar_sweep(a)
    if s == 1:
        return -1.0 / a, jnp.log(a[0, 0])
    if s == 2:
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        adj = jnp.stack([jnp.stack([a[1, 1], -a[0, 1]]), jnp.stack([-a[1, 0], a[0, 0]])])
        return -adj / det, jnp.log(det)
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    c11 = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    c12 = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    c22 = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    adj = jnp.stack(
        [jnp.stack([c00, c01, c02]), jnp.stack([c01, c11, c12]), jnp.stack([c02, c12, c22])]
    )
    return -adj / det, jnp.log(det)


def _block_pass(a, logdet, k0, s: int):
    """One pass of the blocked sweep: the ``s`` pivots from ``k0`` (static or traced) at once.
    A_RR ← A_RR − A_RS A_SS⁻¹ A_SR, A_SR ← A_SS⁻¹ A_SR (and its transpose), A_SS ← −A_SS⁻¹,
    with A_SS⁻¹ in closed form. Uses symmetry: the block's columns are its rows."""
    rows = jax.lax.dynamic_slice_in_dim(a, k0, s, axis=0)  # (s, d, N) = A_S·
    neg_w, ld = _small_neg_inverse(jax.lax.dynamic_slice_in_dim(rows, k0, s, axis=1))
    w_rows = -sum(neg_w[:, t][:, None] * rows[t][None] for t in range(s))
    a = a - sum(rows[t][:, None] * w_rows[t][None] for t in range(s))
    w_rows = jax.lax.dynamic_update_slice_in_dim(w_rows, neg_w, k0, axis=1)
    a = jax.lax.dynamic_update_slice_in_dim(a, w_rows, k0, axis=0)
    a = jax.lax.dynamic_update_slice_in_dim(a, jnp.transpose(w_rows, (1, 0, 2)), k0, axis=1)
    return a, logdet + ld


def block_sweep(a, block: int, rolled: bool | None = None):
    """``block`` pivots per pass over the whole matrix (``_block_pass``), so the (d, d, N)
    array streams through memory d/block times instead of d. An unchosen feature's identity
    row and column stay exact (its cofactors hold exact zeros).

    ``rolled``: the whole passes as one loop rather than unrolled: a third of the compile
    time and the same floats (on a batch of a few matrices, rounding may differ in the last
    bit), but slower to run (1.7× at N = 192, 2.5× at 1,536, 1.6× at 8,192). None: rolled
    for batches of at most ``ROLLED_MAX_BATCH``, the resets', the pool's and a rescore's."""
    d, N = a.shape[0], a.shape[-1]
    rolled = N <= ROLLED_MAX_BATCH if rolled is None else rolled
    logdet = jnp.zeros(N, a.dtype)
    full = d // block
    if rolled and full > 1:
        a, logdet = jax.lax.fori_loop(
            0, full, lambda i, c: _block_pass(*c, i * block, block), (a, logdet)
        )
        starts = [full * block] if d % block else []
    else:
        starts = list(range(0, d, block))
    for k0 in starts:
        a, logdet = _block_pass(a, logdet, k0, min(block, d - k0))
    return a, logdet


def sweep_inverse(a):
    """Inverse and log-determinant of SPD matrices stored batch-last, ``a``: (d, d, N).

    The sweep operator in plain elementwise ops, not a LAPACK custom call: XLA:CPU's batched
    ``potrf`` shares the enclosing program's thread pool and deadlocked inside the vmapped PPO
    scan on 2 cores (jaxlib 0.10.2). Batch-last keeps the vector lanes on the batch. SPD input
    needs no pivoting. Up to d = 32 (unrolled) the pivots go ``SWEEP_BLOCK`` at a time.
    Returns (inverse (d, d, N), logdet (N,)).
    """
    d = a.shape[0]
    swept, logdet = block_sweep(a, SWEEP_BLOCK) if d <= 32 else _scalar_sweep(a)
    return -swept, logdet
