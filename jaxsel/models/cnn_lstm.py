"""CNN-LSTM hazard classifier over sequences of the selected features (paper §3.4, §5.3).

A window of T consecutive slices × k chosen features passes two 1-D convolutions over time,
max pooling, an LSTM and a dense layer to class logits. Training is a jitted epoch (a scan
over shuffled minibatches, optax AdamW) in a Python loop with early stopping on the macro
F-score of a block-held-out part of the training split; the best weights are kept (and
written as an orbax checkpoint when asked). Everything is a function of the seed.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from sklearn.metrics import accuracy_score, confusion_matrix, f1_score

from jaxsel.data import Dataset, block_split
from jaxsel.errors import JaxselError
from jaxsel.initializers import orthogonal
from jaxsel.io.atomic import write_json
from jaxsel.models import sequences

CLASSIFIER_FILE = "classifier.json"


@dataclasses.dataclass(frozen=True)
class ClassifierConfig:
    """Architecture and training of the CNN-LSTM (static: a change recompiles)."""

    seq_len: int = 8  # slices per window (8 × 32 samples = 2.56 s at 100 Hz)
    conv_features: int = 32
    kernel_size: int = 3
    lstm_hidden: int = 32
    dense: int = 32
    batch_size: int = 256
    lr: float = 2e-3
    weight_decay: float = 1e-4
    max_epochs: int = 40
    patience: int = 6  # epochs without a better validation F-score before stopping
    val_fraction: float = 0.2  # of the training blocks, for early stopping
    train_stride: int = 2  # step between training windows (1 = every window)
    seed: int = 0

    def validate(self) -> None:
        for name in ("seq_len", "conv_features", "kernel_size", "lstm_hidden", "dense"):
            if getattr(self, name) < 1:
                raise JaxselError(f"classifier {name} must be at least 1")
        if self.batch_size < 1 or self.max_epochs < 1 or self.train_stride < 1:
            raise JaxselError("classifier batch_size, max_epochs and train_stride must be ≥ 1")
        if not 0 < self.val_fraction < 1:
            raise JaxselError(f"val_fraction must lie in (0, 1), got {self.val_fraction}")
        if not self.lr > 0:
            raise JaxselError(f"classifier learning rate must be positive, got {self.lr}")


class CNNLSTM(nn.Module):
    """(B, T, k) windows → (B, n_classes) logits."""

    n_classes: int
    conv_features: int = 32
    kernel_size: int = 3
    lstm_hidden: int = 32
    dense: int = 32

    @nn.compact
    def __call__(self, x):
        h = nn.relu(nn.Conv(self.conv_features, (self.kernel_size,), padding="SAME")(x))
        h = nn.relu(nn.Conv(self.conv_features, (self.kernel_size,), padding="SAME")(h))
        if h.shape[1] >= 2:
            h = nn.max_pool(h, (2,), strides=(2,))
        # Gram–Schmidt instead of flax's QR-based orthogonal init (LAPACK; see initializers.orthogonal).
        cell = nn.OptimizedLSTMCell(self.lstm_hidden, recurrent_kernel_init=orthogonal())
        h = nn.RNN(cell, unroll=h.shape[1])(h)[:, -1]  # short: unrolled loops run faster on CPU
        h = nn.relu(nn.Dense(self.dense)(h))
        return nn.Dense(self.n_classes)(h)


def _model(config: ClassifierConfig, n_classes: int) -> CNNLSTM:
    return CNNLSTM(
        n_classes=n_classes,
        conv_features=config.conv_features,
        kernel_size=config.kernel_size,
        lstm_hidden=config.lstm_hidden,
        dense=config.dense,
    )


def _optimizer(config: ClassifierConfig):
    return optax.chain(
        optax.clip_by_global_norm(1.0), optax.adamw(config.lr, weight_decay=config.weight_decay)
    )


@functools.lru_cache(maxsize=16)
def _programs(config: ClassifierConfig, n_classes: int):
    """Jitted init, minibatch step and predict for one architecture; shapes decide compiles."""
    model = _model(config, n_classes)
    opt = _optimizer(config)

    def init(key, k):
        params = model.init(key, jnp.zeros((1, config.seq_len, k), jnp.float32))
        return params, opt.init(params)

    def loss_fn(params, xb, yb):
        logits = model.apply(params, xb)
        return optax.softmax_cross_entropy_with_integer_labels(logits, yb).mean()

    def step(params, opt_state, X, idx, y):
        loss, grads = jax.value_and_grad(loss_fn)(params, X[idx], y)
        updates, opt_state = opt.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, loss

    def predict(params, X, idx):  # idx (n_chunks, chunk, T)
        return jax.lax.map(lambda i: jnp.argmax(model.apply(params, X[i]), -1), idx)

    # One jitted minibatch step driven from Python: measured 2.6 ms a step on 2 CPU cores, where
    # the same step inside lax.scan took 12.5 ms (XLA:CPU runs the loop body far slower).
    return jax.jit(init, static_argnums=1), jax.jit(step), jax.jit(predict)


def _predict(predict, params, X, idx, chunk: int = 2048) -> np.ndarray:
    n = len(idx)
    pad = (-n) % chunk
    padded = np.concatenate([idx, np.zeros((pad, idx.shape[1]), idx.dtype)])
    out = predict(params, X, jnp.asarray(padded.reshape(-1, chunk, idx.shape[1])))
    return np.asarray(out).reshape(-1)[:n]


def fscore_report(y_true, y_pred, class_names) -> dict:
    """Macro F-score (F = 2TP/(2TP+FP+FN) per label, averaged), per-label F, accuracy, confusion."""
    labels = list(range(len(class_names)))
    per = f1_score(y_true, y_pred, labels=labels, average=None, zero_division=0)
    return {
        "macro_f": float(per.mean()),
        "per_label_f": {str(c): float(f) for c, f in zip(class_names, per, strict=True)},
        "accuracy": float(accuracy_score(y_true, y_pred)),
        "confusion": confusion_matrix(y_true, y_pred, labels=labels).tolist(),
        "n": int(len(y_true)),
    }


@dataclasses.dataclass
class FittedClassifier:
    """The best weights, the normalization they expect and the training record."""

    config: ClassifierConfig
    feature_names: tuple
    class_names: tuple
    params: dict
    mean: np.ndarray
    std: np.ndarray
    best_epoch: int
    history: list  # per epoch: train loss, validation macro F

    def predict_windows(self, X, idx) -> np.ndarray:
        """Class of each window ``idx`` (rows of ``X``, columns in ``feature_names`` order)."""
        _, _, predict = _programs(self.config, len(self.class_names))
        Xn = jnp.asarray(((X - self.mean) / self.std).astype(np.float32))
        return _predict(predict, self.params, Xn, idx)

    def evaluate(self, dataset: Dataset, side: str = "test") -> dict:
        """The F-score report on every window of one side of ``dataset``'s split."""
        ds = dataset.columns(self.feature_names)
        rows = np.flatnonzero(ds.is_test if side == "test" else ~ds.is_test)
        idx = rows[sequences.windows(ds.block[rows], self.config.seq_len)]
        if len(idx) == 0:
            raise JaxselError(f"no {side} block holds {self.config.seq_len} slices")
        pred = self.predict_windows(ds.X, idx)
        return fscore_report(ds.y[idx[:, -1]], pred, self.class_names)

    def save(self, path) -> None:
        """A folder that ``FittedClassifier.load`` reads back: the weights as an orbax
        checkpoint (``params/``, written to a temp dir and renamed by orbax) and, written last
        and atomically, ``classifier.json`` with the config, names, normalization and record."""
        import orbax.checkpoint as ocp

        path = Path(path).absolute()
        path.mkdir(parents=True, exist_ok=True)
        ckpt = ocp.StandardCheckpointer()
        ckpt.save(path / "params", self.params, force=True)
        ckpt.wait_until_finished()
        write_json(
            path / CLASSIFIER_FILE,
            {
                "config": dataclasses.asdict(self.config),
                "feature_names": list(self.feature_names),
                "class_names": list(self.class_names),
                "mean": np.asarray(self.mean, np.float64).tolist(),
                "std": np.asarray(self.std, np.float64).tolist(),
                "best_epoch": self.best_epoch,
                "history": self.history,
            },
        )

    @classmethod
    def load(cls, path) -> FittedClassifier:
        """The classifier ``save`` wrote to ``path``; a one-line error for a folder that is
        not one."""
        import orbax.checkpoint as ocp

        path = Path(path).absolute()
        try:
            meta = json.loads((path / CLASSIFIER_FILE).read_text())
            config = ClassifierConfig(**meta["config"])
            names, classes = tuple(meta["feature_names"]), tuple(meta["class_names"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise JaxselError(f"{path} holds no saved classifier ({exc})") from None
        init, _, _ = _programs(config, len(classes))
        like = jax.eval_shape(lambda: init(jax.random.PRNGKey(0), len(names))[0])
        params = ocp.StandardCheckpointer().restore(path / "params", like)
        return cls(
            config=config,
            feature_names=names,
            class_names=classes,
            params=params,
            mean=np.asarray(meta["mean"], np.float32),
            std=np.asarray(meta["std"], np.float32),
            best_epoch=int(meta["best_epoch"]),
            history=list(meta["history"]),
        )


def fit_classifier(dataset: Dataset, feature_names, config: ClassifierConfig | None = None):
    """Train the CNN-LSTM on the train split's windows of ``feature_names``; early-stop on a
    block-held-out part of it. The test split is not touched."""
    config = config or ClassifierConfig()
    return fit_classifiers(dataset, feature_names, config, seeds=(config.seed,))[0]


def _epoch(v_step, params, opt_state, data, rngs, batch_size: int):
    """One epoch of every seed's minibatches (each seed its own shuffle); the mean losses."""
    X, fit_idx, y_fit = data
    n_batches = len(fit_idx) // batch_size
    order = np.stack([r.permutation(len(fit_idx)) for r in rngs])
    order = order[:, : n_batches * batch_size].reshape(len(rngs), n_batches, -1)
    losses = []
    for b in range(n_batches):
        batch = jnp.asarray(order[:, b])
        params, opt_state, loss = v_step(params, opt_state, X, fit_idx[batch], y_fit[batch])
        losses.append(loss)
    return params, opt_state, np.asarray(jnp.stack(losses).mean(0))


def fit_classifiers(dataset: Dataset, feature_names, config: ClassifierConfig | None, seeds):
    """One CNN-LSTM per seed, trained side by side as one vmapped program.

    Each seed keeps its own early stopping: its best epoch and weights are frozen once it has
    gone ``patience`` epochs without improving; the loop ends when every seed has stopped.
    The inner validation split and the training windows are the config seed's, shared by all.
    """
    config = config or ClassifierConfig()
    config.validate()
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise JaxselError("fit_classifiers needs at least one seed")
    names = tuple(feature_names)
    if not names:
        raise JaxselError("the mask selects no features; a classifier needs at least one")
    ds = dataset.columns(names)
    fit_rows, fit_idx, val_idx = _training_windows(ds, config)
    mean = ds.X[fit_rows].mean(axis=0)
    std = ds.X[fit_rows].std(axis=0) + 1e-8
    X = jnp.asarray(((ds.X - mean) / std).astype(np.float32))
    y_fit = jnp.asarray(ds.y[fit_idx[:, -1]])
    init, step, predict = _programs(config, ds.n_classes)
    k_init = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    params, opt_state = jax.vmap(init, in_axes=(0, None))(k_init, len(names))
    v_step = jax.vmap(step, in_axes=(0, 0, None, 0, 0))
    rngs = [np.random.default_rng([s, 5]) for s in seeds]
    S = len(seeds)
    v_predict = jax.vmap(lambda p, i: predict(p, X, i), in_axes=(0, None))
    fit_idx_d = jnp.asarray(fit_idx)
    y_val = ds.y[val_idx[:, -1]]
    labels = list(range(ds.n_classes))
    best_f = np.full(S, -1.0)
    best_epoch = np.zeros(S, dtype=int)
    best_params = [None] * S
    stopped = np.zeros(S, dtype=bool)
    history = [[] for _ in range(S)]
    for e in range(1, config.max_epochs + 1):
        params, opt_state, loss = _epoch(
            v_step, params, opt_state, (X, fit_idx_d, y_fit), rngs, config.batch_size
        )
        preds = _predict_many(v_predict, params, val_idx)
        for s in np.flatnonzero(~stopped):
            val_f = float(
                f1_score(y_val, preds[s], labels=labels, average="macro", zero_division=0)
            )
            history[s].append({"epoch": e, "train_loss": float(loss[s]), "val_macro_f": val_f})
            if val_f > best_f[s]:
                best_f[s], best_epoch[s] = val_f, e
                best_params[s] = jax.tree.map(lambda a, s=s: a[s], params)
            elif e - best_epoch[s] >= config.patience:
                stopped[s] = True
        if stopped.all():
            break
    return [
        FittedClassifier(
            config=dataclasses.replace(config, seed=seed),
            feature_names=names,
            class_names=tuple(ds.class_names),
            params=best_params[s],
            mean=mean,
            std=std,
            best_epoch=int(best_epoch[s]),
            history=history[s],
        )
        for s, seed in enumerate(seeds)
    ]


def _training_windows(ds: Dataset, config: ClassifierConfig):
    """The inner block split of the train rows: fit rows, fit windows and validation windows."""
    sequences.check_length(ds, config.seq_len)
    train_rows = np.flatnonzero(~ds.is_test)
    inner = block_split(ds.y[train_rows], ds.block[train_rows], config.val_fraction, config.seed)
    fit_rows, val_rows = train_rows[~inner], train_rows[inner]
    fit_idx = fit_rows[sequences.windows(ds.block[fit_rows], config.seq_len, config.train_stride)]
    val_idx = val_rows[sequences.windows(ds.block[val_rows], config.seq_len)]
    if len(fit_idx) < config.batch_size or len(val_idx) == 0:
        raise JaxselError(
            f"too few training windows of {config.seq_len} slices ({len(fit_idx)} to fit, "
            f"{len(val_idx)} to validate, batch {config.batch_size})"
        )
    return fit_rows, fit_idx, val_idx


def _predict_many(v_predict, params, idx, chunk: int = 2048) -> np.ndarray:
    n = len(idx)
    pad = (-n) % chunk
    padded = np.concatenate([idx, np.zeros((pad, idx.shape[1]), idx.dtype)])
    out = v_predict(params, jnp.asarray(padded.reshape(-1, chunk, idx.shape[1])))
    return np.asarray(out).reshape(out.shape[0], -1)[:, :n]
