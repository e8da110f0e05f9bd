"""The documentation runs as tests: its code cannot rot unnoticed.

Every page of ``docs/`` (and README.md) is read top to bottom, and its fenced blocks are
taken in order, in one Python namespace and one temporary working directory per page
(which holds links to the repository's ``examples/`` and ``src/``, so paths written as
from the repository's root work):

- ```` ```python ```` blocks are executed, statement by statement. A statement whose
  last line ends in ``# -> EXPECTED`` is an expression whose value is checked:
  a Python literal (number, bool, string, None, or a list / tuple / dict of them) is
  compared to the value, each number to the precision it is written with (``0.05``
  admits 0.045 to 0.055; an integer must be exact); anything else is compared to the
  value's ``repr``, where ``...`` stands for any text. ``# -> raises NAME`` says the
  statement must raise an exception whose class (or a base class) is called NAME.
- ```` ```console ```` blocks: each line ``$ stlopt ARGS`` runs the installed command
  in the working directory (``$ VAR=value stlopt ...`` sets a variable); other ``$``
  lines (``make``, ``pip``, pipes from your own program) are shown, not run. The lines
  after a command, up to the next ``$`` line, are its output: each non-blank line must
  match a line of the real output, in order (lines in between may be left out, and
  ``...`` inside a line stands for any text). A command whose shown output has a line
  starting ``stlopt: error:`` must fail with exit code 1 (its output is then stderr
  then stdout); every other must succeed (its output is stdout).
- A block of any language with ``title="NAME"`` (```` ```toml title="tiny.toml" ````)
  is a file: it is written to NAME in the working directory, not executed, so that
  later commands can use it (Material shows the title above the block).
- ``<!-- no-test -->`` on the line before a fence skips that block (an expensive
  command, an excerpt that cannot run alone). Keep it rare; the reason should be
  evident from the text around it.

A failure names the page and the line. Also here: the site builds with
``mkdocs build --strict`` (no warning), every page the documentation promises exists
and is in the navigation, every image a page shows is one `docs/gen_figures.py`
draws, the committed CLI reference is the one `docs/gen_cli.py` generates, and every row of
the measured tables is the README's.
"""

from __future__ import annotations

import ast
import contextlib
import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import sys
import traceback
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
STLOPT = Path(sys.executable).with_name("stlopt")
PAGES = sorted(p.name for p in DOCS.glob("*.md"))
# the pages issue 16 asks for (and the three written before the site)
REQUIRED = ("index.md", "getting-started.md", "specification.md", "metrics.md",
            "semantics.md", "tasks.md", "optimizers.md", "studies.md", "monitoring.md",
            "cli.md", "api.md", "performance.md")

_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})\s*(?P<lang>[\w+-]*)(?P<info>.*)$")
_TITLE = re.compile(r'title="(?P<name>[^"]+)"')
_NO_TEST = "<!-- no-test -->"


@dataclass
class Block:
    page: str
    line: int  # 1-based line of the block's first content line
    lang: str
    title: str | None
    text: str
    skip: bool


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown page, with their first content line."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence = m["indent"], m["fence"]
        prev = next((lines[j].strip() for j in range(i - 1, -1, -1) if lines[j].strip()), "")
        body: list[str] = []
        j = i + 1
        while j < len(lines) and not (lines[j].strip().startswith(fence)
                                      and lines[j].strip().strip(fence[0]) == ""):
            line = lines[j]
            body.append(line[len(indent):] if line.startswith(indent) else line.lstrip())
            j += 1
        title = _TITLE.search(m["info"])
        out.append(Block(path.name, i + 2, m["lang"].lower(), title["name"] if title else None,
                         "\n".join(body) + "\n", prev == _NO_TEST))
        i = j + 1
    return out


# ------------------------------------------------------------------ values
def _tolerance(text: str) -> float:
    try:
        exponent = Decimal(text).as_tuple().exponent
    except InvalidOperation:
        return 0.0
    return 0.5 * 10.0 ** exponent if isinstance(exponent, int) and exponent < 0 else 0.0


def _plain(value: Any) -> Any:
    """NumPy / torch scalars and arrays as Python values."""
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    if hasattr(value, "tolist") and not isinstance(value, list | tuple | dict | str):
        return value.tolist()
    return value


