"""The composite reward of paper §3.3.2, scored by a jitted proxy classifier, RF-calibrated.

R(F) = λ1·(w1·acc + w2·prec + w3·rec + w4·F1) − λ2·λ·n − λ3·α·mean_{i≠j}|corr(x_i, x_j)|

Proxy: a masked regularized QDA (Friedman's RDA) on rank-Gaussianized features, fitted once
on the reward's fit rows. For a mask m each class covariance is restricted to the chosen
features (identity on the rest), so one batched sweep inverse and one GEMM score a whole batch
of masks with no Python per mask. Class-conditional covariances let it see interactions that a
linear proxy cannot (an XOR pair has opposite within-class correlations).

Empty subset: no features means the classifier can only predict the training prior, so R(∅)
is the composite score of the majority-class predictor (count and correlation terms are 0).
The proxy reproduces this exactly (all quadratic forms vanish), and so does the RF judge.

Calibration: every K updates the trainer scores visited subsets with the RandomForest judge
and refits the map from the proxy's classification score to the RF's (``jaxsel.calibration``:
isotonic in the score and in the subset size, plus a Gaussian-process residual over the scored
masks); the map lives in ``RewardParams`` as arrays of fixed shape, so swapping it in does not
recompile.
"""

from __future__ import annotations

import dataclasses
import numbers
import time

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from scipy import stats
from sklearn.cluster import KMeans
from sklearn.ensemble import RandomForestClassifier
from sklearn.preprocessing import QuantileTransformer

from jaxsel import bitmask, calibration
from jaxsel.calibration import Calibration
from jaxsel.data import Dataset, block_split
from jaxsel.errors import JaxselError

METRICS = ("accuracy", "precision", "recall", "f1")


class RewardWeights(struct.PyTreeNode):
    """Weights of the composite reward (all may vary across agents)."""

    metric_weights: jnp.ndarray  # (4,) w1..w4 for accuracy, precision, recall, F1
    lambda_cls: float = 1.0  # λ1
    lambda_count: float = 1.0  # λ2
    count_penalty: float = 0.004  # λ, per selected feature
    lambda_corr: float = 1.0  # λ3
    corr_penalty: float = 0.02  # α

    @classmethod
    def default(cls, **kw):
        """The paper's weights, with ``kw`` replacing some (checked: a one-line error for a
        value that is not a non-negative number, or metric weights that are not 4 of them
        with a positive sum)."""
        w = kw.pop("metric_weights", (0.25, 0.25, 0.25, 0.25))
        if (
            not isinstance(w, list | tuple)
            or len(w) != 4
            or not all(_non_negative_number(x) for x in w)
            or not sum(w) > 0
        ):
            raise JaxselError(
                f"reward metric_weights must be 4 non-negative numbers with a positive sum, got {w!r}"
            )
        for name, v in kw.items():
            if not _non_negative_number(v):
                raise JaxselError(f"reward {name} must be a non-negative number, got {v!r}")
        return cls(metric_weights=jnp.asarray(w, dtype=jnp.float32), **kw)


def _non_negative_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, numbers.Real) and 0 <= v < np.inf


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


class RewardParams(struct.PyTreeNode):
    weights: RewardWeights
    proxy: ProxyModel
    calibration: Calibration
    # Static (``RewardConfig.soft_map``): whether every reward also computes the proxy's soft
    # accuracy, for a map fitted on enough subsets to read (``calibration.MIN_SOFT_ROWS``).
    soft_map: bool = struct.field(pytree_node=False, default=False)

    @property
    def n_features(self) -> int:
        return self.proxy.means.shape[-1]


# --------------------------------------------------------------------------- metrics


