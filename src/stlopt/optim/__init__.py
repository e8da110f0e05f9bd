"""Optimisers on the unit box (ask / tell) and their registry."""

from typing import Any

from ..options import Param, choice, integer, positive
from .base import OPTIMIZERS, Optimizer, OptimizerInfo, make_optimizer


def _bool(v: Any) -> bool:
    """A true-or-false option: a bool, or the words the command line gives
    (``--option warm_start=false``); anything else (1, "yes") is refused."""
    if isinstance(v, str) and v.strip().lower() in ("true", "false"):
        return v.strip().lower() == "true"
    if not isinstance(v, bool):
        raise TypeError(v)
    return v


OPTIMIZERS.register(OptimizerInfo(
    "auto", "stlopt.optim.auto:choose",
    "the default: chosen from the run's parameters, budget and metric (tbo for up to "
    "30 parameters and 400 evaluations, CMA-ES or Adam beyond); the choice and its "
    "reason are stored with the run", chooses=True))
OPTIMIZERS.register(OptimizerInfo(
    "random", "stlopt.optim.random_search:RandomSearch",
    "scrambled Sobol points (the nominal first): the baseline"))
OPTIMIZERS.register(OptimizerInfo(
    "cma", "stlopt.optim.cmaes:CMAES", "CMA-ES (pycma) from the nominal parameters",
    (positive("sigma0", 0.2, "initial step size, in unit-box units"),
     integer("popsize", None, 2, "population (default: pycma's, 10 for 9 parameters)"))))
_BO_OPTIONS = (
    integer("n_init", 5, 1, "initial design: the nominal plus Sobol points"),
    integer("num_restarts", 3, 1, "best candidates polished by L-BFGS-B"),
    integer("raw_samples", 128, 1, "Sobol candidates per suggestion"),
    integer("local_samples", 1024, 0, "candidates around the best observations"),
    integer("batch", 1, 1, "points per ask_batch (kriging believer): parallel evaluations"),
    Param("warm_start", True, lambda v: True, "true or false", "start each GP fit from "
          "the previous hyperparameters", _bool))

OPTIMIZERS.register(OptimizerInfo(
    "bo", "stlopt.optim.bo:BayesOpt", "Bayesian optimisation (GP + log EI, NumPy)",
    _BO_OPTIONS))
OPTIMIZERS.register(OptimizerInfo(
    "cbo", "stlopt.optim.composite:CompositeBO",
    "composite BO: a GP per top-level sub-formula, composed by the metric's AND / OR",
    (*_BO_OPTIONS, integer("mc_samples", 128, 1, "quasi-Monte Carlo samples of the "
                           "acquisition")),
    needs_parts=True))
OPTIMIZERS.register(OptimizerInfo(
    "tbo", "stlopt.optim.trace_bo:TraceBO",
    "trace composite BO: a GP model of the trace the formula reads, composed by the "
    "metric's robustness of the whole formula",
    (integer("n_init", 5, 1, "initial design: the nominal plus Sobol points"),
     integer("raw_samples", 256, 1, "Sobol candidates per suggestion"),
     integer("local_samples", 768, 0, "candidates around the best observations"),
     integer("screen_samples", 8, 1, "trace samples per candidate when screening"),
     integer("mc_samples", 64, 1, "trace samples per finalist"),
     integer("finalists", 32, 1, "candidates scored with mc_samples"),
     integer("components", 32, 1, "directions of the traces' covariance sampled, at most"),
     integer("blocks", 4, 1, "time blocks of the trace, each with its own kernel"),
     Param("trend", False, lambda v: True, "true or false", "a linear mean in the "
           "parameters (universal kriging), not a constant", _bool),
     Param("prior_share", 0.0, lambda v: 0 <= v < 1, "a number in [0, 1)", "the share of "
           "the errors' covariance that is a smooth prior, not the observed traces'", float),
     positive("prior_time", 1.0, "the prior's correlation time in seconds"),
     Param("feasible", True, lambda v: True, "true or false", "under a metric other than "
           "space, improve it only where the sampled trace satisfies (constrained EI)",
           _bool),
     Param("confidence", 0.8, lambda v: 0 <= v <= 1, "a number in [0, 1]", "with feasible: "
           "first the candidates that satisfy with at least this probability", float),
     Param("branches", True, lambda v: True, "true or false", "before the first success "
           "of a specification with a choice (A | B), search each choice as well",
           _bool),
     Param("calibrate", True, lambda v: True, "true or false", "with feasible: a sampled "
           "trace satisfies only above the most the grid has overestimated an evaluation's "
           "space robustness", _bool),
     integer("batch", 1, 1, "points per ask_batch (kriging believer): parallel evaluations"),
     Param("warm_start", True, lambda v: True, "true or false", "start each GP fit from "
           "the previous hyperparameters", _bool)),
    needs_trace=True))
OPTIMIZERS.register(OptimizerInfo(
    "bo-botorch", "stlopt.optim.bo_botorch:BoTorchBO",
    "the BoTorch implementation bo replaced (GP + log EI; the bo extra)",
    (integer("n_init", 9, 1, "initial design: the nominal plus Sobol points"),
     choice("acquisition", "logei", ("logei", "qlognei"), "acquisition function"),
     integer("num_restarts", 8, 1, "restarts of the acquisition optimisation"),
     integer("raw_samples", 256, 1, "raw samples for the restarts' initialisation"))))
OPTIMIZERS.register(OptimizerInfo(
    "optuna-tpe", "stlopt.optim.optuna_peer:OptunaTPE",
    "peer: Optuna's multivariate TPE sampler (the peers extra)",
    (integer("n_startup", 9, 1, "random trials before TPE (the nominal first)"),)))
OPTIMIZERS.register(OptimizerInfo(
    "optuna-gp", "stlopt.optim.optuna_peer:OptunaGP",
    "peer: Optuna's Gaussian-process sampler (the peers extra)",
    (integer("n_startup", 9, 1, "random trials before the GP (the nominal first)"),)))
OPTIMIZERS.register(OptimizerInfo(
    "gradient", "stlopt.optim.gradient:Adam",
    "Adam through the differentiable planar environment (torch)",
    (positive("lr", 0.02, "learning rate, in unit-box units"),), needs_gradient=True,
    seeded=False))

__all__ = ["OPTIMIZERS", "Optimizer", "OptimizerInfo", "make_optimizer"]
from . import peers as _peers  # noqa: E402, F401  # registers ngopt, hebo, smac, ax
