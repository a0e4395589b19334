"""jaxsel: JAX-accelerated, vectorized reinforcement-learning feature selection."""

__version__ = "0.1.0"
