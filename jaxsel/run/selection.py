"""The run's selection stage: the trained agents' candidates climbed, verified by the judge
and polished (``search.select``); and ``select_subset``, the whole selection (resolve,
build, train, select) with no files and no test split, which stability repeats."""

from __future__ import annotations

from jaxsel.agents.ppo import policy_logits
from jaxsel.progress import progress_bar
from jaxsel.reward import RewardWeights
from jaxsel.run import training
from jaxsel.run.inputs import resolve
from jaxsel.search import select as S
from jaxsel.search.heldout import names_of


def select_stage(run: training.Training, progress: bool = False) -> S.Selection:
    """The subset picked from the trained agents of ``run``."""
    sel = run.spec.selection
    lams = count_penalties(run.grid_rows, run.spec.weights)
    total = len(run.seeds) + len(set(lams))
    with progress_bar(total, 0, progress, desc="selection", unit="step") as bar:
        return S.select(
            run.reward,
            training._host(run.runner),
            run.env_params(),
            policy_logits(tuple(run.spec.config.hidden)),
            run.seeds,
            selection_starts=sel.selection_starts,
            verify_top=sel.verify_top,
            polish_fits=sel.polish_fits,
            progress=bar,
            count_penalties=lams,
            k=sel.k,
            front_polish_fits=sel.front_polish_fits,
            groups=run.inputs.groups,
            size_tolerance=sel.size_tolerance,
            max_loss=sel.max_loss,
        )


def count_penalties(grid_rows: list[dict], weights: RewardWeights) -> list[float]:
    """Each agent's count penalty λ, as given (its grid row's, else the reward's): the host
    judges each agent's subsets under it exactly, the env under its float32 rounding."""
    own = float(weights.count_penalty)
    return [float(row.get("count_penalty", own)) for row in grid_rows]


def select_subset(dataset, spec) -> list[str]:
    """The names of the subset that ``spec`` selects on ``dataset``, in one process, with no
    output folder, progress or test-split measures."""
    run = training.build(resolve(dataset, spec))
    training.train(run, out=None, ckpt=None, identity="", progress=False)
    return names_of(run.inputs.dataset, select_stage(run).mask)
