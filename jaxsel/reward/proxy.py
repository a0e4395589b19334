"""The proxy classifier: a masked regularized QDA (Friedman's RDA) on rank-Gaussianized
features. For a mask m each class covariance is restricted to the chosen features (identity on
the rest), so one batched sweep inverse and one GEMM score a whole batch of masks with no
Python per mask. Class-conditional covariances let it see interactions that a linear proxy
cannot (an XOR pair has opposite within-class correlations). Fitted by
``jaxsel.reward.proxy_fit``."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxsel.reward.metrics import classification_metrics, regression_metrics
from jaxsel.reward.sweep import sweep_inverse


class ProxyModel(struct.PyTreeNode):
    """Fitted class statistics of the masked RDA proxy and the held-out rows it scores."""

    means: jnp.ndarray  # (G, d), G = C × components, class-major
    covs: jnp.ndarray  # (G, d, d) regularized
    log_prior: jnp.ndarray  # (G,) log(class prior × component weight)
    x_outer: jnp.ndarray  # (n_val, d(d+1)/2 + d) [packed x xᵀ, x] of the val rows, or (n_val, 0)
    x_val: jnp.ndarray  # (n_val, d) val rows
    z_val: jnp.ndarray  # (G, n_val, d) val rows centred on each component (the rank-1 path's)
    y_val: jnp.ndarray  # (n_val,) int32
    abs_corr: jnp.ndarray  # (d, d) |Pearson| on the fit rows, 1 on the diagonal
    n_classes: int = struct.field(pytree_node=False, default=2)
    w_val: jnp.ndarray | None = None  # (n_val,) row weights (``sample_weight``); None: ones
    # "regression": the masked ridge regression of ``fit_regression_proxy``, two components
    # whose score difference is its prediction (``metrics_of_scores``); y_val is the
    # standardized target, w_val zero on padding rows.
    task: str = struct.field(pytree_node=False, default="classification")


def chunk_size(d: int, n_components: int) -> int:
    """Masks per chunk. Up to d = 32 (the unrolled blocked sweep) big chunks (~4 MiB of
    matrices) amortize its many small ops: at d = 23, B = 1024, 512 masks per chunk gave
    58k subsets/s against 50-53k with 256 and 53-55k with 1,024 (interleaved best-of-5
    timings, params as arguments). Beyond, at least 8 masks per chunk so loop
    overhead does not dominate (d = 128, B = 256: 8 per chunk 501/s, 21 per chunk 351/s)."""
    if d <= 32:
        return int(max(min(512, 2**22 // (4 * n_components * d * d)), 8))
    return int(max(min(8, 2**18 // d), min(128, 2**18 // (n_components * d * d)), 1))


def _restricted_inverse(proxy: ProxyModel, m):
    """(b, d) float masks → inverse of each component's covariance restricted to the chosen
    block, identity elsewhere, (d, d, G, b) (rows and columns of unchosen features are exactly
    e_k: the sweep never mixes exact zeros in), and its log-determinant (G, b)."""
    d = m.shape[-1]
    G = proxy.covs.shape[0]
    b = m.shape[0]
    mm = m[:, None, :] * m[:, :, None]  # (b, d, d)
    eye = jnp.eye(d, dtype=m.dtype)
    cov = (
        jnp.einsum("cij,bij->ijcb", proxy.covs, mm)
        + (eye[:, :, None] * (1.0 - m).T[None])[:, :, None, :]
    )
    inv, logdet = sweep_inverse(cov.reshape(d, d, G * b))
    return inv.reshape(d, d, G, b), logdet.reshape(G, b)


def masked_precision(proxy: ProxyModel, m):
    """(b, d) float masks → precision of each component's chosen block (zero elsewhere),
    (d, d, G, b), and its log-determinant (G, b)."""
    inv, logdet = _restricted_inverse(proxy, m)
    return inv * jnp.transpose(m[:, None, :] * m[:, :, None], (1, 2, 0))[:, :, None, :], logdet


def _forms(proxy: ProxyModel, a, v):
    """xᵀA x + vᵀx of the (uncentred) val rows for (d, d, K, b) symmetric ``a`` and (K, b, d)
    ``v`` → (K, b, n_val): one GEMM of [packed a, v] against the stored [packed x xᵀ, x],
    else a direct contraction."""
    d = a.shape[0]
    if proxy.x_outer.shape[-1]:
        iu0, iu1 = np.triu_indices(d)
        lhs = jnp.concatenate([a[iu0, iu1], jnp.transpose(v, (2, 0, 1))], axis=0)
        return jnp.einsum("tcb,nt->cbn", lhs, proxy.x_outer)
    quad = jnp.einsum("ni,ijcb,nj->cbn", proxy.x_val, a, proxy.x_val)
    return quad + jnp.einsum("cbi,ni->cbn", v, proxy.x_val)


def _mean_terms(proxy: ProxyModel, prec, m=None):
    """P_g μ_g (G, b, d) and μ_gᵀ P_g μ_g (G, b) for (d, d, G, b) precisions; ``m`` zeroes the
    unchosen features' entries when ``prec`` still holds their identity rows."""
    pm = jnp.einsum("ijcb,cj->cbi", prec, proxy.means)
    if m is not None:
        pm = pm * m[None]
    return pm, jnp.einsum("cbi,ci->cb", pm, proxy.means)