def classification_metrics(y_true, y_pred, n_classes: int):
    """accuracy and macro precision / recall / F1 (zero_division=0), as scikit-learn computes
    them when every class occurs in ``y_true``. ``y_true`` is (n,); ``y_pred`` may carry
    leading batch axes. Rows whose true label is −1 are padding and count nowhere. The counts
    are one small matrix product per predicted class (measured ~8× faster than a one-hot
    (…, n, C) reduction inside the vmapped env step)."""
    true_1h = jax.nn.one_hot(y_true, n_classes)  # padding rows (label −1) are all zero
    valid = (y_true >= 0).astype(jnp.float32)
    counts_of = jnp.concatenate([true_1h, valid[:, None]], axis=1)  # (n, C + 1)
    counts = [
        jnp.einsum("...n,nk->...k", (y_pred == c).astype(jnp.float32), counts_of)
        for c in range(n_classes)
    ]
    tp = jnp.stack([k[..., c] for c, k in enumerate(counts)], axis=-1)
    n_pred = jnp.stack([k[..., n_classes] for k in counts], axis=-1)
    n_true = true_1h.sum(axis=0)
    acc = tp.sum(axis=-1) / jnp.maximum(valid.sum(), 1.0)
    prec = jnp.where(n_pred > 0, tp / jnp.maximum(n_pred, 1), 0.0).mean(axis=-1)
    rec = jnp.where(n_true > 0, tp / jnp.maximum(n_true, 1), 0.0).mean(axis=-1)
    denom = n_pred + n_true
    f1 = jnp.where(denom > 0, 2 * tp / jnp.maximum(denom, 1), 0.0).mean(axis=-1)
    return jnp.stack([acc, prec, rec, f1], axis=-1)


def classification_metrics_np(y_true, y_pred, n_classes: int) -> np.ndarray:
    """NumPy twin of ``classification_metrics`` for host-side scoring (the RF judge): no
    per-shape compilation."""
    y_true, y_pred = np.asarray(y_true), np.asarray(y_pred)
    cm = np.zeros((n_classes, n_classes))
    np.add.at(cm, (y_true, y_pred), 1.0)
    tp, n_pred, n_true = np.diag(cm), cm.sum(0), cm.sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        prec = np.where(n_pred > 0, tp / np.maximum(n_pred, 1), 0.0).mean()
        rec = np.where(n_true > 0, tp / np.maximum(n_true, 1), 0.0).mean()
        f1 = np.where(n_pred + n_true > 0, 2 * tp / np.maximum(n_pred + n_true, 1), 0.0).mean()
    return np.array([tp.sum() / max(len(y_true), 1), prec, rec, f1])


# --------------------------------------------------------------------------- proxy


SWEEP_BLOCK = 3  # pivots per pass of the blocked sweep (d = 23: 3 and 4 best of 2-12; 3 has
# a closed-form block inverse)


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


def _block_sweep(a, block: int):
    """``block`` pivots S per pass over the whole matrix, so the (d, d, N) array streams
    through memory d/block times instead of d: A_RR ← A_RR − A_RS A_SS⁻¹ A_SR,
    A_SR ← A_SS⁻¹ A_SR (and its transpose), A_SS ← −A_SS⁻¹, with A_SS⁻¹ in closed form. Uses
    symmetry: the block's columns are its rows. An unchosen feature's identity row and column
    stay exact (its cofactors hold exact zeros)."""
    d = a.shape[0]
    logdet = jnp.zeros(a.shape[-1], a.dtype)
    for k0 in range(0, d, block):
        k1 = min(k0 + block, d)
        neg_w, ld = _small_neg_inverse(a[k0:k1, k0:k1])  # −A_SS⁻¹, log det A_SS
        rows = a[k0:k1]  # (s, d, N) = A_S·
        w_rows = -sum(neg_w[:, t][:, None] * rows[t][None] for t in range(k1 - k0))
        a = a - sum(rows[t][:, None] * w_rows[t][None] for t in range(k1 - k0))
        w_rows = w_rows.at[:, k0:k1].set(neg_w)
        a = a.at[k0:k1].set(w_rows).at[:, k0:k1].set(jnp.transpose(w_rows, (1, 0, 2)))
        logdet = logdet + ld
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
    swept, logdet = _block_sweep(a, SWEEP_BLOCK) if d <= 32 else _scalar_sweep(a)
    return -swept, logdet


def chunk_size(d: int, n_components: int) -> int:
    """Masks per chunk. Up to d = 32 (the unrolled blocked sweep) big chunks (~4 MiB of
    matrices) amortize its many small ops: at d = 23, B = 1024, 512 masks per chunk gave
    58k subsets/s against 50-53k with 256 and 53-55k with 1,024 (interleaved best-of-5
    timings, params as arguments, session 7). Beyond, at least 8 masks per chunk so loop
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


def soft_accuracy(y_true, s):
    """Mean posterior probability of the true class, (...,), from (C, ..., n) class log-scores
    (any per-row offset); rows labelled −1 are padding and count nowhere. The proxy's expected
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
    return (true / total).sum(axis=-1) / jnp.maximum((y_true >= 0).sum(), 1)


