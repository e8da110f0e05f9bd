"""Robustness semantics: the evaluator, the metric registry and the metrics."""

from .base import MinMaxSemantics, PredicateContext, Semantics
from .evaluator import RobustnessSignal, robustness, satisfied
from .registry import METRICS, MetricInfo, Param

__all__ = ["METRICS", "MetricInfo", "Param", "RobustnessSignal", "Semantics", "MinMaxSemantics",
           "PredicateContext", "robustness", "satisfied"]
