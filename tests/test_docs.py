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
``mkdocs build --strict`` (no warning), its formulas are MathML made at build time
(``docs/hooks/mathml.py``: no TeX left, no script or stylesheet from another host, so it
reads the same offline), every page the documentation promises exists
and is in the navigation, every image a page shows is one `docs/gen_figures.py`
draws, and the committed CLI reference is the one `docs/gen_cli.py` generates.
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
    module = _docs_script(DOCS / "gen_figures.py")
    drawn = {f"figures/{name}" for name in module.FIGURES}
    shown = {m for p in PAGES for m in re.findall(r"!\[[^\]]*\]\(([^)\s]+)",
                                                  (DOCS / p).read_text(encoding="utf-8"))}
    assert shown, "no page shows a figure"
    pasted = shown - drawn
    assert not pasted, f"images no script draws (pasted, or stale): {sorted(pasted)}"


@pytest.mark.parametrize("page, script, source", [
    ("cli.md", "gen_cli.py", "the CLI's arguments"),
])
def test_generated_pages_are_current(page, script, source):
    """Generated pages are never edited: the CLI reference comes from the parser.
    (Measured numbers are recorded once, in docs/performance.md; the README links there.)"""
    committed = (DOCS / page).read_text(encoding="utf-8")
    assert committed == _docs_script(DOCS / script).render(), (
        f"docs/{page} is stale: {source} changed; run `python docs/{script}` (make docs "
        f"does) and commit docs/{page}")


def _require(*modules: str) -> None:
    for module in modules:
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"{module} is not installed: pip install -e '.[docs]' to build the "
                        "site (the test extra includes it)")


@pytest.fixture(scope="module")
def built_site(tmp_path_factory) -> tuple[Path, str]:
    """The site, built once from a copy of docs/ with --strict: (its folder, the log)."""
    _require("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python",
             "latex2mathml")
    tmp_path = tmp_path_factory.mktemp("site")
    shutil.copytree(DOCS, tmp_path / "docs",
                    ignore=shutil.ignore_patterns("figures", "__pycache__"))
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
    return tmp_path / "site", log


def test_the_site_builds_without_a_warning(built_site):
    site, log = built_site
    assert "WARNING" not in log, log
    for page in REQUIRED:
        html = f"{page[:-3]}.html"
        assert (site / html).is_file(), f"no {html} in the built site"


# ------------------------------------------------------------------ formulas, offline
# where TeX may legitimately stay in a built page: code, and the theme's inline scripts
_NOT_PROSE = re.compile(r"<(pre|code|script|style)\b.*?</\1>", re.S)
_RAW_TEX = re.compile(r"\$|\\[()[\]]|\\begin\b|\\[A-Za-z]+\{")
_EXTERNAL = re.compile(r"""<(?:script\b[^>]*\bsrc|link\b[^>]*\bhref)\s*=\s*["']?"""
                       r"""((?:https?:)?//[^"'\s>]+)""", re.I)
# semantics.md has 274 formulas (15 displayed); a floor, so that a counter that finds
# nothing cannot pass
SEMANTICS_FORMULAS = 250


def formulas(path: Path) -> tuple[int, int]:
    """(inline, display) formulas of a page's Markdown: $...$ and $$...$$ outside code."""
    text = re.sub(r"^(`{3,}|~{3,}).*?^\1", "", path.read_text(encoding="utf-8"),
                  flags=re.M | re.S)
    text = re.sub(r"`[^`]*`", "", text)
    display = len(re.findall(r"\$\$.+?\$\$", text, re.S))
    text = re.sub(r"\$\$.+?\$\$", "", text, flags=re.S)
    return len(re.findall(r"\$[^$]+\$", text)), display


