"""Tasks: a specification with its parameter space, environments and bounds."""

from .files import load_task, packaged_task, packaged_tasks, paper_task, task_from_ref
from .task import ENVIRONMENTS, Task, TaskError

__all__ = ["ENVIRONMENTS", "Task", "TaskError", "load_task", "packaged_task", "packaged_tasks",
           "paper_task", "task_from_ref"]
