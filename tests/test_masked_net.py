"""The masked-input network: its metrics against scikit-learn's, a three-column parity that
no single column or pair reveals, one-line errors for bad settings, and the reward that fits
its calibration map to the network."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.metrics import accuracy_score, f1_score, precision_score, recall_score

from jaxsel import bitmask, data
from jaxsel.errors import JaxselError
from jaxsel.reward.calibrate import calibrate, visited_masks
from jaxsel.reward.config import RewardConfig
from jaxsel.reward.host import Reward
from jaxsel.reward.masked_net import MaskedNetConfig, fit_masked_net, net_logits, net_metrics

from .conftest import xor_table

SMALL = MaskedNetConfig(hidden=(64, 64), steps=1500, batch=256, learning_rate=3e-3)


def parity_table(n: int, seed: int):
    """y = parity of the signs of columns 0, 1, 2; columns 3..7 are noise."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2, (n, 3))
    X = np.concatenate(
        [(2 * bits - 1) + 0.2 * rng.standard_normal((n, 3)), rng.standard_normal((n, 5))], axis=1
    )
    return X.astype(np.float32), bits.sum(1) % 2


@pytest.fixture(scope="module")
def parity_net():
    X, y = parity_table(3000, 0)
    Xv, yv = parity_table(600, 1)
    net, losses = fit_masked_net(X, y, Xv, yv, 2, SMALL)
    return net, losses, Xv, yv


def _mask(cols, d=8):
    m = np.zeros(d, bool)
    m[list(cols)] = True
    return m


def test_metrics_are_scikit_learns_of_its_predictions(parity_net):
    net, _, _, yv = parity_net
    masks = np.stack([_mask(c) for c in ([0, 1, 2], [0, 3], [4, 5, 6, 7], [])])
    pred = np.asarray(jnp.argmax(net_logits(net, jnp.asarray(masks, jnp.float32)), -1))
    got = np.asarray(net_metrics(net, jnp.asarray(masks)))
    for p, row in zip(pred, got, strict=True):
        want = [
            accuracy_score(yv, p),
            precision_score(yv, p, average="macro", zero_division=0),
            recall_score(yv, p, average="macro", zero_division=0),
            f1_score(yv, p, average="macro", zero_division=0),
        ]
        np.testing.assert_allclose(row, want, atol=1e-6)


def test_one_network_scores_the_parity_subset_and_only_it(parity_net):
    net, losses, _, _ = parity_net
    assert losses[-100:].mean() < losses[:100].mean()
    f1 = lambda cols: float(net_metrics(net, jnp.asarray(_mask(cols)[None]))[0, 3])  # noqa: E731
    assert f1([0, 1, 2]) > 0.8
    assert f1([0, 1, 2, 5]) > 0.75  # a noise column added does not hide it
    for part in ([0, 1], [1, 2], [0], [3, 4, 5, 6, 7]):
        assert f1(part) < 0.65, part


@pytest.mark.parametrize(
    "bad, message",
    [
        (dict(hidden=()), "masked_net.hidden"),
        (dict(steps=0), "masked_net.steps"),
        (dict(batch=2.5), "masked_net.batch"),
        (dict(max_rate=0.0), "masked_net.max_rate"),
    ],
)
def test_bad_settings_are_refused_in_one_line(bad, message):
    with pytest.raises(JaxselError, match=message):
        MaskedNetConfig(**bad).validate()


def test_a_reward_with_a_teacher_fits_its_map_to_the_network_not_the_forest():
    X, y = xor_table(600)
    rw = Reward(
        data.from_arrays(X, y, block_rows=20, seed=0),
        config=RewardConfig(teacher="masked_net", teacher_steps=300, teacher_subsets=6),
    )
    masks = np.array([[(i >> j) & 1 for j in range(4)] for i in range(16)], bool)
    teacher = rw.teacher_reward(masks)["reward"]
    rw.teacher_reward(masks[:3])
    assert len(rw.teacher_cache) == 16  # cached by subset
    params, _ = rw.fit_calibration(masks, target="teacher")
    raw = rw.proxy(masks)["reward"]
    fitted = rw.proxy(masks, params)["reward"]
    assert np.abs(fitted - teacher).mean() < 0.5 * np.abs(raw - teacher).mean()

    # The run's calibration step: new visited subsets (at most teacher_subsets of them, and
    # the best ones) scored by the network, the map refitted to it; no forest is grown.
    rw.teacher_cache.clear()
    words = bitmask.pack_np(masks)
    visited = {"words": np.stack([words, words]), "done": np.ones((2, 16), bool)}
    d = rw.n_features
    best = bitmask.unpack_np(words[-1:], d)
    info = calibrate(rw, visited_masks(visited, d), best, count=5, rng=np.random.default_rng(0))
    assert info["target"] == "teacher" and info["n_subsets"] == len(rw.teacher_cache)
    assert len(rw.teacher_cache) in (6, 7) and bitmask.key_of(words[-1]) in rw.teacher_cache
    assert not rw.judge.cache and rw.judge.forest_fits == 0