def test_formulas_are_mathml_and_nothing_is_fetched(built_site):
    """Formulas are typeset at build time (docs/hooks/mathml.py): no TeX is left in a
    page, each formula of the source is one <math>, and no page loads anything from
    another host, so the site reads the same offline."""
    site, _ = built_site
    pages = sorted(site.rglob("*.html"))
    assert len(pages) > len(REQUIRED)
    for page in pages:
        html = page.read_text(encoding="utf-8")
        name = page.relative_to(site)
        prose = _NOT_PROSE.sub("", html)
        raw = [prose[max(0, m.start() - 40):m.end() + 40] for m in _RAW_TEX.finditer(prose)]
        assert not raw, f"{name}: TeX left in the page (not typeset): {raw[:5]}"
        assert 'class="arithmatex">\\' not in html, f"{name}: a formula left as TeX"
        fetched = _EXTERNAL.findall(html)
        assert not fetched, f"{name}: loads from another host (not offline): {fetched}"
        for math in re.findall(r"<math\b.*?</math>", html, re.S):
            assert "\\" not in math, f"{name}: TeX inside MathML: {math[:300]}"
    for source in PAGES:
        inline, display = formulas(DOCS / source)
        html = (site / f"{source[:-3]}.html").read_text(encoding="utf-8")
        found = len(re.findall(r"<math\b", html))
        shown = len(re.findall(r'<div class="arithmatex"><math\b[^>]*display="block"', html))
        assert (found, shown) == (inline + display, display), (
            f"{source}: {inline} inline and {display} displayed formulas in the source, "
            f"{found - shown} and {shown} <math> elements in the page")
    assert sum(formulas(DOCS / "semantics.md")) >= SEMANTICS_FORMULAS
    stylesheet = site / "assets" / "stylesheets" / "mathml.css"
    assert stylesheet.is_file(), "the hook's stylesheet is missing"
    semantics = (site / "semantics.html").read_text(encoding="utf-8")
    assert "assets/stylesheets/mathml.css" in semantics


def _math_hook():
    _require("mkdocs", "latex2mathml")
    return _docs_script(DOCS / "hooks" / "mathml.py")


def _docs_script(path: Path):
    """A script of docs/ (not a package) imported as a module."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_math_hook_converts_to_mathml_core():
    hook = _math_hook()
    mathml = hook.to_mathml(r"\frac{a}{\Delta t} = \max(r, 0) + \sum_{i=1}^m r_{k'}", True)
    assert mathml.startswith('<math xmlns="http://www.w3.org/1998/Math/MathML" '
                             'display="block">'), mathml
    assert "<mfrac>" in mathml and "<munderover>" in mathml and "<msub>" in mathml
    assert '<mi mathvariant="normal">\u0394</mi>' in mathml  # capital Greek upright
    assert '<mo lspace="0" rspace="0">max</mo>' in mathml  # no space before "("
    assert '<mo lspace="0" rspace="0">\u2032</mo>' in mathml  # k' as k then a prime
    unary = hook.to_mathml(r"x = -\infty", False)
    assert '<mo lspace="0" rspace="0">\u2212</mo><mi>\u221e</mi>' in unary, unary
    assert "mathspace" not in hook.to_mathml(r"-\!\wedge(-r)", False)
    aligned = hook.to_mathml(r"\begin{split} a &= b,\\ c &= d \end{split}", True)
    assert aligned.count("<mtr>") == 2 and 'columnalign="right"' in aligned


@pytest.mark.parametrize(("tex", "why"), [
    (r"\begin{aligned} a &= b \end{aligned}", r"environment \{aligned\}"),
    (r"\begin{cases} a & b,\\[6pt] c & d \end{cases}", "row spacing"),
    (r"\foo(x)", r"does not know \\foo"),
    (r"\operatorname{expm1}(x)", r"\\mathrm"),
    (r"\boldsymbol{x}", "mathvariant"),
    (r"a \\ b", "line break"),
])
def test_the_math_hook_refuses_what_it_cannot_convert(tex, why):
    hook = _math_hook()
    with pytest.raises(hook.FormulaError, match=why):
        hook.to_mathml(tex, display=True)


def test_the_math_hook_fails_the_build_with_the_page_and_line():
    from types import SimpleNamespace

    from mkdocs.exceptions import PluginError

    hook = _math_hook()
    page = SimpleNamespace(file=SimpleNamespace(src_uri="page.md"),
                           markdown="# x\n\nfine $x$,\nnot $\\foo$.\n")
    ok = hook.on_page_content('<p>fine <span class="arithmatex">\\(x\\)</span></p>',
                              page=page)
    assert ok.startswith("<p>fine <math ") and "\\(" not in ok
    bad = ('<p><span class="arithmatex">\\(x\\)</span> '
           '<span class="arithmatex">\\(\\foo\\)</span></p>')
    with pytest.raises(PluginError, match=r"page\.md:4: .*\\foo[\s\S]*formula: \\foo"):
        hook.on_page_content(bad, page=page)
    for stray in ("<p>costs $5</p>", r"<p>not taken: \(x\)</p>"):
        with pytest.raises(PluginError, match="TeX that is not a formula"):
            hook.on_page_content(stray, page=page)
    assert hook.on_page_content("<pre><code>$ stlopt eval</code></pre>", page=page)


# ------------------------------------------------------------------ the site in a browser
def _in_chromium(page: Path, script: str) -> str:
    """``page`` opened from disk in headless Chromium at 1280 x 900 with ``script`` run on
    load (injected into a copy beside it, so that its relative links resolve as the
    page's own): the DOM as it ends up."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    assert chromium, "Chromium is needed for this test (make system-deps installs it)"
    probe = page.with_name(f"_probe-{page.name}")
    html = page.read_text(encoding="utf-8")
    probe.write_text(html.replace("</body>", f"<script>{script}</script></body>"),
                     encoding="utf-8")
    try:
        done = subprocess.run(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update",
             f"--user-data-dir={page.parent.parent / 'chromium-profile'}",
             "--window-size=1280,900", "--virtual-time-budget=5000", "--dump-dom",
             probe.as_uri()], capture_output=True, text=True, timeout=120)
    finally:
        probe.unlink()
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_the_site_navigates_from_disk(built_site):
    """The README says to open site/index.html: its navigation links must open pages
    from disk (with MkDocs' directory URLs, ``getting-started/`` showed the folder's
    listing in Chromium)."""
    site, _ = built_site
    dom = _in_chromium(site / "index.html", """addEventListener("load", () => {
        [...document.querySelectorAll("a.md-nav__link")]
            .find(a => a.textContent.trim() === "Getting started").click(); });""")
    assert "Index of" not in dom, "the link opened a folder listing"
    assert re.search(r'<h1 id="getting-started">Getting started', dom), dom[:2000]


