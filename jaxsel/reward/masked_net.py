"""A masked-input network: one classifier for every feature subset.

Trained once on random masks, it reads (x ⊙ m, m) and predicts the class, so the held-out
metrics of any subset cost one forward pass and no refit (the amortized subset surrogate of
the Shapley-value and dynamic-feature-selection literature). Unlike the RDA proxy's Gaussian
class models it can represent interactions of any order (a parity of three columns).
"""

from __future__ import annotations

import dataclasses
import functools

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct
from sklearn.preprocessing import QuantileTransformer

from jaxsel.errors import JaxselError
from jaxsel.reward.metrics import classification_metrics


@dataclasses.dataclass(frozen=True)
class MaskedNetConfig:
    """Architecture and training of the masked network (static: a change recompiles)."""

    hidden: tuple[int, ...] = (256, 256, 128)
    steps: int = 3000
    batch: int = 512
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    # Each training row's mask keeps every feature with one rate, drawn log-uniform between
    # 1/d and max_rate: wide tables see small subsets as often as the narrow ones do.
    max_rate: float = 0.6
    seed: int = 0

    def validate(self) -> MaskedNetConfig:
        if not self.hidden or any(not isinstance(h, int) or h < 1 for h in self.hidden):
            raise JaxselError(f"masked_net.hidden must be positive integers, got {self.hidden!r}")
        for name in ("steps", "batch"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise JaxselError(f"masked_net.{name} must be a positive integer, got {v!r}")
        if not 0 < self.max_rate <= 1:
            raise JaxselError(f"masked_net.max_rate must lie in (0, 1], got {self.max_rate}")
        return self


class MaskedMLP(nn.Module):
    hidden: tuple[int, ...]
    n_classes: int

    @nn.compact
    def __call__(self, x, m):
        h = jnp.concatenate([x * m, jnp.broadcast_to(m, x.shape)], axis=-1)
        for width in self.hidden:
            h = nn.gelu(nn.Dense(width)(h))
        return nn.Dense(self.n_classes)(h)


class MaskedNet(struct.PyTreeNode):
    """The trained network and the held-out rows it scores subsets on."""

    params: dict
    x_val: jnp.ndarray  # (n_val, d) rank-Gaussianized
    y_val: jnp.ndarray  # (n_val,) int32
    hidden: tuple[int, ...] = struct.field(pytree_node=False, default=(256, 256, 128))
    n_classes: int = struct.field(pytree_node=False, default=2)

    @property
    def n_features(self) -> int:
        return self.x_val.shape[-1]


def _random_masks(key, n: int, d: int, max_rate: float):
    k_rate, k_draw = jax.random.split(key)
    lo, hi = np.log(1.0 / d), np.log(max(max_rate, 1.0 / d))
    rate = jnp.exp(jax.random.uniform(k_rate, (n, 1), minval=lo, maxval=hi))
    return (jax.random.uniform(k_draw, (n, d)) < rate).astype(jnp.float32)


@functools.partial(jax.jit, static_argnames=("config", "n_classes"))
def _train(x, y, config: MaskedNetConfig, n_classes: int):
    """``config.steps`` AdamW steps on minibatches of rows, each row under its own mask."""
    model = MaskedMLP(config.hidden, n_classes)
    key = jax.random.PRNGKey(config.seed)
    key, k_init = jax.random.split(key)
    d = x.shape[1]
    params = model.init(k_init, x[:1], jnp.ones((1, d)))
    tx = optax.adamw(config.learning_rate, weight_decay=config.weight_decay)

    def loss_fn(p, xb, mb, yb):
        logits = model.apply(p, xb, mb)
        return optax.softmax_cross_entropy_with_integer_labels(logits, yb).mean()

    def step(carry, k):
        p, opt_state = carry
        k_rows, k_mask = jax.random.split(k)
        rows = jax.random.randint(k_rows, (config.batch,), 0, x.shape[0])
        mb = _random_masks(k_mask, config.batch, d, config.max_rate)
        loss, grads = jax.value_and_grad(loss_fn)(p, x[rows], mb, y[rows])
        updates, opt_state = tx.update(grads, opt_state, p)
        return (optax.apply_updates(p, updates), opt_state), loss

    (params, _), losses = jax.lax.scan(
        step, (params, tx.init(params)), jax.random.split(key, config.steps)
    )
    return params, losses


def fit_masked_net(
    X_fit, y_fit, X_val, y_val, n_classes: int, config: MaskedNetConfig | None = None
) -> tuple[MaskedNet, np.ndarray]:
    """Train on the fit rows (rank-Gaussianized by a quantile transform fitted on them, as the
    proxy's are); returns the network with the held-out rows it scores on, and the loss per
    step."""
    config = (config or MaskedNetConfig()).validate()
    qt = QuantileTransformer(
        n_quantiles=min(1000, len(X_fit)), output_distribution="normal", random_state=config.seed
    )
    zf = qt.fit_transform(np.asarray(X_fit, np.float64)).astype(np.float32)
    zv = qt.transform(np.asarray(X_val, np.float64)).astype(np.float32)
    params, losses = _train(
        jnp.asarray(zf), jnp.asarray(y_fit, jnp.int32), config=config, n_classes=n_classes
    )
    net = MaskedNet(
        params=params,
        x_val=jnp.asarray(zv),
        y_val=jnp.asarray(y_val, jnp.int32),
        hidden=config.hidden,
        n_classes=n_classes,
    )
    return net, np.asarray(losses)


def net_logits(net: MaskedNet, masks):
    """(B, d) float masks → (B, n_val, C) logits on the held-out rows."""
    model = MaskedMLP(net.hidden, net.n_classes)
    return jax.vmap(lambda m: model.apply(net.params, net.x_val, m[None]))(masks)


@jax.jit
def net_metrics(net: MaskedNet, masks):
    """(B, d) masks → (B, 4) held-out accuracy and macro precision / recall / F1, as the
    proxy's ``proxy_metrics`` reports them. The empty subset predicts one fixed class (the
    network's bias), as a majority predictor does."""
    pred = jnp.argmax(net_logits(net, jnp.asarray(masks, jnp.float32)), axis=-1)
    return classification_metrics(net.y_val, pred, net.n_classes)


SCORE_CHUNK = 16  # subsets per call: activations are rows × width each, one compiled shape


def score_masks(net: MaskedNet, masks) -> np.ndarray:
    """(S, d) bool masks → (S, 4) metrics on host, in fixed-size chunks (the last padded), so
    calls of every size share one compiled program."""
    masks = np.asarray(masks, bool)
    pad = np.zeros((-len(masks) % SCORE_CHUNK, masks.shape[1]), bool)
    m = np.concatenate([masks, pad])
    parts = [
        np.asarray(net_metrics(net, jnp.asarray(c))) for c in np.split(m, len(m) // SCORE_CHUNK)
    ]
    return np.concatenate(parts)[: len(masks)] if len(masks) else np.zeros((0, 4))