def proxy_parts(proxy: ProxyModel, m):
    """(b, d) float masks → the masked RDA's sufficient pieces per component g and mask b:
    precision of the chosen block (zero elsewhere) (d, d, G, b), log-determinant (G, b) and the
    centred validation rows' quadratic forms (G, b, n_val), zᵀPz = xᵀPx − 2(Pμ)ᵀx + μᵀPμ."""
    prec, logdet = masked_precision(proxy, m)
    pm, mpm = _mean_terms(proxy, prec)
    quad = _forms(proxy, prec, -2.0 * pm) + mpm[..., None]
    return prec, logdet, quad


def relative_scores(proxy: ProxyModel, m):
    """(b, d) float masks → (G, b, n_val) component log-densities (+ log weight) less those of
    component 0, a per-row constant across components that leaves every argmax (and logsumexp
    ranking) unchanged. Expanding −½zᵀPz = −½xᵀPx + (Pμ)ᵀx − ½μᵀPμ, the differences are G − 1
    forms of P_g − P₀ and Pμ differences, all in one GEMM: the batch path's bulk, shrunk by
    1/G (a third on the robot data, half for two classes) and with no separate linear pass.
    The unchosen features' identity rows cancel in P_g − P₀, so only the small Pμ needs the
    mask."""
    prec, logdet = _restricted_inverse(proxy, m)
    pm, mpm = _mean_terms(proxy, prec, m)
    const = proxy.log_prior[:, None] - 0.5 * logdet - 0.5 * mpm
    rel = _forms(proxy, -0.5 * (prec[:, :, 1:] - prec[:, :, :1]), pm[1:] - pm[:1])
    rel = rel + (const[1:] - const[:1])[..., None]
    return jnp.concatenate([jnp.zeros_like(rel[:1]), rel], axis=0)


def component_scores(proxy: ProxyModel, logdet, quad):
    """Component log-densities (+ log weight), (G, ..., n_val), from ``proxy_parts`` pieces."""
    shape = (-1,) + (1,) * (quad.ndim - 1)
    return proxy.log_prior.reshape(shape) - 0.5 * jnp.expand_dims(logdet, -1) - 0.5 * quad


def class_scores(proxy: ProxyModel, g):
    """(G, ..., n_val) component scores → (C, ..., n_val) class log-scores."""
    C = proxy.n_classes
    if g.shape[0] == C:  # one component per class: nothing to pool
        return g
    return jax.nn.logsumexp(g.reshape(C, -1, *g.shape[1:]), axis=1)


def predict_classes(proxy: ProxyModel, g):
    """(G, ..., n_val) component scores → (..., n_val) predicted classes."""
    return jnp.argmax(class_scores(proxy, g), axis=0)