@pytest.mark.parametrize("page", ["getting-started", "tasks", "studies", "api", "cli"])
def test_code_blocks_do_not_scroll_sideways_at_1280_px(built_site, page):
    site, _ = built_site
    dom = _in_chromium(site / f"{page}.html", """addEventListener("load", () => {
        const code = [...document.querySelectorAll("pre > code")];
        document.body.dataset.blocks = code.length;
        document.body.dataset.wide = code.filter(c => c.scrollWidth > c.clientWidth + 1)
            .map(c => c.textContent.split("\\n")[0].slice(0, 60)).join(" | "); });""")
    blocks_, wide = re.search(r'data-blocks="(\d+)" data-wide="([^"]*)"', dom).groups()
    assert int(blocks_) > 0
    assert wide == "", f"{page}.html: code blocks wider than the column: {wide}"


def test_api_signatures_are_formatted_over_lines(built_site):
    """mkdocstrings formats a signature only when Black or Ruff is installed (else one
    truncated line): the docs extra installs Ruff, and the site shows it."""
    import html as html_
    import tomllib

    docs_extra = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]["docs"]
    assert any(re.match(r"(ruff|black)\b", d) for d in docs_extra), docs_extra
    site, _ = built_site
    page = (site / "api.html").read_text(encoding="utf-8")
    signatures = [html_.unescape(re.sub(r"<[^>]+>", "", s)) for s in re.findall(
        r'<div class="doc-signature highlight"><pre>(.*?)</pre>', page, re.S)]
    robustness = next(s for s in signatures if s.startswith("robustness("))
    assert robustness.splitlines()[1].strip() == "formula: str | Formula,", robustness
    long_ = [s for s in signatures if len(s.strip()) > 80]
    assert long_ and all("\n" in s.strip() for s in long_)


def test_the_cli_reference_keeps_capitals():
    text = _docs_script(DOCS / "gen_cli.py").render()
    assert "Table II of a study database: SR and TS per metric" in text
    assert "Write the HTML report" in text and "CSV samples in" in text
