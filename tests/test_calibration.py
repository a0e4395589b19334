"""The proxy→RF calibration map: against scikit-learn's isotonic and GP references, its jitted
and host forms, and its fixed shapes."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, RationalQuadratic, WhiteKernel

from jaxsel.reward import calibration as C
from jaxsel.reward import calibration_fit as CF


def synthetic(s=120, d=12, seed=0):
    """RF-like targets: a monotone function of the raw score, a saturating size curve, and
    an effect of two features the raw score does not see."""
    rng = np.random.default_rng(seed)
    masks = rng.random((s, d)) < rng.uniform(0.1, 0.9, (s, 1))
    raw = rng.uniform(0.3, 0.6, s)
    n = masks.sum(1)
    target = 0.8 * raw + 0.3 * (1 - np.exp(-n / 3)) + 0.05 * (masks[:, 0] & masks[:, 1])
    return raw, masks, target


def test_identity_returns_the_raw_score():
    cal = C.Calibration.identity(7, capacity=16)
    raw = jnp.linspace(0.0, 1.0, 5)
    m = jnp.zeros((5, 7)).at[:, :3].set(1.0)
    np.testing.assert_allclose(C.apply(cal, raw, m), raw, atol=1e-6)


def test_knot_interp_gives_jnp_interps_floats():
    """The map's own interpolation equals ``jnp.interp`` bit for bit (and numpy's to float32
    rounding, but at a repeated knot): inside, outside and on the knots."""
    rng = np.random.default_rng(0)
    for n in (2, 16, 24):
        xp = np.sort(rng.random(n)).astype(np.float32)
        xp[n // 2] = xp[n // 2 - 1]
        fp = rng.random(n).astype(np.float32)
        x = np.concatenate([rng.uniform(-0.2, 1.2, 2000), xp]).astype(np.float32)
        got = np.asarray(jax.jit(C.knot_interp)(x, jnp.asarray(xp), jnp.asarray(fp)))
        np.testing.assert_array_equal(got, np.asarray(jnp.interp(x, xp, fp)))
        off = x != xp[n // 2]  # at a repeated knot numpy takes the other side's value
        np.testing.assert_allclose(got[off], np.interp(x, xp, fp)[off], atol=1e-6)


def test_fit_matches_the_sklearn_gp_on_the_backfit_residual():
    raw, masks, target = synthetic()
    cal, info = CF.fit(raw, masks, target, capacity=128)
    iso_raw, iso_n = CF.backfit(raw, masks.sum(1), target)
    residual = target - iso_raw.predict(raw) - iso_n.predict(masks.sum(1))
    kernel = ConstantKernel(info["gp_amplitude"], "fixed") * RationalQuadratic(
        info["gp_length_scale"], info["gp_power"], "fixed", "fixed"
    ) + WhiteKernel(info["gp_noise"], "fixed")
    gp = GaussianProcessRegressor(kernel, normalize_y=True, optimizer=None)
    gp.fit(masks.astype(float), residual)
    new = np.random.default_rng(9).random((40, masks.shape[1])) < 0.5
    no_curves = cal.replace(
        knots_y=jnp.zeros_like(cal.knots_y), count_y=jnp.zeros_like(cal.count_y)
    )
    ours = C.apply(no_curves, jnp.zeros(40), jnp.asarray(new, jnp.float32))
    np.testing.assert_allclose(ours, gp.predict(new.astype(float)), atol=2e-4)
    np.testing.assert_allclose(
        np.asarray(cal.count_y), iso_n.predict(np.asarray(cal.count_x)), atol=1e-6
    )


def test_fit_reads_only_the_gps_public_attributes(monkeypatch):
    """The map is built from ``alpha_`` and the fitted kernel's parameters alone: a GP whose
    private normalization attributes are gone (as a scikit-learn release may rename them)
    gives the same map."""

    class PublicOnly(GaussianProcessRegressor):
        def fit(self, X, y):
            super().fit(X, y)
            for name in [a for a in vars(self) if a.startswith("_")]:
                delattr(self, name)
            return self

    raw, masks, target = synthetic()
    want, _ = CF.fit(raw, masks, target, capacity=128)
    monkeypatch.setattr(CF, "GaussianProcessRegressor", PublicOnly)
    got, info = CF.fit(raw, masks, target, capacity=128)
    assert info["gp_rows"] > 0
    for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(want), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_fitted_map_tracks_the_target_and_jax_equals_numpy():
    raw, masks, target = synthetic()
    cal, _ = CF.fit(raw, masks, target, capacity=128)
    m = jnp.asarray(masks, jnp.float32)
    ours = np.asarray(C.apply(cal, jnp.asarray(raw, jnp.float32), m))
    np.testing.assert_allclose(ours, C.apply_np(cal, raw, masks), atol=1e-4)
    assert np.abs(ours - target).mean() < 0.25 * np.abs(raw - target).mean()
    # the pair effect the raw score cannot see is recovered on fresh masks
    raw2, masks2, target2 = synthetic(seed=1)
    pred = C.apply_np(cal, raw2, masks2)
    both = masks2[:, 0] & masks2[:, 1]
    excess = pred - (target2 - 0.05 * both)  # over the target without the pair effect
    gap = excess[both].mean() - excess[~both].mean()  # 0.05 if fully learned
    assert gap > 0.02


def test_refits_keep_shapes_so_a_jitted_reward_does_not_recompile():
    raw, masks, target = synthetic()
    traces = []  # the body runs once per trace: a second entry would be a recompile

    def apply(cal, r, m):
        traces.append(1)
        return C.apply(cal, r, m)

    f = jax.jit(apply)
    m = jnp.asarray(masks, jnp.float32)
    r = jnp.asarray(raw, jnp.float32)
    f(C.Calibration.identity(masks.shape[1], 128), r, m)
    for s in (12, 60, 120):
        f(CF.fit(raw[:s], masks[:s], target[:s], capacity=128)[0], r, m)
    assert len(traces) == 1


def test_over_capacity_keeps_the_best_half_and_is_seeded():
    raw, masks, target = synthetic(s=200)
    a, info = CF.fit(raw, masks, target, capacity=64, seed=3)
    b, _ = CF.fit(raw, masks, target, capacity=64, seed=3)
    assert info["gp_rows"] == 64
    np.testing.assert_array_equal(np.asarray(a.gp_masks), np.asarray(b.gp_masks))
    top = masks[np.argsort(-target)[:32]]
    kept = {row.tobytes() for row in np.asarray(a.gp_masks, bool)}
    assert all(row.tobytes() in kept for row in top)


def test_scores_outside_the_fitted_range_keep_their_order():
    """Fitted on a narrow band of visited scores, the map must still rank the rest (a clamp
    made them all equal and training collapsed onto 2–3 features)."""
    rng = np.random.default_rng(4)
    masks = rng.random((6, 10)) < 0.5
    raw = np.linspace(0.50, 0.55, 6)
    cal, _ = CF.fit(raw, masks, raw + 0.1)
    out = C.apply_np(cal, np.array([0.2, 0.3, 0.4, 0.7, 0.8]), np.zeros((5, 10), bool))
    np.testing.assert_allclose(np.diff(out)[[0, 1, 3]], 0.1, atol=1e-4)  # slope 1 outside
    assert out[2] < out[3]


def test_the_fitted_map_reads_soft_accuracy_from_enough_subsets():
    raw, masks, target = synthetic()
    soft = 0.5 * raw + 0.2  # another score, on another scale
    few, _ = CF.fit(raw[:12], masks[:12], target[:12], soft=soft[:12])
    many, info = CF.fit(raw, masks, target, capacity=128, soft=soft)
    assert float(few.reads_soft) == 0.0 and float(many.reads_soft) == 1.0
    assert info["map_input"] == "soft"
    m = jnp.asarray(masks, jnp.float32)
    # the soft map applied to soft accuracies = the same fit on them as its input
    same, _ = CF.fit(soft, masks, target, capacity=128)
    np.testing.assert_allclose(
        C.apply(many, jnp.asarray(raw, jnp.float32), m, jnp.asarray(soft, jnp.float32)),
        C.apply(same, jnp.asarray(soft, jnp.float32), m),
        atol=1e-5,
    )
    np.testing.assert_allclose(
        C.apply_np(many, raw, masks, soft), C.apply_np(same, soft, masks), atol=1e-5
    )
    with pytest.raises(ValueError, match="soft"):
        C.apply_np(many, raw, masks)
