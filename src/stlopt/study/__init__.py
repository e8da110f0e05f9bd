"""Runs and studies: optimisation runs, grids of them, storage and summaries."""

from .loop import Evaluation, RunConfig, RunResult, RunSpec, run_optimization

__all__ = ["Evaluation", "RunConfig", "RunResult", "RunSpec", "run_optimization"]
