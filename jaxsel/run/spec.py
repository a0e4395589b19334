"""``RunSpec``: everything that defines a run, as typed sections with one ``validate()``; its
resolved form is ``run.json``'s and ``mask.json``'s config, and its hash the run's identity
for ``--resume``."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

from jaxsel.agents.config import Hyperparams, TrainConfig
from jaxsel.errors import JaxselError
from jaxsel.reward import RewardConfig, RewardWeights
from jaxsel.reward.weights import SCALAR_WEIGHTS
from jaxsel.search.config import SelectionConfig


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """A run's sections: training (``TrainConfig``), the agents' PPO hyperparameters and their
    grid and seeds, the reward's weights and rows (``RewardWeights``, ``RewardConfig``), the
    selection (``SelectionConfig``) and the devices the agents are sharded over."""

    config: TrainConfig
    base: Hyperparams
    grid: dict
    seeds: list
    weights: RewardWeights
    reward_config: RewardConfig
    selection: SelectionConfig = SelectionConfig()
    devices: int = 1

    @property
    def front(self) -> bool:
        """Whether the agents' count penalties form a grid (an accuracy–size front)."""
        return "count_penalty" in self.grid

    def validate(self) -> RunSpec:
        """Itself, or a ``JaxselError`` naming the parameter at fault: each section checked,
        then the checks across sections."""
        self.config.validate()
        self.base.validate()
        self.reward_config.validate()
        sel = self.selection.validate()
        if not self.seeds:
            raise JaxselError("seeds is empty: a run needs at least one agent seed", "seeds")
        if isinstance(self.devices, bool) or not isinstance(self.devices, int) or self.devices < 1:
            raise JaxselError(f"devices must be at least 1, got {self.devices!r}", "devices")
        if sel.front_polish_fits and not self.front:
            raise JaxselError(
                "front_polish_fits polishes a front's points: it needs a grid of count "
                "penalties (a front)",
                "front_polish_fits",
            )
        if sel.k is not None and len(self.grid.get("count_penalty", ())) > 1:
            raise JaxselError(
                "k selects one subset of k features, a front one per count penalty: use one", "k"
            )
        if self.config.patience and self.reward_config.teacher == "masked_net":
            # With "auto" it watches the judge where the trial drops the network; where the
            # network is kept no calibration is judged, and training runs its full length.
            raise JaxselError(
                "patience watches the best RF-judged reward, which the masked network's "
                "calibration does not judge: use it with teacher 'rf' or 'auto'",
                "patience",
            )
        return self

    def resolved(self) -> dict:
        w = self.weights
        return {
            "train": dataclasses.asdict(self.config),
            "ppo": self.base.as_dict(),
            "grid": self.grid,
            "seeds": list(self.seeds),
            "reward": {
                "metric_weights": [float(x) for x in np.asarray(w.metric_weights)],
                **{k: float(getattr(w, k)) for k in SCALAR_WEIGHTS},
            },
            "reward_rows": self.reward_config.as_dict(),
            "selection": self.selection.section(front=self.front),
        }

    def identity(self, fingerprint: dict) -> str:
        blob = json.dumps(
            {"config": self.resolved(), "data": fingerprint["sha256"]}, sort_keys=True
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:16]
