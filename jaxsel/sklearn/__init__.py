"""``PPOSelector``: the PPO feature selector as a scikit-learn selector (fit / transform /
get_support), usable inside ``Pipeline`` and ``GridSearchCV``; ``to_json`` writes the same
mask JSON as the CLI and ``from_json`` restores a fitted selector from it."""

from jaxsel.sklearn.selector import PPOSelector

__all__ = ["PPOSelector"]