def _chunked(proxy: ProxyModel, m, per_chunk):
    """Apply ``per_chunk`` to (B, d) float masks in cache-sized chunks (``lax.map``); the
    results keep the chunk's leading axis, (B, ...)."""
    B, d = m.shape
    chunk = min(B, chunk_size(d, proxy.covs.shape[0]))
    pad = (-B) % chunk
    mp = jnp.concatenate([m, jnp.zeros((pad, d), m.dtype)]) if pad else m
    out = jax.lax.map(per_chunk, mp.reshape(-1, chunk, d))
    return jax.tree_util.tree_map(lambda a: a.reshape(B + pad, *a.shape[2:])[:B], out)


def _proxy_predict(proxy: ProxyModel, m):
    """(B, d) float masks → (B, n_val) predicted classes."""
    return _chunked(proxy, m, lambda x: predict_classes(proxy, relative_scores(proxy, x)))


def _proxy_metrics(proxy: ProxyModel, m, with_soft: bool):
    """(B, d) float masks → (B, 4) held-out metrics and (B,) soft accuracy (NaN unless
    ``with_soft``), counted inside each chunk: the (chunk, n_val) predictions never leave the
    loop (one program holding all (B, n_val) predictions ran 17-20 % slower at d = 23,
    B = 1024 than this, interleaved best-of-5 timings)."""

    def metrics(x):
        s = class_scores(proxy, relative_scores(proxy, x))
        pred = jnp.argmax(s, axis=0)
        return (
            classification_metrics(proxy.y_val, pred, proxy.n_classes),
            _soft_or_nan(proxy.y_val, s, with_soft),
        )

    return _chunked(proxy, m, metrics)


def _soft_or_nan(y_true, s, with_soft: bool):
    """``soft_accuracy`` if asked (static), else NaN of its shape: its exps are not free."""
    return soft_accuracy(y_true, s) if with_soft else jnp.full(s.shape[1:-1], jnp.nan, s.dtype)


def _corr_term(abs_corr, m):
    n = m.sum(-1)
    s = jnp.einsum("bi,ij,bj->b", m, abs_corr, m) - n
    return jnp.where(n >= 2, s / jnp.maximum(n * (n - 1), 1.0), 0.0)


def compose(weights: RewardWeights, cls_score, n, corr):
    return (
        weights.lambda_cls * cls_score
        - weights.lambda_count * weights.count_penalty * n
        - weights.lambda_corr * weights.corr_penalty * corr
    )


def evaluate(params: RewardParams, masks, with_soft: bool = False):
    """Score a batch of (B, d) masks (bool or float). Returns a dict of (B,) arrays; its
    ``soft_accuracy`` is NaN unless ``params.soft_map`` or ``with_soft`` (static) asks for it."""
    m = jnp.asarray(masks, dtype=jnp.float32)
    metrics, soft = _proxy_metrics(params.proxy, m, with_soft or params.soft_map)
    return score_metrics(params, metrics, soft, m)


def score_class_scores(params: RewardParams, s, m):
    """The composite reward of (C, B, n_val) class log-scores for the (B, d) float masks."""
    pred = jnp.argmax(s, axis=0)
    metrics = classification_metrics(params.proxy.y_val, pred, params.proxy.n_classes)
    return score_metrics(params, metrics, _soft_or_nan(params.proxy.y_val, s, params.soft_map), m)


def score_metrics(params: RewardParams, metrics, soft, m):
    """The composite reward of (B, 4) held-out metrics and (B,) soft accuracy for the (B, d)
    float masks ``m``."""
    raw_cls = metrics @ params.weights.metric_weights
    cls = calibration.apply(params.calibration, raw_cls, m, soft)
    n = m.sum(-1)
    corr = _corr_term(params.proxy.abs_corr, m)
    return {
        "reward": compose(params.weights, cls, n, corr),
        "classification": cls,
        "raw_classification": raw_cls,
        "soft_accuracy": soft,
        "metrics": metrics,
        "n_features": n,
        "correlation": corr,
    }


