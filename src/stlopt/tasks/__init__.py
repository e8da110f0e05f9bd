"""Tasks: a specification with its parameter space, environments and bounds."""

from .task import ENVIRONMENTS, Task, TaskError, load_task, paper_task

__all__ = ["ENVIRONMENTS", "Task", "TaskError", "load_task", "paper_task"]
