"""Downstream classifiers of the selected features: the Flax CNN-LSTM over slice windows."""

from jaxsel.models.cnn_lstm import (
    ClassifierConfig,
    FittedClassifier,
    fit_classifier,
    fit_classifiers,
    fscore_report,
)

__all__ = [
    "ClassifierConfig",
    "FittedClassifier",
    "fit_classifier",
    "fit_classifiers",
    "fscore_report",
]