def soft_accuracy(y_true, s, weight=None):
    """Mean posterior probability of the true class, (...,), from (C, ..., n) class log-scores
    (any per-row offset), weighted by ``weight`` (n,) where given; rows labelled −1 are
    padding and count nowhere. The proxy's expected
    accuracy: smoother than its argmax metrics, it ranks subsets more like the forest does
    (Spearman with the RF's classification score on 500 random robot subsets: 0.931 against
    0.887 for the metric score), so a map fitted on enough subsets can read it
    (``RewardConfig.soft_map``). Written class by class on (..., n) slices: a softmax against
    a one-hot (C, 1, n) array cost twice as much."""
    top = s.max(axis=0)
    true, total = jnp.zeros_like(top), jnp.zeros_like(top)
    for c in range(s.shape[0]):
        e = jnp.exp(s[c] - top)
        total = total + e
        true = true + jnp.where(y_true == c, e, 0.0)
    if weight is None:
        return (true / total).sum(axis=-1) / jnp.maximum((y_true >= 0).sum(), 1)
    w = jnp.where(y_true >= 0, weight, 0.0)
    return (true / total * w).sum(axis=-1) / jnp.maximum(w.sum(), 1e-30)


def _chunked(proxy: ProxyModel, m, per_chunk):
    """Apply ``per_chunk`` to (B, d) float masks in cache-sized chunks (``lax.map``); the
    results keep the chunk's leading axis, (B, ...)."""
    B, d = m.shape
    chunk = min(B, chunk_size(d, proxy.covs.shape[0]))
    pad = (-B) % chunk
    mp = jnp.concatenate([m, jnp.zeros((pad, d), m.dtype)]) if pad else m
    out = jax.lax.map(per_chunk, mp.reshape(-1, chunk, d))
    return jax.tree_util.tree_map(lambda a: a.reshape(B + pad, *a.shape[2:])[:B], out)


def predict_masks(proxy: ProxyModel, m):
    """(B, d) float masks → (B, n_val) predicted classes."""
    return _chunked(proxy, m, lambda x: predict_classes(proxy, relative_scores(proxy, x)))


def proxy_metrics(proxy: ProxyModel, m, with_soft: bool):
    """(B, d) float masks → (B, 4) held-out metrics and (B,) soft accuracy (NaN unless
    ``with_soft``), counted inside each chunk: the (chunk, n_val) predictions never leave the
    loop (one program holding all (B, n_val) predictions ran 17-20 % slower at d = 23,
    B = 1024 than this, interleaved best-of-5 timings)."""

    def metrics(x):
        return metrics_of_scores(proxy, class_scores(proxy, relative_scores(proxy, x)), with_soft)

    return _chunked(proxy, m, metrics)


def metrics_of_scores(proxy: ProxyModel, s, with_soft: bool):
    """(C, ..., n_val) class log-scores (any per-row offset) → the task's (..., k) held-out
    metrics and (...,) soft accuracy (NaN unless ``with_soft``; always for regression).

    Regression: components ± hold the means x̄ ∓ c (c = Cov(x, y) of the standardized target)
    and one shared covariance Σ, so with P the chosen block's precision the score difference
    s₋ − s₊ = ½((z + c)ᵀP(z + c) − (z − c)ᵀP(z − c)) = 2 zᵀP c, twice the masked ridge
    prediction zᵀ Σ_SS⁻¹ c_S: every batched, rank-1 and block path of the classifier scores
    the regression unchanged."""
    if proxy.task == "regression":
        pred = 0.5 * (s[1] - s[0])
        nan = jnp.full(s.shape[1:-1], jnp.nan, s.dtype)
        return regression_metrics(proxy.y_val, pred, proxy.w_val), nan
    pred = jnp.argmax(s, axis=0)
    return (
        classification_metrics(proxy.y_val, pred, proxy.n_classes, proxy.w_val),
        soft_or_nan(proxy.y_val, s, with_soft, proxy.w_val),
    )


def soft_or_nan(y_true, s, with_soft: bool, weight=None):
    """``soft_accuracy`` if asked (static), else NaN of its shape: its exps are not free."""
    if not with_soft:
        return jnp.full(s.shape[1:-1], jnp.nan, s.dtype)
    return soft_accuracy(y_true, s, weight)