evaluate_jit = jax.jit(evaluate, static_argnames="with_soft")
# Host calls' batch. Power-of-two buckets compiled a program per size (~2 s each on the robot
# data) and rounded differently in the last bit (9 of 1,280 random subsets between 64 and
# 512); one size costs 1.4x per subset on a 512-subset call (2.7 ms per 64).
PROXY_CHUNK = 64


def _reward_one(params: RewardParams, words):
    m = bitmask.unpack(words, params.n_features)[None]
    return evaluate(params, m)["reward"][0]


@jax.custom_batching.custom_vmap
def reward_of_words(params: RewardParams, words):
    """Calibrated reward of one packed subset by the batch proxy (the env's steps use the
    rank-1 path of ``jaxsel.incremental`` instead; this is for subsets without a parent).

    Under ``vmap`` over subsets it scores the whole batch with one chunked ``evaluate`` call
    (cache-sized chunks, batch-last sweeps): measured once at 1024 subsets, 30.6k subsets/s
    against 21.3k for the vmapped one-subset program."""
    return _reward_one(params, words)


@reward_of_words.def_vmap
def _reward_of_words_vmap(axis_size, in_batched, params, words):
    params_batched, words_batched = in_batched
    if any(jax.tree_util.tree_leaves(params_batched)):  # per-agent reward params: plain vmap
        axes = jax.tree_util.tree_map(lambda b: 0 if b else None, params_batched)
        out = jax.vmap(_reward_one, in_axes=(axes, 0 if words_batched else None))(params, words)
        return out, True
    if not words_batched:
        return _reward_one(params, words), False
    masks = jax.vmap(bitmask.unpack, in_axes=(0, None))(words, params.n_features)
    return evaluate(params, masks)["reward"], True


