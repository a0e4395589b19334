"""jaxsel: JAX-accelerated, vectorized reinforcement-learning feature selection."""

__version__ = "0.1.0"
__all__ = ["PPOSelector", "__version__"]


def __getattr__(name):
    if name == "PPOSelector":  # imported lazily: it pulls in scikit-learn and the trainer
        from jaxsel.sklearn import PPOSelector

        return PPOSelector
    raise AttributeError(f"module 'jaxsel' has no attribute {name!r}")
