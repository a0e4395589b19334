"""PPOSelector: the scikit-learn contract, Pipeline / GridSearchCV, JSON round trip."""

from __future__ import annotations

import re

import numpy as np
import pytest
from sklearn.ensemble import RandomForestClassifier
from sklearn.model_selection import GridSearchCV
from sklearn.pipeline import make_pipeline
from sklearn.tree import DecisionTreeClassifier
from sklearn.utils.estimator_checks import estimator_checks_generator

from jaxsel import PPOSelector
from jaxsel.search.heldout import heldout_metrics

from .conftest import xor_table

FAST = dict(
    teacher="rf",  # the masked network's trial has tests of its own
    total_steps=8 * 4 * 5 * 2,
    num_envs=8,
    num_steps=4,
    hidden=(16,),
    calibrate_every=0,
    selection_starts=3,
    verify_top=2,
    polish_fits=2,
    rf_trees=10,  # the RF judge's forest: small keeps the ~45 estimator checks quick
)

# Checks expected to fail, with the reason.
EXPECTED_FAILURES: dict[str, str] = {
    "check_sample_weight_equivalence_on_dense_data": "a weight is not a repetition: the "
    "reward's rows are split by blocks and subsampled, and the forest's bootstrap draws a "
    "weighted row otherwise than its copies (its random data, with weights 0, also leaves a "
    "class no weight on the fit rows, which is refused)",
}


def xor_data(n=600):
    X, y = xor_table(n)
    rng = np.random.default_rng(3)
    return np.concatenate([X, rng.standard_normal((n, 4))], axis=1), y


# Checks that fit on data of a new shape (the proxy's programs are shaped by the rows it fits
# and scores): each compiles the training program afresh (~10-15 s on 2 cores), so they run
# with -m slow; every other check runs by default.
NEW_SHAPE_CHECKS = {
    "check_dtype_object",
    "check_estimators_dtypes",
    "check_fit_score_takes_y",
    "check_pipeline_consistency",
    "check_n_features_in_after_fitting",
    "check_estimators_overwrite_params",
    "check_fit_idempotent",
    "check_fit2d_1feature",
    "check_transformer_data_not_an_array",
    "check_dont_overwrite_parameters",
    "check_positive_only_tag_during_fit",
    "check_fit_check_is_fitted",
    "check_estimators_fit_returns_self",
    "check_estimators_nan_inf",
    "check_f_contiguous_array_estimator",
    "check_readonly_memmap_input",
    "check_n_features_in",
    "check_sample_weights_pandas_series",
    "check_sample_weights_not_an_array",
    "check_sample_weights_list",
    "check_sample_weights_shape",
    "check_sample_weights_not_overwritten",
    "check_sample_weight_equivalence_on_dense_data",
    "check_estimators_pickle",
    "check_methods_sample_order_invariance",
    "check_dict_unchanged",
    "check_transformer_preserve_dtypes",
    "check_methods_subset_invariance",
    "check_fit2d_predict1d",
}


def _check_name(check) -> str:
    return getattr(check, "func", check).__name__


def _estimator_checks():
    checks = estimator_checks_generator(
        PPOSelector(**FAST), expected_failed_checks=EXPECTED_FAILURES, mark="xfail"
    )
    for item in checks:  # an expected failure comes as a pytest.param with its xfail mark
        (estimator, check), marks = getattr(item, "values", item), list(getattr(item, "marks", ()))
        if _check_name(check) == "check_array_api_input":  # needs SCIPY_ARRAY_API; no arrays API
            continue
        if _check_name(check) in NEW_SHAPE_CHECKS:
            marks.append(pytest.mark.slow)
        yield pytest.param(estimator, check, marks=marks, id=_check_name(check))