def _same(actual: Any, node: ast.expr, source: str) -> bool:
    actual = _plain(actual)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        expected = ast.literal_eval(node)
        if isinstance(expected, int | float) and not isinstance(expected, bool):
            text = ast.get_source_segment(source, node) or ""
            return _close(actual, expected, text.lstrip("+-").strip())
    if isinstance(node, ast.Constant):
        expected = node.value
        if isinstance(expected, bool) or expected is None:
            return isinstance(actual, bool | type(None)) and actual is expected
        if isinstance(expected, int | float):
            return _close(actual, expected, ast.get_source_segment(source, node) or "")
        return actual == expected
    if isinstance(node, ast.List | ast.Tuple):
        return (isinstance(actual, list | tuple) and len(actual) == len(node.elts)
                and all(_same(a, e, source) for a, e in zip(actual, node.elts, strict=True)))
    if isinstance(node, ast.Dict):
        keys = [ast.literal_eval(k) for k in node.keys if k is not None]
        return (isinstance(actual, dict) and list(actual) == keys
                and all(_same(actual[k], v, source)
                        for k, v in zip(keys, node.values, strict=True)))
    if isinstance(node, ast.Set):
        return isinstance(actual, set | frozenset) and actual == ast.literal_eval(node)
    raise ValueError("not a literal")


def _close(actual: Any, expected: float, text: str) -> bool:
    if isinstance(actual, bool) or not isinstance(actual, int | float):
        return False
    if isinstance(expected, int) and "." not in text and "e" not in text.lower():
        return actual == expected
    return abs(actual - expected) <= _tolerance(text) * (1 + 1e-9) + 1e-300


def _wildcard(pattern: str) -> re.Pattern[str]:
    return re.compile(".*".join(re.escape(part) for part in pattern.split("...")), re.S)


def check_value(actual: Any, expected: str) -> str | None:
    """None when ``actual`` is what the page says, else why not."""
    try:
        node = ast.parse(expected, mode="eval").body
        if _same(actual, node, expected):
            return None
        return f"the value is {_plain(actual)!r}, the page says {expected}"
    except (SyntaxError, ValueError):
        pass
    if _wildcard(expected).fullmatch(repr(actual)):
        return None
    return f"the value's repr is {actual!r}, the page says {expected}"


# ------------------------------------------------------------------ running a page
def _expectation(source_lines: list[str], stmt: ast.stmt) -> str | None:
    assert stmt.end_lineno is not None
    last = source_lines[stmt.end_lineno - 1]
    marker = re.search(r"#\s*->\s*(.+?)\s*$", last)
    return marker[1] if marker else None


def run_python(block: Block, namespace: dict[str, Any]) -> None:
    filename = str(DOCS / block.page) if block.page != "README.md" else str(ROOT / "README.md")
    tree = ast.parse(block.text, filename=filename)
    source_lines = block.text.splitlines()
    for stmt in tree.body:
        expected = _expectation(source_lines, stmt)
        where = f"{block.page}:{block.line + stmt.lineno - 1}"
        shifted = ast.increment_lineno(ast.Module([stmt], type_ignores=[]), block.line - 1)
        try:
            if expected is None:
                exec(compile(shifted, filename, "exec"), namespace)
                continue
            if expected.startswith("raises "):
                name = expected.split()[1]
                try:
                    exec(compile(shifted, filename, "exec"), namespace)
                except Exception as exc:
                    if name not in {c.__name__ for c in type(exc).__mro__}:
                        pytest.fail(f"{where}: raised {type(exc).__name__}: {exc}; the page "
                                    f"says it raises {name}", pytrace=False)
                    continue
                pytest.fail(f"{where}: raised nothing; the page says it raises {name}",
                            pytrace=False)
            if not isinstance(stmt, ast.Expr):
                pytest.fail(f"{where}: '# -> ' follows an expression, not a statement",
                            pytrace=False)
            expr = ast.increment_lineno(ast.Expression(stmt.value), block.line - 1)
            value = eval(compile(expr, filename, "eval"), namespace)
        except pytest.fail.Exception:
            raise
        except Exception:
            pytest.fail(f"{where}: the page's code failed:\n{traceback.format_exc()}",
                        pytrace=False)
        problem = check_value(value, expected)
        if problem:
            pytest.fail(f"{where}: {problem}", pytrace=False)


