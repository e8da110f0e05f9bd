"""The peers as registered optimisers: Nevergrad's NGOpt, HEBO, SMAC3 and Ax.

Each runs through stlopt's own run loop (store, resume, summary, seeding and budget
alike), so a bench compares algorithms, not harnesses. None is a dependency of the
library: ngopt, smac and ax come with the ``peers`` extra; HEBO cannot (its newest
release, 0.3.6, pins ``numpy<1.25`` and ``pymoo==0.6.0``, which would downgrade the
whole numerical stack), so it is installed by hand without its pins. A missing peer
raises `MissingExtraError` with the command that installs it.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from ..extras import MissingExtraError
from ..options import Param, integer
from .base import OPTIMIZERS, OptimizerInfo

__all__ = ["HEBO_INSTALL", "MODULES", "installed", "require"]

# HEBO 0.3.6 runs on numpy 2 and pymoo 0.6.2 (the conformance tests show it), but its
# metadata says otherwise: install it without its pins, then what it imports
HEBO_INSTALL = ("pip install --no-deps hebo==0.3.6 && pip install gpy pymoo disjoint-set "
                "(HEBO 0.3.6 pins numpy<1.25, so no extra of stlopt can bring it)")


# optimizer -> the top-level module it needs
MODULES = {"ngopt": "nevergrad", "hebo": "hebo", "smac": "smac", "ax": "ax"}


def installed(optimizer: str) -> bool:
    """Whether the peer ``optimizer`` can be built here (its package is importable)."""
    import importlib.util

    return importlib.util.find_spec(MODULES[optimizer]) is not None


def require(module: str, optimizer: str) -> ModuleType:
    """Import ``module`` for ``optimizer``, or say what to install (not a bare
    ``No module named ...`` from inside the peer)."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        top = module.split(".")[0]
        how = HEBO_INSTALL if top == "hebo" else "pip install 'stlopt[peers]'"
        raise MissingExtraError(f"optimizer {optimizer!r} needs the Python module "
                                f"{exc.name or top}, which is not installed: {how}") from None


def _budget(what: str) -> Param:
    return integer("budget", 60, 1, f"evaluations the run will make ({what}); the run "
                   "loop does not pass it, so set it when it is not 60")


OPTIMIZERS.register(OptimizerInfo(
    "ngopt", "stlopt.optim.peer_ngopt:NGOptPeer",
    "peer: Nevergrad's NGOpt, its own algorithm selection (the peers extra)",
    (_budget("NGOpt chooses its algorithm by it"),)))
OPTIMIZERS.register(OptimizerInfo(
    "hebo", "stlopt.optim.peer_hebo:HEBOPeer",
    "peer: HEBO, NeurIPS 2020 black-box challenge winner (installed by hand: see "
    "stlopt.optim.peers.HEBO_INSTALL)",
    (integer("acq_iters", 100, 1, "generations of HEBO's NSGA-II acquisition search "
             "(100 in HEBO; fewer only to keep tests short)"),)))
OPTIMIZERS.register(OptimizerInfo(
    "smac", "stlopt.optim.peer_smac:SMACPeer",
    "peer: SMAC3's BlackBoxFacade (GP + EI, Sobol initial design; the peers extra)",
    (_budget("SMAC sizes its initial design by it"),
     integer("challengers", 1000, 1, "EI candidates per suggestion (1000 in SMAC; fewer "
             "only to keep tests short)"))))
OPTIMIZERS.register(OptimizerInfo(
    "ax", "stlopt.optim.peer_ax:AxPeer",
    "peer: Ax's default Bayesian optimisation through its Client (the peers extra)"))
