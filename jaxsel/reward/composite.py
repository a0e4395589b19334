"""The composite reward of paper §3.3.2 on the proxy's held-out metrics, calibrated:

R(F) = λ1·(w1·acc + w2·prec + w3·rec + w4·F1) − λ2·λ·n − λ3·α·mean_{i≠j}|corr(x_i, x_j)|

(n: the features, or the feature groups, ``RewardParams.count_weights``.)

Empty subset: no features means the classifier can only predict the training prior, so R(∅)
is the composite score of the majority-class predictor (count and correlation terms are 0).
The proxy reproduces this exactly (all quadratic forms vanish), and so does the RF judge.

The calibration map (``jaxsel.reward.calibration``) lives in ``RewardParams`` as arrays of
fixed shape, so a refitted one swaps in without recompiling.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from jaxsel import bitmask
from jaxsel.reward import calibration
from jaxsel.reward.calibration import Calibration
from jaxsel.reward.proxy import ProxyModel, metrics_of_scores, proxy_metrics
from jaxsel.reward.weights import RewardWeights

jax.tree_util.register_dataclass(
    RewardWeights,
    data_fields=[f.name for f in dataclasses.fields(RewardWeights)],
    meta_fields=[],
)


class RewardParams(struct.PyTreeNode):
    weights: RewardWeights
    proxy: ProxyModel
    calibration: Calibration
    # Static (``RewardConfig.soft_map``): whether every reward also computes the proxy's soft
    # accuracy, for a map fitted on enough subsets to read (``calibration_fit.MIN_SOFT_ROWS``).
    soft_map: bool = struct.field(pytree_node=False, default=False)
    # (d,) each feature's share of the size the count penalty counts: 1/|group| where it
    # counts feature groups (``FeatureGroups.count_weights``); None: every feature counts 1.
    count_weights: jnp.ndarray | None = None

    @property
    def n_features(self) -> int:
        return self.proxy.means.shape[-1]


def correlation_term(abs_corr, m, xp=jnp):
    """The mean |corr| over the pairs of each (B, d) mask's features (0 below two), by ``xp``
    (``jax.numpy`` here, ``numpy`` for the host's twin, ``Reward.compose_metrics``)."""
    n = m.sum(-1)
    s = xp.einsum("bi,ij,bj->b", m, abs_corr, m) - n
    return xp.where(n >= 2, s / xp.maximum(n * (n - 1), 1.0), 0.0)


def compose(weights: RewardWeights, cls_score, n, corr):
    """The paper's reward: λ1·score − λ2·λ·size − λ3·α·mean |corr|; for JAX and NumPy
    arrays alike (the host's twin passes its weights as floats)."""
    return (
        weights.lambda_cls * cls_score
        - weights.lambda_count * weights.count_penalty * n
        - weights.lambda_corr * weights.corr_penalty * corr
    )


def evaluate(params: RewardParams, masks, with_soft: bool = False):
    """Score a batch of (B, d) masks (bool or float). Returns a dict of (B,) arrays; its
    ``soft_accuracy`` is NaN unless ``params.soft_map`` or ``with_soft`` (static) asks for it."""
    m = jnp.asarray(masks, dtype=jnp.float32)
    metrics, soft = proxy_metrics(params.proxy, m, with_soft or params.soft_map)
    return score_metrics(params, metrics, soft, m)


def score_class_scores(params: RewardParams, s, m):
    """The composite reward of (C, B, n_val) class log-scores for the (B, d) float masks."""
    metrics, soft = metrics_of_scores(params.proxy, s, params.soft_map)
    return score_metrics(params, metrics, soft, m)


def score_metrics(params: RewardParams, metrics, soft, m):
    """The composite reward of (B, 4) held-out metrics and (B,) soft accuracy for the (B, d)
    float masks ``m``."""
    raw_cls = metrics @ params.weights.metric_weights
    cls = calibration.apply(params.calibration, raw_cls, m, soft)
    n = m.sum(-1)
    counted = n if params.count_weights is None else m @ params.count_weights
    corr = correlation_term(params.proxy.abs_corr, m)
    return {
        "reward": compose(params.weights, cls, counted, corr),
        "classification": cls,
        "raw_classification": raw_cls,
        "soft_accuracy": soft,
        "metrics": metrics,
        "n_features": n,
        "correlation": corr,
    }


evaluate_jit = jax.jit(evaluate, static_argnames="with_soft")
# Host calls' batch. Power-of-two buckets compiled a program per size (~2 s each on the robot


def reward_of_subset(params: RewardParams, words):
    m = bitmask.unpack(words, params.n_features)[None]
    return evaluate(params, m)["reward"][0]


@jax.custom_batching.custom_vmap
def reward_of_words(params: RewardParams, words):
    """Calibrated reward of one packed subset by the batch proxy (the env's steps use the
    rank-1 path of ``jaxsel.reward.incremental`` instead; this is for subsets without a parent).

    Under ``vmap`` over subsets it scores the whole batch with one chunked ``evaluate`` call
    (cache-sized chunks, batch-last sweeps): measured once at 1024 subsets, 30.6k subsets/s
    against 21.3k for the vmapped one-subset program."""
    return reward_of_subset(params, words)


@reward_of_words.def_vmap
def _reward_of_words_vmap(axis_size, in_batched, params, words):
    params_batched, words_batched = in_batched
    if any(jax.tree_util.tree_leaves(params_batched)):  # per-agent reward params: plain vmap
        axes = jax.tree_util.tree_map(lambda b: 0 if b else None, params_batched)
        out = jax.vmap(reward_of_subset, in_axes=(axes, 0 if words_batched else None))(
            params, words
        )
        return out, True
    if not words_batched:
        return reward_of_subset(params, words), False
    masks = jax.vmap(bitmask.unpack, in_axes=(0, None))(words, params.n_features)
    return evaluate(params, masks)["reward"], True