def _commands(block: Block) -> list[tuple[int, str, list[str]]]:
    """(line, command, shown output lines) for every ``$`` line of a console block."""
    out: list[tuple[int, str, list[str]]] = []
    for k, line in enumerate(block.text.splitlines()):
        if line.startswith("$ "):
            out.append((block.line + k, line[2:].strip(), []))
        elif out:
            out[-1][2].append(line.rstrip())
    return out


def _environment() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    env.update(PYTHONUNBUFFERED="1", COLUMNS="100", MPLBACKEND="Agg", NO_COLOR="1")
    return env


def run_console(block: Block, cwd: Path) -> None:
    for line, command, shown in _commands(block):
        words = shlex.split(command, comments=True)
        assigned = {}
        while words and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*=.*", words[0]):
            key, _, value = words.pop(0).partition("=")
            assigned[key] = value
        if not words or words[0] != "stlopt":
            continue  # shown, not run
        env = _environment()
        env.update({k: os.path.abspath(os.path.join(cwd, v)) if k == "PYTHONPATH" else v
                    for k, v in assigned.items()})
        done = subprocess.run([str(STLOPT), *words[1:]], cwd=cwd, env=env, text=True,
                              capture_output=True, stdin=subprocess.DEVNULL, timeout=600)
        fails = any(s.startswith("stlopt: error:") for s in shown)
        where = f"{block.page}:{line}: $ {command}"
        if done.returncode != (1 if fails else 0):
            pytest.fail(f"{where}\nexit code {done.returncode}, expected {1 if fails else 0}"
                        f"\nstdout:\n{done.stdout}\nstderr:\n{done.stderr}", pytrace=False)
        actual = [s.rstrip() for s in ((done.stderr if fails else "") + done.stdout).splitlines()]
        at = 0
        for s in shown:
            if not s.strip() or s.strip() == "...":
                continue
            pattern = _wildcard(s)
            while at < len(actual) and not pattern.fullmatch(actual[at]):
                at += 1
            if at == len(actual):
                pytest.fail(f"{where}\nthe page shows the line\n  {s}\nwhich is not in the "
                            f"output (in this order):\n" + "\n".join(actual), pytrace=False)
            at += 1


def run_page(path: Path, workdir: Path) -> int:
    """Run every block of a page; returns how many were run or written."""
    for name in ("examples", "src"):
        (workdir / name).symlink_to(ROOT / name, target_is_directory=True)
    namespace: dict[str, Any] = {"__name__": "__main__"}
    count = 0
    with contextlib.chdir(workdir):
        for block in blocks(path):
            if block.skip:
                continue
            if block.title:
                (workdir / block.title).parent.mkdir(parents=True, exist_ok=True)
                (workdir / block.title).write_text(block.text, encoding="utf-8")
            elif block.lang in ("python", "py"):
                run_python(block, namespace)
            elif block.lang == "console":
                run_console(block, workdir)
            else:
                continue
            count += 1
    return count


