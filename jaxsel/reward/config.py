"""How the reward's rows are drawn, the proxy regularized and the judge sized."""

from __future__ import annotations

import dataclasses

from jaxsel.errors import JaxselError

TEACHERS = ("rf", "masked_net", "auto")
VERDICTS = ("auto", "oob", "kfold", "holdout")
REGRESSION_METRICS = ("r2", "mae")
CONSTANT_COLUMNS = ("drop", "error")  # a flat column: left out with a warning, or refused
CAPACITY = 512  # GP rows of the calibration map: RF-scored masks the residual remembers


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
    calibration_capacity: int = CAPACITY  # RF-scored masks the map's GP term keeps
    # Let a map fitted on ``calibration_fit.MIN_SOFT_ROWS`` or more judged subsets read the proxy's
    # soft accuracy instead of its metric score. Every reward then computes it: at d = 23,
    # B = 1,024 the batch proxy runs 0.88× and the env's rank-1 step 0.24× (``bench_reward.py
    # --quick --only throughput``); worth it when many subsets are judged (500 random robot
    # subsets: Spearman 0.908 vs 0.871 at 500 judged, 0.922 vs 0.898 at 1,000), not on a default
    # run's dozen, which keep the metric score.
    soft_map: bool = False
    # What the calibration map is fitted to during training: "rf", the RF judge on a few
    # visited subsets; "masked_net", a masked-input network (``reward.masked_net``) trained
    # once on the fit rows and scoring many visited subsets on the judge's rows (it also ranks
    # the candidates that selection RF-verifies); "auto", the network where it wins a trial
    # against the proxy before training (``search.teacher_trial``), else "rf".
    teacher: str = "auto"
    teacher_subsets: int = 256  # new visited subsets the network scores per calibration
    teacher_steps: int = 3000  # the network's training steps (``MaskedNetConfig.steps``)
    # The classifier that judges subsets (calibration, verification, the polish, the test
    # split): "rf", RandomForest(``rf_trees``); "module:Class" with ``judge_params``; or an
    # unfitted scikit-learn classifier (``judge_spec``), cloned for every fit.
    judge: object = "rf"
    judge_params: dict = dataclasses.field(default_factory=dict)
    # How a verdict uses the judge's rows (``judge.KINDS``): "oob", the forest's out-of-bag
    # predictions on every judge row; "kfold", out-of-fold predictions over ``verdict_folds``
    # folds by blocks / groups, the trees divided among them; "holdout", fitted on the fit
    # rows, scored on the held-out ones; "auto": out-of-bag where rows are independent and the
    # judge is the forest, else folds.
    verdict: str = "auto"
    verdict_folds: int = 3
    # A regression target's reward metric: "r2", or "mae" (the MAE skill, 1 − MAE / mean
    # |y − ȳ|, less swayed by a few large errors).
    regression_metric: str = "r2"
    seed: int = 0
    # Parallel jobs of every forest the run fits, in scikit-learn's meaning (None: one, unless
    # a joblib ``parallel_config`` says otherwise; -1: every core). Verdicts do not depend on it.
    n_jobs: int | None = -1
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
            "teacher_subsets",
            "teacher_steps",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise JaxselError(f"reward_rows.{name} must be a positive integer, got {v!r}")
        if not isinstance(self.soft_map, bool):
            raise JaxselError(f"reward_rows.soft_map must be true or false, got {self.soft_map!r}")
        if self.teacher not in TEACHERS:
            raise JaxselError(
                f"reward_rows.teacher must be one of {', '.join(TEACHERS)}, got {self.teacher!r}"
            )
        if self.verdict not in VERDICTS:
            raise JaxselError(
                f"reward_rows.verdict must be one of {', '.join(VERDICTS)}, got {self.verdict!r}"
            )
        v = self.verdict_folds
        if isinstance(v, bool) or not isinstance(v, int) or v < 2:
            raise JaxselError(f"reward_rows.verdict_folds must be an integer ≥ 2, got {v!r}")
        if self.regression_metric not in REGRESSION_METRICS:
            raise JaxselError(
                f"reward_rows.regression_metric must be one of {', '.join(REGRESSION_METRICS)}, "
                f"got {self.regression_metric!r}"
            )
        v = self.n_jobs
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v == 0):
            raise JaxselError(f"reward_rows.n_jobs must be None or a non-zero integer, got {v!r}")
        if not isinstance(self.judge_params, dict):
            raise JaxselError(
                f"reward_rows.judge_params must be a table of parameters, got {self.judge_params!r}"
            )
        self.judge_estimator()
        return self