# --------------------------------------------------------------------------- building


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """How the reward rows are drawn and the proxy regularized (static, host-side)."""

    val_fraction: float = 0.3  # of the train split, by blocks, held out for scoring subsets
    max_fit_rows: int = 20000
    max_val_rows: int = 1000  # rows the proxy scores every subset on (cost ∝ rows)
    rf_max_val_rows: int = 8000  # rows the RF judge scores on: more rows, less judge noise
    components: int = 1  # Gaussian components per class (k-means), for multi-modal classes
    rda_gamma: float = 0.3  # blend of each component's covariance toward the pooled one
    shrinkage: float = 0.3  # blend toward the identity (measured: best RF rank agreement)
    rf_trees: int = 100
    rf_max_fit_rows: int = 4000
    calibration_capacity: int = calibration.CAPACITY  # RF-scored masks the map's GP term keeps
    # Let a map fitted on ``calibration.MIN_SOFT_ROWS`` or more judged subsets read the proxy's
    # soft accuracy instead of its metric score. Every reward then computes it: at d = 23,
    # B = 1,024 the batch proxy runs 0.88× and the env's rank-1 step 0.24× (``bench_reward.py
    # --quick --only throughput``); worth it when many subsets are judged (500 random robot
    # subsets: Spearman 0.908 vs 0.871 at 500 judged, 0.922 vs 0.898 at 1,000), not on a default
    # run's dozen, which keep the metric score.
    soft_map: bool = False
    seed: int = 0

    def validate(self) -> RewardConfig:
        """One-line errors for values that would otherwise fail deep inside the fit."""
        if not 0 < self.val_fraction < 1:
            raise JaxselError(
                f"reward_rows.val_fraction must lie in (0, 1), got {self.val_fraction}"
            )
        for name in ("rda_gamma", "shrinkage"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise JaxselError(f"reward_rows.{name} must lie in [0, 1], got {v}")
        for name in (
            "max_fit_rows",
            "max_val_rows",
            "rf_max_val_rows",
            "components",
            "rf_trees",
            "rf_max_fit_rows",
            "calibration_capacity",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise JaxselError(f"reward_rows.{name} must be a positive integer, got {v!r}")
        if not isinstance(self.soft_map, bool):
            raise JaxselError(f"reward_rows.soft_map must be true or false, got {self.soft_map!r}")
        return self


def _subsample(rng, rows, limit):
    return rows if len(rows) <= limit else np.sort(rng.choice(rows, limit, replace=False))


def _check_masks(masks, d):
    masks = np.asarray(masks)
    if masks.ndim == 1:
        masks = masks[None]
    if masks.ndim != 2 or masks.shape[1] != d:
        raise JaxselError(f"masks must have {d} entries (one per feature), got shape {masks.shape}")
    return masks.astype(bool)


class Reward:
    """Host-side owner of the reward: rows, the proxy's params, the RF judge and its cache."""

    def __init__(
        self,
        dataset: Dataset,
        weights: RewardWeights | None = None,
        config: RewardConfig | None = None,
    ):
        self.config = (config or RewardConfig()).validate()
        cfg = self.config
        ds = dataset
        if ds.n_features == 0:
            raise JaxselError("the dataset has no features (d = 0)")
        if not np.isfinite(ds.X).all():
            raise JaxselError("the feature table holds NaN or inf values")
        if len(np.unique(ds.y)) < 2:
            raise JaxselError("the labels have only one class; a reward needs at least 2")
        train = ds.train()
        inner_test = block_split(train.y, train.block, cfg.val_fraction, cfg.seed)
        rng = np.random.default_rng([cfg.seed, 11])
        fit_rows = _subsample(rng, np.flatnonzero(~inner_test), cfg.max_fit_rows)
        rf_val_rows = _subsample(
            rng, np.flatnonzero(inner_test), max(cfg.rf_max_val_rows, cfg.max_val_rows)
        )
        val_rows = _subsample(rng, rf_val_rows, cfg.max_val_rows)
        C = ds.n_classes
        for side, rows in (("fit", fit_rows), ("validation", val_rows)):
            missing = sorted(set(range(C)) - set(np.unique(train.y[rows]).tolist()))
            if missing:
                names = ", ".join(ds.class_names[i] for i in missing)
                raise JaxselError(
                    f"the reward's {side} rows have no class {names}; the held-out split is missing a class"
                )
        self.dataset = ds
        self.n_features = ds.n_features
        self.n_classes = C
        self.X_fit, self.y_fit = train.X[fit_rows], train.y[fit_rows]
        self.X_val, self.y_val = train.X[val_rows], train.y[val_rows]
        self.X_rf_val, self.y_rf_val = train.X[rf_val_rows], train.y[rf_val_rows]
        # The RF judge's own random sample of the fit rows (a prefix would miss whole runs).
        self.rf_rows = _subsample(rng, np.arange(len(fit_rows)), cfg.rf_max_fit_rows)
        self.X_rf_fit, self.y_rf_fit = self.X_fit[self.rf_rows], self.y_fit[self.rf_rows]
        self.weights = weights or RewardWeights.default()
        self.params = RewardParams(
            weights=self.weights,
            proxy=self._fit_proxy(),
            calibration=Calibration.identity(self.n_features, cfg.calibration_capacity),
            soft_map=cfg.soft_map,
        )
        self.rf_cache: dict[bytes, np.ndarray] = {}  # packed subset → RF metrics (4,)
        # The second opinion: the same judge with forest seed + 1, asked only to confirm a
        # selection step (``select.rf_polish``); recomputed, not checkpointed (deterministic).
        self.rf_second_cache: dict[bytes, np.ndarray] = {}
        # The judge's first trees, cut short (``rf_screen``): rewards by tree count and subset,
        # and the few best partial forests, which a full verdict then grows instead of refits.
        self.rf_screen_cache: dict[tuple[int, bytes], float] = {}
        self._partial_forests: dict[bytes, tuple[float, RandomForestClassifier]] = {}
        self.rf_seconds = 0.0
        self.rf_trees_grown = 0  # every tree the judge has fitted, and in how many fit calls:
        self.rf_forest_fits = 0  # the RF cost counters

    def _fit_proxy(self) -> ProxyModel:
        cfg = self.config
        qt = QuantileTransformer(
            n_quantiles=min(1000, len(self.X_fit)),
            output_distribution="normal",
            random_state=cfg.seed,
        )
        zf = qt.fit_transform(self.X_fit.astype(np.float64))
        zv = qt.transform(self.X_val.astype(np.float64))
        d, C = self.n_features, self.n_classes
        prior = np.bincount(self.y_fit, minlength=C) / len(self.y_fit)
        class_covs = np.stack(
            [np.cov(zf[self.y_fit == c], rowvar=False).reshape(d, d) for c in range(C)]
        )
        pooled = np.tensordot(prior, class_covs, axes=1)
        means, covs, log_w = [], [], []
        for c in range(C):
            zc = zf[self.y_fit == c]
            k = cfg.components
            if k > 1 and len(zc) >= k * (d + 2):
                labels = KMeans(k, n_init=3, random_state=cfg.seed).fit_predict(zc)
            else:
                labels = np.arange(len(zc)) % k  # too few rows to cluster: equal copies
            for j in range(k):
                zj = zc[labels == j]
                if len(zj) < d + 2 or k == 1 or len(zc) < k * (d + 2):
                    zj = zc
                means.append(zj.mean(0))
                covs.append(np.cov(zj, rowvar=False).reshape(d, d))
                log_w.append(np.log(prior[c]) + np.log(max((labels == j).mean(), 1e-12)))
        means, covs = np.stack(means), np.stack(covs)
        covs = (1 - cfg.rda_gamma) * covs + cfg.rda_gamma * pooled
        covs = (1 - cfg.shrinkage) * covs + cfg.shrinkage * np.eye(d)
        # Validation rows padded to a power of two (label −1, zero rows) so that datasets of
        # different lengths share compiled programs.
        n_val = len(zv)
        n_pad = max(64, 1 << (n_val - 1).bit_length()) - n_val
        x = np.concatenate([zv, np.zeros((n_pad, d))])
        z = x[None, :, :] - means[:, None, :]  # (G, n_val, d)
        y_val = np.concatenate([self.y_val, np.full(n_pad, -1)])
        # Upper triangle of x xᵀ per row (off-diagonal doubled), then x: the quadratic and
        # linear forms of a whole batch of masks become one GEMM. Skipped when it would not fit
        # comfortably in memory.
        iu0, iu1 = np.triu_indices(d)
        small = len(x) * len(iu0) <= 32_000_000
        x_outer = (
            np.concatenate([x[:, iu0] * x[:, iu1] * np.where(iu0 == iu1, 1.0, 2.0), x], axis=1)
            if small
            else np.zeros((len(x), 0))
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = np.corrcoef(self.X_fit.astype(np.float64), rowvar=False).reshape(d, d)
        corr = np.nan_to_num(np.abs(corr), nan=0.0)
        np.fill_diagonal(corr, 1.0)
        f32 = lambda a: jnp.asarray(a, dtype=jnp.float32)  # noqa: E731
        return ProxyModel(
            means=f32(means),
            covs=f32(covs),
            log_prior=f32(np.array(log_w)),
            x_outer=f32(x_outer),
            x_val=f32(x),
            z_val=f32(z),
            y_val=jnp.asarray(y_val, dtype=jnp.int32),
            abs_corr=f32(corr),
            n_classes=C,
        )

    # ------------------------------------------------------------------ scoring

    def proxy(self, masks, params: RewardParams | None = None, with_soft: bool = False) -> dict:
        """Score (B, d) masks on host, in chunks of ``PROXY_CHUNK`` (the last one padded): one
        compiled program serves calls of every size, and a subset's reward does not depend on
        the call it came in. ``with_soft``: compute the soft accuracy even where the map does
        not read it."""
        masks = _check_masks(masks, self.n_features)
        n = len(masks)
        padded = np.zeros((-(-max(n, 1) // PROXY_CHUNK) * PROXY_CHUNK, self.n_features), bool)
        padded[:n] = masks
        params = params or self.params
        parts = [
            evaluate_jit(params, jnp.asarray(chunk), with_soft=with_soft)
            for chunk in np.split(padded, len(padded) // PROXY_CHUNK)
        ]
        return {k: np.concatenate([np.asarray(p[k]) for p in parts])[:n] for k in parts[0]}

    def rf_cached(self, mask) -> bool:
        """Whether the RF judge has already scored this (d,) bool subset."""
        return bitmask.key_of(bitmask.pack_np(np.asarray(mask, bool))) in self.rf_cache

    def rf_scored_masks(self) -> np.ndarray:
        """(S, d) bool: every subset the RF judge has scored so far, in scoring order."""
        d = self.n_features
        rows = [bitmask.unpack_np(np.frombuffer(k, np.uint32), d) for k in self.rf_cache]
        return np.array(rows, dtype=bool).reshape(len(rows), d)

    def rf_metrics(self, masks, second_forest: bool = False) -> np.ndarray:
        """(S, 4) RandomForest(100) metrics on the held-out reward rows, cached by bitmask;
        ``second_forest``: by the same forest with seed + 1 (its own cache)."""
        masks = _check_masks(masks, self.n_features)
        cache = self.rf_second_cache if second_forest else self.rf_cache
        out = np.empty((len(masks), 4))
        for i, m in enumerate(masks):
            key = bitmask.key_of(bitmask.pack_np(m))
            if key not in cache:
                t0 = time.perf_counter()
                cache[key] = self._rf_one(m, self.config.seed + int(second_forest))
                self.rf_seconds += time.perf_counter() - t0
            out[i] = cache[key]
        return out

    def _forest(self, trees: int, forest_seed: int) -> RandomForestClassifier:
        # warm_start: a forest grown to more trees later equals one fitted with them at once
        # (sklearn draws the tree seeds in the same order), so a screen's trees are reused.
        return RandomForestClassifier(
            n_estimators=trees, random_state=forest_seed, n_jobs=-1, warm_start=True
        )

    def _grow(self, rf: RandomForestClassifier, m, trees: int) -> np.ndarray:
        """Grow ``rf`` to ``trees`` trees on the judge's fit rows; its held-out metrics."""
        done = len(getattr(rf, "estimators_", ()))
        rf.set_params(n_estimators=trees)
        rf.fit(self.X_rf_fit[:, m], self.y_rf_fit)
        self.rf_trees_grown += trees - done
        self.rf_forest_fits += 1
        pred = rf.predict(self.X_rf_val[:, m])
        return classification_metrics_np(self.y_rf_val, pred, self.n_classes)

    def _rf_one(self, m, forest_seed: int) -> np.ndarray:
        if not m.any():
            pred = np.full(len(self.y_rf_val), np.bincount(self.y_fit).argmax())
            return classification_metrics_np(self.y_rf_val, pred, self.n_classes)
        partial = None
        if forest_seed == self.config.seed:
            partial = self._partial_forests.pop(bitmask.key_of(bitmask.pack_np(m)), None)
        rf = partial[1] if partial else self._forest(self.config.rf_trees, forest_seed)
        return self._grow(rf, m, self.config.rf_trees)

    # Partial forests kept for a later full verdict (~1.4 MB each at 10 trees on the robot data).
    KEEP_PARTIAL = 8

    def rf_screen(self, masks, trees: int) -> np.ndarray:
        """(S,) rewards by the judge's first ``trees`` trees: the same forest cut short, so a
        cheap and noisier ranking of subsets for the full judge to decide among (robot data,
        the 113 flips and swaps of a 5-feature subset: Spearman with the full judge 0.87 at 10
        of 100 trees, 0.94 at 20, at 0.15× and 0.24× of its time; the calibrated proxy: 0.68).
        Cached; the best ``KEEP_PARTIAL`` forests are kept and grown by a later
        ``rf_metrics`` call."""
        masks = _check_masks(masks, self.n_features)
        if trees >= self.config.rf_trees:
            return self.rf_reward(masks)["reward"]
        out = np.empty(len(masks))
        for i, m in enumerate(masks):
            key = bitmask.key_of(bitmask.pack_np(m))
            if (trees, key) not in self.rf_screen_cache:
                t0 = time.perf_counter()
                if m.any():
                    rf = self._forest(trees, self.config.seed)
                    metrics = self._grow(rf, m, trees)
                else:
                    metrics, rf = self._rf_one(m, self.config.seed), None
                r = float(self.compose_metrics(metrics[None], m[None])["reward"][0])
                self.rf_seconds += time.perf_counter() - t0
                self.rf_screen_cache[trees, key] = r
                if rf is not None:
                    self._keep_partial(key, r, rf)
            out[i] = self.rf_screen_cache[trees, key]
        return out

    def _keep_partial(self, key: bytes, screen: float, rf) -> None:
        self._partial_forests[key] = (screen, rf)
        if len(self._partial_forests) > self.KEEP_PARTIAL:
            worst = min(self._partial_forests, key=lambda k: self._partial_forests[k][0])
            del self._partial_forests[worst]

    def rf_reward(self, masks, second_forest: bool = False) -> dict:
        """The RF judge's composite reward, same weights and penalties as the proxy's."""
        masks = _check_masks(masks, self.n_features)
        return self.compose_metrics(self.rf_metrics(masks, second_forest), masks)

    def rf_reward_other_forests(self, masks, forests: int) -> np.ndarray:
        """(forests, S) RF rewards by the judge with forest seeds + 1 … + ``forests`` on the
        same rows (uncached, beyond the second forest's): how much of a gap between two
        subsets is one forest's chance, for reports."""
        masks = _check_masks(masks, self.n_features)
        out = []
        for k in range(1, forests + 1):
            if k == 1:
                metrics = self.rf_metrics(masks, second_forest=True)
            else:
                metrics = np.stack([self._rf_one(m, self.config.seed + k) for m in masks])
            out.append(self.compose_metrics(metrics, masks)["reward"])
        return np.stack(out)

    def compose_metrics(self, metrics, masks) -> dict:
        """The composite reward of (S, 4) classifier metrics for the (S, d) bool ``masks``:
        the judge's, or a forest's measured on other rows (the test split, in reports), with
        the same weights and the same correlation penalty (fit rows' correlations)."""
        w = np.asarray(self.weights.metric_weights)
        cls = metrics @ w
        m = masks.astype(np.float64)
        n = m.sum(-1)
        abs_corr = np.asarray(self.params.proxy.abs_corr, np.float64)
        pair_sum = np.einsum("bi,ij,bj->b", m, abs_corr, m) - n
        corr = np.where(n >= 2, pair_sum / np.maximum(n * (n - 1), 1.0), 0.0)
        w = self.weights
        reward = (
            float(w.lambda_cls) * cls
            - float(w.lambda_count) * float(w.count_penalty) * n
            - float(w.lambda_corr) * float(w.corr_penalty) * corr
        )
        return {
            "reward": reward,
            "classification": cls,
            "metrics": metrics,
            "n_features": n,
            "correlation": corr,
        }

    # ------------------------------------------------------------------ calibration

    def fit_calibration(
        self, masks, params: RewardParams | None = None, capacity: int | None = None
    ) -> tuple[RewardParams, dict]:
        """Fit the proxy→RF map on ``masks`` (RF-scored, cached); return new params and agreement.

        ``before`` is the current map on these masks (out of sample for it); ``after`` is the
        refitted map on the same masks (in sample). ``capacity``: GP rows of the new map
        (default the config's; another value changes the map's shapes, so programs that take
        it compile once more).
        """
        params = params or self.params
        masks = _check_masks(masks, self.n_features)
        rf = self.rf_reward(masks)
        before = self.proxy(masks, params)
        cal, fit_info = calibration.fit(
            before["raw_classification"],
            masks,
            rf["classification"],
            capacity=capacity or self.config.calibration_capacity,
            seed=self.config.seed,
            soft=before["soft_accuracy"] if params.soft_map else None,
        )
        new_params = params.replace(calibration=cal)
        after = self.proxy(masks, new_params)
        stats_ = {
            "n_subsets": int(len(masks)),
            **fit_info,
            **{f"before_{k}": v for k, v in agreement(before["reward"], rf["reward"]).items()},
            **{f"after_{k}": v for k, v in agreement(after["reward"], rf["reward"]).items()},
        }
        return new_params, stats_


def agreement(proxy_reward, rf_reward) -> dict:
    """Spearman rank correlation and mean absolute error between two reward vectors."""
    p, r = np.asarray(proxy_reward, np.float64), np.asarray(rf_reward, np.float64)
    rho = (
        stats.spearmanr(p, r).statistic
        if len(p) > 2 and p.std() > 0 and r.std() > 0
        else float("nan")
    )
    return {"spearman": float(rho), "mae": float(np.abs(p - r).mean())}
