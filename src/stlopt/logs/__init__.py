"""Robot logs: readers (CSV, .npy, Parquet, ROS bags), dense-time evaluation of channels on
their own stamps (`Log`), chunked evaluation of logs beyond memory (`evaluate_log`) and
many logs at once (`evaluate_logs`). docs/logs.md describes them."""

from .batch import evaluate_file, evaluate_logs
from .chunked import LogResult, evaluate_log
from .log import Log

__all__ = ["Log", "LogResult", "evaluate_file", "evaluate_log", "evaluate_logs"]
