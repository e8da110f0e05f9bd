"""Runs and studies: optimisation runs, grids of them, storage and summaries."""

from .run import Evaluation, RunResult, RunSpec, run_optimization

__all__ = ["Evaluation", "RunResult", "RunSpec", "run_optimization"]