@pytest.mark.parametrize("page", [*PAGES, "README.md"])
def test_page_code_runs(page, tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    path = ROOT / page if page == "README.md" else DOCS / page
    run_page(path, tmp_path)


# ------------------------------------------------------------------ the harness itself
def test_value_checks_follow_the_written_precision():
    import numpy as np

    assert check_value(0.0499961, "0.05") is None
    assert check_value(0.056, "0.05") is not None
    assert check_value(np.float64(-12.0), "-12") is None
    assert check_value(-12.5, "-12") is not None
    assert check_value(np.bool_(True), "True") is None
    assert check_value(1, "True") is not None
    assert check_value(np.array([1.0, 2.04]), "[1, 2.0]") is None
    assert check_value({"a": 0.123}, "{'a': 0.12}") is None
    assert check_value(("x", 3), "('x', 3)") is None
    assert check_value(ValueError("no"), "ValueError(...)") is None


def test_a_failing_block_names_its_page_and_line(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# t\n\n```python\nx = 1\nx + 1  # -> 3\n```\n", encoding="utf-8")
    work = tmp_path / "work"
    work.mkdir()
    with pytest.raises(pytest.fail.Exception, match=r"page\.md:5: the value is 2"):
        run_page(page, work)


def test_console_output_is_checked(tmp_path):
    import stlopt

    work = tmp_path / "work"
    work.mkdir()
    page = tmp_path / "page.md"
    major = stlopt.__version__.split(".")[0]
    page.write_text(f"```console\n$ stlopt --version\nstlopt {major}...\n$ make docs\n```\n",
                    encoding="utf-8")
    assert run_page(page, work) == 1
    page.write_text("```console\n$ stlopt --version\nstlopt 9.9\n```\n", encoding="utf-8")
    (work / "examples").unlink()
    (work / "src").unlink()
    with pytest.raises(pytest.fail.Exception, match=r"page\.md:2: \$ stlopt --version"):
        run_page(page, work)


def test_skipped_and_titled_blocks(tmp_path):
    page = tmp_path / "page.md"
    page.write_text('<!-- no-test -->\n```python\nraise SystemExit\n```\n\n'
                    '```toml title="sub/a.toml"\nx = 1\n```\n', encoding="utf-8")
    work = tmp_path / "work"
    work.mkdir()
    assert run_page(page, work) == 1
    assert (work / "sub" / "a.toml").read_text() == "x = 1\n"


def test_every_promised_page_exists_and_is_in_the_navigation():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    missing = [p for p in REQUIRED if not (DOCS / p).is_file()]
    assert not missing, f"pages missing from docs/: {missing}"
    absent = [p for p in PAGES if p not in nav]
    assert not absent, f"pages not in mkdocs.yml's nav: {absent}"


def test_every_image_is_drawn_by_the_figure_script():
    spec = importlib.util.spec_from_file_location("gen_figures", DOCS / "gen_figures.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    drawn = {f"figures/{name}" for name in module.FIGURES}
    shown = {m for p in PAGES for m in re.findall(r"!\[[^\]]*\]\(([^)\s]+)",
                                                  (DOCS / p).read_text(encoding="utf-8"))}
    assert shown, "no page shows a figure"
    pasted = shown - drawn
    assert not pasted, f"images no script draws (pasted, or stale): {sorted(pasted)}"


def test_performance_tables_are_the_readmes():
    """Measured numbers are recorded once, in the README; the page copies them exactly."""
    readme = set((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    rows = [line for line in (DOCS / "performance.md").read_text(encoding="utf-8").splitlines()
            if line.startswith("|")]
    assert len(rows) > 100
    stale = [row for row in rows if row not in readme]
    assert not stale, f"docs/performance.md rows not in README.md (copy them again): {stale}"


def test_the_cli_reference_is_generated_from_the_parser():
    spec = importlib.util.spec_from_file_location("gen_cli", DOCS / "gen_cli.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    committed = (DOCS / "cli.md").read_text(encoding="utf-8")
    assert committed == module.render(), (
        "docs/cli.md is stale: the CLI's arguments changed; run `python docs/gen_cli.py` "
        "(make docs does) and commit docs/cli.md")


def test_the_site_builds_without_a_warning(tmp_path):
    for module in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python"):
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"{module} is not installed: pip install -e '.[docs]' to build the "
                        "site (the test extra includes it)")
    shutil.copytree(DOCS, tmp_path / "docs", ignore=shutil.ignore_patterns("figures"))
    shutil.copy(ROOT / "mkdocs.yml", tmp_path / "mkdocs.yml")
    (tmp_path / "src").symlink_to(ROOT / "src", target_is_directory=True)
    env = _environment()
    drawn = subprocess.run([sys.executable, str(DOCS / "gen_figures.py"), "--out",
                            str(tmp_path / "docs" / "figures")], env=env, text=True,
                           capture_output=True, timeout=600)
    assert drawn.returncode == 0, drawn.stderr
    env["NO_MKDOCS_2_WARNING"] = "1"  # Material's notice about its successor, not ours
    built = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f",
                            str(tmp_path / "mkdocs.yml"), "-d", str(tmp_path / "site")],
                           cwd=tmp_path, env=env, text=True, capture_output=True, timeout=600)
    log = built.stdout + built.stderr
    assert built.returncode == 0, log
    assert "WARNING" not in log, log
    for page in REQUIRED:
        html = "index.html" if page == "index.md" else f"{page[:-3]}/index.html"
        assert (tmp_path / "site" / html).is_file(), f"no {html} in the built site"
