"""How the reward's rows are drawn, the proxy regularized and the judge sized."""

from __future__ import annotations

import dataclasses

from jaxsel.errors import JaxselError
from jaxsel.options import option

TEACHERS = ("rf", "masked_net", "auto")
VERDICTS = ("auto", "oob", "kfold", "holdout")
REGRESSION_METRICS = ("r2", "mae")
CONSTANT_COLUMNS = ("drop", "error")  # a flat column: left out with a warning, or refused
CAPACITY = 512  # GP rows of the calibration map: RF-scored masks the residual remembers


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """How the reward rows are drawn and the proxy regularized (static, host-side)."""

    val_fraction: float = option(
        0.3, help="share of the training split, by blocks, held out for scoring subsets"
    )
    max_fit_rows: int = option(20000, help="rows the proxy is fitted on, at most")
    max_val_rows: int = option(
        1000, help="rows the proxy scores every subset on (cost ∝ rows), at most"
    )
    rf_max_val_rows: int = option(
        8000, help="rows the judge scores on, at most: more rows, less judge noise"
    )
    components: int = option(
        1, help="Gaussian components per class (k-means), for multi-modal classes"
    )
    rda_gamma: float = option(
        0.3, help="blend of each component's covariance toward the pooled one"
    )
    shrinkage: float = option(
        0.3, help="blend toward the identity (measured: best rank agreement with the judge)"
    )
    rf_trees: int = option(
        100,
        help="trees of the random-forest judge (calibration, verification, the polish, the "
        "test split)",
        flag="--rf-trees",
        estimator="rf_trees",
    )
    rf_max_fit_rows: int = option(4000, help="rows the judge is fitted on, at most")
    calibration_capacity: int = option(
        CAPACITY, help="judged subsets the calibration map's GP term keeps"
    )
    # Every reward then computes the soft accuracy: at d = 23, B = 1,024 the batch proxy runs
    # 0.88× and the env's rank-1 step 0.24× (``bench_reward.py --quick --only throughput``);
    # worth it when many subsets are judged (500 random robot subsets: Spearman 0.908 vs 0.871
    # at 500 judged, 0.922 vs 0.898 at 1,000), not on a default run's dozen.
    soft_map: bool = option(
        False,
        help="let a map fitted on calibration_fit.MIN_SOFT_ROWS or more judged subsets read "
        "the proxy's soft accuracy instead of its metric score",
    )
    teacher: str = option(
        "auto",
        help="what the calibration map is fitted to during training: 'rf', the judge on a few "
        "visited subsets; 'masked_net', a masked-input network trained once on the fit rows "
        "and scoring many visited subsets (it also ranks the candidates the judge verifies); "
        "'auto', the network where it wins a trial against the proxy before training "
        "(search.teacher_trial), else 'rf'",
        flag="--teacher",
        estimator="teacher",
        choices=TEACHERS,
    )
    teacher_subsets: int = option(
        256, help="new visited subsets the network scores per calibration"
    )
    teacher_steps: int = option(3000, help="the network's training steps (MaskedNetConfig.steps)")
    # An unfitted scikit-learn classifier is cloned for every fit (``judge_spec``).
    judge: object = option(
        "rf",
        help="the classifier that judges subsets (calibration, verification, the polish, the "
        "test split), e.g. sklearn.ensemble:ExtraTreesClassifier; it has no cheap screen, so "
        "every move the polish screens is a full fit (rf: RandomForest of rf-trees trees)",
        flag="--judge",
        estimator="estimator",
        estimator_spelling=None,
        metavar="MODULE:CLASS",
    )
    judge_params: dict = option(
        default_factory=dict,
        help="the judge class's parameters, a JSON object (an estimator object carries its own)",
        flag="--judge-params",
        metavar="JSON",
    )
    verdict: str = option(
        "auto",
        help="how a verdict uses the judge's rows (judge.KINDS): 'oob', the forest's "
        "out-of-bag predictions on every judge row; 'kfold', out-of-fold predictions over "
        "verdict_folds folds by blocks / groups; 'holdout', fitted on the fit rows, scored on "
        "the held-out ones; 'auto', out-of-bag where rows are independent and the judge is "
        "the forest, else folds",
        choices=VERDICTS,
    )
    verdict_folds: int = option(3, help="folds of a K-fold verdict")
    regression_metric: str = option(
        "r2",
        help="a regression target's reward metric: R², or the MAE skill 1 − MAE / mean "
        "|y − ȳ| (less swayed by a few large errors)",
        flag="--regression-metric",
        estimator="regression_metric",
        choices=REGRESSION_METRICS,
    )
    seed: int = option(
        0,
        help="seed of the data split, the reward rows and the agent",
        flag="--seed",
        estimator="random_state",
    )
    # Verdicts do not depend on it.
    n_jobs: int | None = option(
        -1,
        help="parallel jobs of every forest the run fits, in scikit-learn's meaning (None: "
        "one, unless a joblib parallel_config says otherwise; -1: every core)",
        flag="--n-jobs",
        estimator="n_jobs",
        estimator_default=None,
    )
    # The target's task (set from the dataset by ``Reward``, not a setting): the judge is a
    # classifier or a regressor.
    task: str = "classification"

    def judge_estimator(self):
        """A fresh, unfitted judge; None for the forest."""
        from jaxsel.reward.judge_spec import build_judge  # scikit-learn, host side only

        return build_judge(self.judge, self.judge_params, self.task)

    def as_dict(self) -> dict:
        """The [reward_rows] section, the judge by its name (``judge_spec.judge_label``)."""
        from jaxsel.reward.judge_spec import judge_label

        doc = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "task"}
        return doc | {"judge": judge_label(self.judge), "judge_params": dict(self.judge_params)}

    def validate(self) -> RewardConfig:
        """One-line errors for values that would otherwise fail deep inside the fit."""
        if not 0 < self.val_fraction < 1:
            raise JaxselError(
                f"val_fraction must lie in (0, 1), got {self.val_fraction}", "val_fraction"
            )
        for name in ("rda_gamma", "shrinkage"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise JaxselError(f"{name} must lie in [0, 1], got {v}", name)
        for name in (
            "max_fit_rows",
            "max_val_rows",
            "rf_max_val_rows",
            "components",
            "rf_trees",
            "rf_max_fit_rows",
            "calibration_capacity",
            "teacher_subsets",
            "teacher_steps",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise JaxselError(f"{name} must be a positive integer, got {v!r}", name)
        if not isinstance(self.soft_map, bool):
            raise JaxselError(f"soft_map must be true or false, got {self.soft_map!r}", "soft_map")
        if self.teacher not in TEACHERS:
            raise JaxselError(
                f"teacher must be one of {', '.join(TEACHERS)}, got {self.teacher!r}", "teacher"
            )
        if self.verdict not in VERDICTS:
            raise JaxselError(
                f"verdict must be one of {', '.join(VERDICTS)}, got {self.verdict!r}", "verdict"
            )
        v = self.verdict_folds
        if isinstance(v, bool) or not isinstance(v, int) or v < 2:
            raise JaxselError(f"verdict_folds must be an integer ≥ 2, got {v!r}", "verdict_folds")
        if self.regression_metric not in REGRESSION_METRICS:
            raise JaxselError(
                f"regression_metric must be one of {', '.join(REGRESSION_METRICS)}, "
                f"got {self.regression_metric!r}",
                "regression_metric",
            )
        v = self.n_jobs
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v == 0):
            raise JaxselError(f"n_jobs must be None or a non-zero integer, got {v!r}", "n_jobs")
        if not isinstance(self.judge_params, dict):
            raise JaxselError(
                f"judge_params must be a table of parameters, got {self.judge_params!r}",
                "judge_params",
            )
        self.judge_estimator()
        return self
