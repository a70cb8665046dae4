"""Fuzzy inference for the rig: a fast exact scikit-fuzzy engine, MATLAB evalfis semantics,
project YAML rule bases and MATLAB .fis import. See docs/fuzzy.md."""

from .compile import compile_control_system
from .engine import EngineError, Evaluation, FuzzyEngine, probor
from .evaluators import ScaledEvaluator, evaluator, shared_evaluator
from .fis import FisError, read_fis
from .model import FuzzyModel, ModelError
from .rulebase import RuleBaseError, load_rule_base

__all__ = [
    "EngineError",
    "Evaluation",
    "FisError",
    "FuzzyEngine",
    "FuzzyModel",
    "ModelError",
    "RuleBaseError",
    "ScaledEvaluator",
    "compile_control_system",
    "evaluator",
    "load_rule_base",
    "probor",
    "read_fis",
    "shared_evaluator",
]
