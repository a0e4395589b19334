"""Which classifier judges subsets: the random forest (``"rf"``), a ``module:Class`` spec with
its parameters (``--judge``, ``--judge-params``), or an unfitted scikit-learn estimator
(``PPOSelector(judge=)``). Every failure is a one-line ``JaxselError``."""

from __future__ import annotations

import importlib

from sklearn.base import clone, is_classifier, is_regressor

from jaxsel.errors import JaxselError

FOREST = "rf"


def build_judge(judge, params: dict | None = None, task: str = "classification"):
    """A fresh, unfitted classifier (regressor, for ``task="regression"``) for ``judge``
    (``module:Class`` or an estimator, cloned); None for the forest (``"rf"``), which
    ``judge.ForestJudge`` builds itself."""
    params = dict(params or {})
    if isinstance(judge, str):
        if judge == FOREST:
            if params:
                raise JaxselError(
                    "judge_params set the parameters of a module:Class judge; "
                    "the default forest is sized by rf_trees"
                )
            return None
        estimator = _instantiate(judge, params)
    else:
        if params:
            raise JaxselError(
                "judge_params apply to a module:Class judge; set the parameters "
                "of an estimator on the estimator"
            )
        estimator = judge
    check_judge(estimator, judge if isinstance(judge, str) else type(judge).__name__, task)
    return clone(estimator)


def _instantiate(spec: str, params: dict):
    module_name, sep, class_name = spec.partition(":")
    if not sep or not module_name or not class_name:
        raise JaxselError(
            f"judge must be 'rf' or module:Class (e.g. sklearn.ensemble:ExtraTreesClassifier), "
            f"got {spec!r}",
            "judge",
        )
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise JaxselError(f"judge {spec}: cannot import {module_name} ({exc})", "judge") from None
    cls = getattr(module, class_name, None)
    if not isinstance(cls, type):
        raise JaxselError(f"judge {spec}: {module_name} has no class {class_name}", "judge")
    try:
        return cls(**params)
    except TypeError as exc:
        raise JaxselError(f"judge {spec}: bad judge_params ({exc})", "judge") from None


def check_judge(estimator, label: str, task: str = "classification") -> None:
    """Refuse what cannot judge a subset of the ``task``: no ``fit``/``predict``, or a
    scikit-learn estimator that is not a classifier (a regressor, for regression)."""
    kind = "regressor" if task == "regression" else "classifier"
    for method in ("fit", "predict", "get_params"):
        if not callable(getattr(estimator, method, None)):
            raise JaxselError(
                f"judge {label} has no {method}(); it must be a scikit-learn {kind}", "judge"
            )
    if task == "regression" and not is_regressor(estimator):
        raise JaxselError(
            f"judge {label} is not a regressor (scikit-learn's is_regressor), and the target "
            "is real-valued",
            "judge",
        )
    if task != "regression" and not is_classifier(estimator):
        raise JaxselError(
            f"judge {label} is not a classifier (scikit-learn's is_classifier)", "judge"
        )


def judge_label(judge) -> str:
    """How a run's config and mask.json name the judge: ``rf``, the ``module:Class`` spec, or
    an estimator's full repr (its non-default parameters included)."""
    if isinstance(judge, str):
        return judge
    return f"{type(judge).__module__}:{judge.__repr__(N_CHAR_MAX=100_000)}"


def seeded_clone(estimator, seed: int):
    """An unfitted clone of ``estimator`` with every ``random_state`` parameter (a
    pipeline's or a meta-estimator's nested ones too) set to ``seed``."""
    est = clone(estimator)
    names = [k for k in est.get_params() if k.split("__")[-1] == "random_state"]
    return est.set_params(**dict.fromkeys(names, seed))


def make_estimator(
    judge=None,
    task: str = "classification",
    trees: int = 100,
    seed: int = 0,
    n_jobs: int = -1,
    warm_start: bool = False,
):
    """Every forest and judge the project fits, unfitted: a seeded clone of the estimator
    ``judge`` (``seeded_clone``) or, with none, RandomForest(``trees``) for the ``task`` (a
    regressor for regression). ``warm_start``: a forest grown to more trees later equals one
    fitted with them at once (scikit-learn draws the tree seeds in the same order)."""
    if judge is not None:
        return seeded_clone(judge, seed)
    from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor

    cls = RandomForestRegressor if task == "regression" else RandomForestClassifier
    return cls(n_estimators=trees, random_state=seed, n_jobs=n_jobs, warm_start=warm_start)