@pytest.mark.parametrize(("estimator", "check"), list(_estimator_checks()))
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def test_selects_the_xor_pair_in_a_pipeline(capsys):
    X, y = xor_data()
    sel = PPOSelector(**{**FAST, "total_steps": 8 * 4 * 5 * 12, "rf_trees": 100, "verbose": 2})
    pipe = make_pipeline(sel, RandomForestClassifier(n_estimators=30, random_state=0)).fit(X, y)
    shown = capsys.readouterr().err  # verbose=2: the CLI's stage lines and bars
    assert re.search(r"compiling the training program … \d+\.\d s", shown), shown
    assert "chunks: 100%" in shown and "selection: 100%" in shown
    support = pipe[0].get_support()
    assert support[:2].all() and support.sum() <= 3
    assert pipe[0].transform(X).shape == (len(X), support.sum())
    assert list(pipe[0].get_feature_names_out())[:2] == ["x0", "x1"]
    doc = pipe[0].mask_document_["feature_scores"]
    want = [np.nan if doc[f"x{i}"] is None else doc[f"x{i}"] for i in range(8)]
    np.testing.assert_array_equal(pipe[0].feature_scores_, want)  # the document's, in order
    assert np.isfinite(pipe[0].feature_scores_[:2]).all()  # the agent added the pair
    assert pipe.score(X, y) > 0.9
    curve = pipe[0].mask_document_["size_curve"]  # validated against the schema on the way
    assert [p["k"] for p in curve] == sorted({p["k"] for p in curve})
    assert sum(p["best"] for p in curve) == sum(p["chosen"] for p in curve) == 1
    chosen = next(p for p in curve if p["chosen"])
    assert chosen["selected"] == [f"x{i}" for i in range(8) if support[i]]


@pytest.mark.slow  # four fits of new shapes, ~65 s on 2 cores; -m slow
def test_grid_search_over_lr():
    X, y = xor_data(400)
    gs = GridSearchCV(
        make_pipeline(PPOSelector(**FAST), RandomForestClassifier(n_estimators=10, random_state=0)),
        {"pposelector__lr": [2e-3, 3e-3]},
        cv=2,
    ).fit(X, y)
    # The refit trained with the winner's lr (a clone that ignored set_params would have
    # trained with the default 1e-3 and recorded it).
    refit_lr = gs.best_estimator_[0].mask_document_["config"]["ppo"]["lr"]
    assert refit_lr == gs.best_params_["pposelector__lr"]
    assert list(gs.cv_results_["param_pposelector__lr"]) == [2e-3, 3e-3]
    assert np.isfinite(gs.cv_results_["mean_test_score"]).all()


@pytest.mark.slow  # a program of its own (forced feature, weights, tree judge), ~17 s; -m slow
def test_json_round_trip(tmp_path, capsys):
    """Fitted on a DataFrame, the selector keeps its column names; ``from_json`` gives back
    the fitted selector: its support, scores, names and transform, and every parameter it was
    fitted with."""
    import pandas as pd

    X, y = xor_data(400)
    df = pd.DataFrame(X, columns=["a", "b", "n1", "n2", "n3", "n4", "n5", "n6"])
    params = {
        **FAST,
        "lr": 2e-3,
        "clip": 0.3,
        "ent_coef": 0.02,
        "gamma": 0.9,
        "count_penalty": 0.006,
        "corr_penalty": 0.03,
        "test_size": 0.25,
        "block_rows": 20,
        "random_state": 3,
        "keep_features": ("n3",),
        "estimator": "sklearn.tree:DecisionTreeClassifier",
    }
    weight = np.where(np.arange(len(y)) % 3 == 0, 2.0, 1.0)
    sel = PPOSelector(**params).fit(df, y, sample_weight=weight)
    assert "chunks" not in capsys.readouterr().err  # quiet by default
    assert list(sel.feature_names_in_) == list(df.columns)
    assert "n3" in sel.get_feature_names_out()  # a noise column, kept as asked
    assert set(sel.get_feature_names_out()) <= set(df.columns)
    path = tmp_path / "mask.json"
    sel.to_json(path)
    back = PPOSelector.from_json(path)
    assert back.get_params() == sel.get_params()
    assert list(back.feature_names_in_) == list(df.columns)
    np.testing.assert_array_equal(back.get_support(), sel.get_support())
    np.testing.assert_array_equal(back.transform(df), sel.transform(df))
    assert back.n_features_in_ == 8
    # Column names survive as a DataFrame's (``set_output``, for a Pipeline's next step).
    out = back.set_output(transform="pandas").transform(df)
    assert list(out.columns) == list(sel.get_feature_names_out()) and "n3" in out.columns
    np.testing.assert_array_equal(out.to_numpy(), sel.transform(df))
    pl = pytest.importorskip("polars")  # and as a polars frame's, where polars is installed
    frame = pl.DataFrame({c: df[c].to_numpy() for c in df.columns})
    polar = back.set_output(transform="polars").transform(frame)
    assert isinstance(polar, pl.DataFrame) and polar.columns == list(out.columns)
    np.testing.assert_array_equal(polar.to_numpy(), sel.transform(df))
    np.testing.assert_allclose(back.feature_scores_, sel.feature_scores_, equal_nan=True)
    # The judge tested the subset: a tree's test metrics, seeded by random_state, not a
    # forest's, on the weighted rows.
    ds = sel.make_dataset(df, y, sample_weight=weight)
    tree = heldout_metrics(ds, sel.get_support(), seed=3, judge=DecisionTreeClassifier())
    assert sel.mask_document_["metrics"]["rf_test"] == pytest.approx(tree)


