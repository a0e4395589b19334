"""The composite reward's weights (paper §3.3.2): λ1 on the metrics, λ2·λ per feature, λ3·α on
the correlation. A plain dataclass, so that configuration and the command line read its
defaults without JAX; ``reward.composite`` registers it as a pytree."""

from __future__ import annotations

import dataclasses
import numbers

import numpy as np

from jaxsel.errors import JaxselError
from jaxsel.options import option


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the composite reward (all may vary across agents); a pytree once
    ``reward.composite``, which scores with them, is imported."""

    metric_weights: object = option(
        help="w1..w4 on accuracy, precision, recall and F1 (a regression target: R², MAE skill)"
    )
    lambda_cls: float = option(1.0, help="λ1, the metrics' weight")
    lambda_count: float = option(1.0, help="λ2, the count penalty's weight")
    count_penalty: float = option(
        0.004,
        help="λ, the reward's penalty per selected feature",
        flag="--count-penalty",
        estimator="count_penalty",
    )
    lambda_corr: float = option(1.0, help="λ3, the correlation penalty's weight")
    corr_penalty: float = option(
        0.02,
        help="α, the penalty on the selected features' mean absolute correlation",
        flag="--corr-penalty",
        estimator="corr_penalty",
    )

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
                f"metric_weights must be 4 non-negative numbers with a positive sum, got {w!r}",
                "metric_weights",
            )
        for name, v in kw.items():
            if not _non_negative_number(v):
                raise JaxselError(f"{name} must be a non-negative number, got {v!r}", name)
        import jax.numpy as jnp

        return cls(metric_weights=jnp.asarray(w, dtype=jnp.float32), **kw)

    def replace(self, **changes) -> RewardWeights:
        return dataclasses.replace(self, **changes)

    def for_task(self, task: str, regression_metric: str = "r2") -> RewardWeights:
        """These weights for the dataset's task: a regression target's metrics are R² and the
        MAE skill (``metrics.REGRESSION_METRICS``), weighted 1 for ``regression_metric`` and
        0 for the other; classification keeps its four."""
        if task != "regression":
            return self
        import jax.numpy as jnp

        w = (1.0, 0.0) if regression_metric == "r2" else (0.0, 1.0)
        return self.replace(metric_weights=jnp.asarray(w, jnp.float32))


# The weights' scalar fields (all but ``metric_weights``), as the resolved config lists them.
SCALAR_WEIGHTS = ("lambda_cls", "lambda_count", "count_penalty", "lambda_corr", "corr_penalty")


def _non_negative_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, numbers.Real) and 0 <= v < np.inf
