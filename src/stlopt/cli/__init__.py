"""The ``stlopt`` command: a table of sub-commands over the public API.

Each command is an ``(add_arguments, run)`` pair in `COMMANDS`; `run` returns a
result dict that the shared formatter prints as a table or, with ``--json``, as JSON.
Every `stlopt.Error` becomes a message on stderr and exit code 1, never a traceback.
Heavy imports (torch, mujoco) belong inside the commands that need them.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Callable, Sequence

from .. import Error
from .common import _jsonable, _Parser
from .evaluate import _eval_args, _eval_run, _eval_show, _monitor_args, _monitor_run
from .results import (
    _episodes_args,
    _episodes_run,
    _episodes_show,
    _export_args,
    _export_run,
    _export_show,
    _properties_args,
    _properties_run,
    _report_args,
    _report_run,
    _report_show,
    _summary_args,
    _summary_run,
)
from .tasks import (
    _optimize_args,
    _optimize_run,
    _optimize_show,
    _simulate_args,
    _simulate_run,
    _simulate_show,
    _study_args,
    _study_run,
    _study_show,
)

__all__ = ["main", "COMMANDS", "build_parser", "UsageError"]


# ------------------------------------------------------------------- table
Command = tuple[str, Callable[[argparse.ArgumentParser], None],
                Callable[[argparse.Namespace], dict[str, object]],
                Callable[[dict[str, object]], str]]

COMMANDS: dict[str, Command] = {
    "eval": ("evaluate a specification on a trace", _eval_args, _eval_run, _eval_show),
    "simulate": ("run one episode of a task and score it under every metric",
                 _simulate_args, _simulate_run, _simulate_show),
    "optimize": ("maximise a metric over a task's parameters with one optimiser",
                 _optimize_args, _optimize_run, _optimize_show),
    "study": ("run (or resume) a grid of runs from a study file", _study_args, _study_run,
              _study_show),
    "summary": ("Table II of a study database: SR and TS per metric and optimiser",
                _summary_args, _summary_run, lambda r: r["text"]),
    "report": ("write the HTML report of a study database", _report_args, _report_run,
               _report_show),
    "properties": ("measure the metric properties of the paper's Table I", _properties_args,
                   _properties_run,
                   lambda r: r["text"] + ("\n\n" + r["details"] if r["details"] else "")),
    "export": ("copy a study database into one consistent file (to resume or report "
               "elsewhere)", _export_args, _export_run, _export_show),
    "monitor": ("monitor a specification online: CSV samples in, robustness values out as "
                "soon as they are known", _monitor_args, _monitor_run,
                lambda r: ""),  # the values went out as they came; stdout stays CSV
    "episodes": ("two episodes of the paper task (planar), scored under every metric",
                 _episodes_args, _episodes_run, _episodes_show),
    "demo": ("deprecated name of `episodes`", _episodes_args, _episodes_run, _episodes_show),
}


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="stlopt", description="STL robustness and task optimisation")
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"stlopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (help_text, add_args, _, _) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        add_args(p)
        p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    return parser


# messages written for the Python API name its keywords; on the command line, the flags
_CLI_WORDS = (("pass time_column= to choose", "give --time-column to choose"),
              ("time_column=", "--time-column"), ("pass resample=DT", "pass --resample DT"),
              ("at='all'", "--at all"),
              ("(stlopt.logs.Log)", "(--interpolation hold|linear)"))


def _fail(message: str, as_json: bool) -> int:
    """One message, never a traceback; under --json, a JSON object on stdout too."""
    for api, flag in _CLI_WORDS:
        message = message.replace(api, flag)
    print(f"stlopt: error: {message}", file=sys.stderr)
    if as_json:
        print(json.dumps({"error": message}))
    return 1


def _warning_once() -> Callable[..., None]:
    """A ``warnings.showwarning`` for the terminal: ``stlopt: warning: MESSAGE``, no file
    path or source line, and each once (AGM's clipping once per predicate and bound
    left: a monitor re-evaluates every chunk, and printed it hundreds of times)."""
    seen: set[tuple[str, str]] = set()

    def show(message: Warning | str, category: type, *_: object, **__: object) -> None:
        keys = {(category.__name__, k) for k in getattr(message, "keys", (str(message),))}
        if keys - seen:
            seen.update(keys)
            print(f"stlopt: warning: {message}", file=sys.stderr, flush=True)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    import os

    argv_given = argv
    argv = list(sys.argv[1:] if argv is None else argv)
    as_json = "--json" in argv
    parser = build_parser()
    if not argv:
        parser.print_help(sys.stderr)
        return 2
    try:
        args = parser.parse_args(argv)
        _, _, run, show = COMMANDS[args.command]
        with warnings.catch_warnings():
            warnings.showwarning = _warning_once()
            result = run(args)
        if args.json and args.command in ("summary", "properties"):
            text = result["text"]
        elif args.json:
            text = json.dumps(_jsonable(result), indent=2)
        else:
            text = show(result)
        if text or args.json:
            print(text)
        sys.stdout.flush()
        if args.command == "eval" and result.get("failed"):
            print(f"stlopt: error: {result['failed']} of {len(result['logs'])} logs could not "
                  "be evaluated (their rows say why)", file=sys.stderr)
            return 1
        if args.command == "study" and result.get("failed"):
            return 1  # the table is printed; the failed runs are listed and stored
    except Error as exc:
        return _fail(str(exc), as_json)
    except ModuleNotFoundError as exc:
        from ..extras import missing_extra

        return _fail(str(missing_extra(exc, f"stlopt {argv[0]}")), as_json)
    except BrokenPipeError:  # `stlopt summary db | head -1`: the reader has gone
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # an output that cannot be written (full disk, read-only)
        where = f" {exc.filename}" if exc.filename else ""
        return _fail(f"cannot write{where}: {exc.strerror or exc}", as_json)
    except RecursionError:
        return _fail("the specification is nested too deeply to evaluate", as_json)
    except Exception as exc:  # raised by a user's plug-in or simulator: one message
        from ..study.execute import describe_error

        text = describe_error(exc)
        if "raised outside stlopt" not in text or os.environ.get("STLOPT_DEBUG"):
            raise  # stlopt's own bug (or STLOPT_DEBUG=1): the traceback is the report
        return _fail(f"{text} (STLOPT_DEBUG=1 shows the traceback)", as_json)
    except KeyboardInterrupt as exc:
        from ..study.execute import StudyInterrupted

        if isinstance(exc, StudyInterrupted):  # says how far the study got
            print(f"stlopt: {exc}", file=sys.stderr)
            if argv_given is None:  # the program itself: end now (the store is closed
                # and its workers are gone; torch's teardown took 2-3 s on a loaded
                # machine, and Ctrl-C should end the command within a second)
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(130)
        else:
            print("stlopt: interrupted; every completed evaluation is stored (with --db), "
                  "and re-running the same command resumes", file=sys.stderr)
        return 130
    return 0