def test_a_fit_writes_nothing_and_leaves_the_process_settings(tmp_path, monkeypatch):
    """With no ``cache_dir``, a fit writes no file (HOME stays empty: no verdict store, no
    compile cache, no matplotlib cache) and leaves the warning filters and JAX's cache folder
    as they were."""
    import warnings

    import jax

    monkeypatch.setenv("HOME", str(tmp_path))
    for name in ("XDG_CACHE_HOME", "XDG_CONFIG_HOME", "MPLCONFIGDIR"):
        monkeypatch.delenv(name, raising=False)
    filters, cache = list(warnings.filters), jax.config.jax_compilation_cache_dir
    X, y = xor_data(200)
    fresh = PPOSelector(**FAST, random_state=None).fit(X, y)  # an int drawn, and recorded
    assert isinstance(fresh.mask_document_["config"]["estimator"]["params"]["random_state"], int)
    assert list(tmp_path.rglob("*")) == []
    assert warnings.filters == filters
    assert jax.config.jax_compilation_cache_dir == cache


def test_random_state_as_scikit_learn_takes_it():
    """A ``RandomState`` fits: an int drawn from it is the run's seed, recorded (None: in the
    test above)."""
    X, y = xor_data(200)
    params = {**FAST, "total_steps": 8 * 4 * 5}
    drawn = PPOSelector(**params, random_state=np.random.RandomState(0)).fit(X, y)
    seed = drawn.mask_document_["config"]["estimator"]["params"]["random_state"]
    assert seed == np.random.RandomState(0).randint(np.iinfo(np.int32).max)
    assert drawn.mask_document_["config"]["reward_rows"]["seed"] == seed  # the run's own


@pytest.mark.slow  # a fit of its own size
def test_n_features_to_select_takes_a_count_a_fraction_and_the_old_name():
    X, y = xor_data(200)  # 8 columns
    sel = PPOSelector(**FAST, n_features_to_select=0.25).fit(X, y)
    assert sel.n_features_to_select_ == 2 == sel.get_support().sum()
    from jaxsel.sklearn.params import resolved_options

    with pytest.warns(FutureWarning, match="k is deprecated"):
        assert resolved_options(PPOSelector(k=2), warn=True)["k"] == 2
    assert PPOSelector(k=2).run_spec().selection.k == 2
    with pytest.raises(ValueError, match="'rf_trees' parameter of PPOSelector"):
        PPOSelector(rf_trees=0).fit(X, y)
