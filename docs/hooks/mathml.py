"""MkDocs hook: the pages' TeX formulas become MathML when the site is built.

The pages write formulas as ``$...$`` (inline) and ``$$...$$`` (display).
``pymdownx.arithmatex`` (generic mode) keeps them away from Markdown and leaves them as
``<span class="arithmatex">\\(...\\)</span>`` and ``<div class="arithmatex">\\[...\\]</div>``;
this hook replaces each by the MathML that ``latex2mathml`` makes of it, which Chromium and
Firefox typeset natively: no script and no network, when the site is built or read.

No formula is ever left as TeX, or silently mistranslated where that can be seen. A formula
latex2mathml cannot convert faithfully fails the build with the page, the line and the
formula: an environment it does not know (it drops ``\\begin{aligned}`` and prints the
``&``: write ``split``), a row spacing ``\\\\[6pt]`` (it prints "[6pt]"), a line break
outside an environment, an unknown macro (it prints its name), an ``\\operatorname`` with
a digit (it spells the name as italic variables: write ``\\mathrm{expm1}``), or a
``mathvariant`` Chromium ignores. So does TeX left in a page outside code: a ``$``,
``\\(``, ``\\[`` or ``\\begin`` that arithmatex did not take as a formula (a literal dollar
sign in prose is written ``&#36;``).

MathML Core (Chromium's MathML) spaces operators by its own dictionary, not by TeX's
classes, and lacks parts of MathML that latex2mathml writes, so the MathML is adjusted to
look as TeX would: a unary minus or a lone ``\\wedge`` has no space around it, nor a
function name (``\\max``, ``\\log``, ``\\operatorname{hrz}``) before a parenthesis;
``\\infty`` and ``\\dots`` are ordinary symbols, ``|`` does not stretch, capital Greek
is upright, named spaces become lengths, ``\\hat`` and ``\\tilde`` get the spacing
accents, and a prime follows its base rather than being a superscript (a superscript prime
is a speck in a text font). A small stylesheet (``assets/stylesheets/mathml.css``, made
here) asks for a math font where the reader has one and aligns the columns of ``cases``
and ``split``.
"""

from __future__ import annotations

import html
import re
import xml.etree.ElementTree as ET
from typing import Any

from latex2mathml import commands
from latex2mathml.converter import convert
from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

STYLESHEET = "assets/stylesheets/mathml.css"
CSS = """\
/* Made by docs/hooks/mathml.py. Formulas are MathML, typeset by the browser. */
/* A font with an OpenType MATH table stretches fences and sets scripts well; the browser's
   own `math` family is often a text font (on Linux in particular). These serif faces have a
   smaller x-height than the page's sans-serif text, hence the size. */
math {
  font-family: "STIX Two Math", "Cambria Math", "Latin Modern Math", "TeX Gyre Termes Math",
    "DejaVu Math TeX Gyre", math;
  font-size: 1.1em;
}
/* MathML Core has no columnalign, and Chromium lays out an mtd's children as blocks, which
   only the -webkit- alignments move (Firefox reads columnalign itself). */
mtd[columnalign="left"] { text-align: -webkit-left; }
mtd[columnalign="right"] { text-align: -webkit-right; }
/* split: its columns meet at the & (latex2mathml's columnspacing, which Core lacks) */
mtable[columnspacing="0em"] > mtr > mtd { padding-left: 0; padding-right: 0; }
/* a displayed formula scrolls sideways when it is too wide (the theme's overflow: auto),
   never up and down for a glyph that reaches past its box */
.md-typeset div.arithmatex { overflow-y: hidden; padding: 0.2em 0; }
"""

NS = "http://www.w3.org/1998/Math/MathML"
ET.register_namespace("", NS)

# what arithmatex (generic mode) makes of $...$ and $$...$$; the TeX in them is escaped HTML
_FORMULA = re.compile(r'<(?P<tag>span|div) class="arithmatex">(?P<tex>[^<]*)</(?P=tag)>')
_ENVIRONMENT = re.compile(r"\\begin\s*\{([^}]*)\}")
_ROW_SPACING = re.compile(r"\\\\\[")
# environments latex2mathml turns into a table (cases, split, matrix, ...)
_ENVIRONMENTS = frozenset(m.lstrip("\\") for m in commands.MATRICES)
# MathML Core has no named spaces (latex2mathml writes one for \!)
_NAMED_SPACES = {
    "veryverythinmathspace": 0.056, "verythinmathspace": 0.111, "thinmathspace": 0.167,
    "mediummathspace": 0.222, "thickmathspace": 0.278, "verythickmathspace": 0.333,
    "veryverythickmathspace": 0.389,
}
_WORD = re.compile(r"[A-Za-z]{2,}")  # a function name: max, log, hrz, sign, ...
# TeX's classes of the symbols the pages use, for its spacing rules
_BIN = frozenset("+\u2212\u00b1\u2213\u00d7\u00b7\u22c5\u2217\u2218\u2227\u2228\u2229\u222a"
                 "\u2216")
_REL = frozenset("=<>:\u2208\u2209\u2260\u2264\u2265\u2248\u2261\u2192\u2190\u21a6\u21d2\u21d4"
                 "\u223c")
_LARGE = frozenset("\u2211\u220f\u22c0\u22c1\u22c2\u22c3\u222b")
_OPEN = frozenset("([{\u2308\u230a\u27e8")
_CLOSE = frozenset(")]}\u2309\u230b\u27e9")
_PUNCT = frozenset(",;")
_ORDINARY = frozenset("\u221e\u2026./")  # ordinary in TeX, an <mo> from latex2mathml
_ACCENTS = {"^": "\u02c6", "~": "\u02dc"}  # ASCII stand-ins for the spacing accents
_PRIMES = frozenset("\u2032\u2033\u2034")
_CAPITAL_GREEK = re.compile("[\u0391-\u03a9]")
_ROWS = frozenset({"math", "mrow", "mtd", "mstyle", "msqrt", "mpadded", "mphantom", "menclose"})
_SCRIPTS = frozenset({"msub", "msup", "msubsup", "munder", "mover", "munderover"})
_THIN = "0.167em"
# where raw TeX could hide in a page's HTML once its formulas are converted
_CODE = re.compile(r"<(pre|code)\b.*?</\1>", re.S)
_MATHML = re.compile(r"<math\b.*?</math>", re.S)
_RAW_TEX = re.compile(r"\$|\\[()[\]]|\\begin\b")


class FormulaError(ValueError):
    """latex2mathml cannot convert this formula faithfully."""


def _name(element: ET.Element) -> str:
    return element.tag.rpartition("}")[2]


def _check(tree: ET.Element, mathml: str) -> None:
    if "\\" in mathml:  # latex2mathml writes every symbol it knows as a character reference
        unknown = sorted(set(re.findall(r"\\[A-Za-z]+|\\.", mathml)))
        raise FormulaError(f"latex2mathml does not know {', '.join(unknown)} "
                           "(it would print the name)")
    for element in tree.iter():
        name = _name(element)
        if element.get("mathvariant", "normal") != "normal":
            raise FormulaError(f"mathvariant={element.get('mathvariant')} is not in MathML "
                               "Core (Chromium shows plain letters); \\mathbf gives bold")
        if element.get("linebreak"):
            raise FormulaError("a line break \\\\ outside an environment (MathML Core "
                               "does not break lines); use {split} or {cases}")
        if name == "mo" and not (element.text or "").strip() and not len(element):
            raise FormulaError("latex2mathml spells an \\operatorname whose name has a digit "
                               "or a space as italic variables; write \\mathrm{...}")


def _core(element: ET.Element) -> ET.Element | None:
    """The <mo> of an operator, alone or with scripts (an embellished operator)."""
    name = _name(element)
    if name == "mo" or (name == "mi" and _WORD.fullmatch(element.text or "")):
        return element  # \log is an <mi> from latex2mathml, \max an <mo>
    if len(element) and (name in _SCRIPTS or (name == "mrow" and len(element) == 1)):
        return _core(element[0])
    return None


def _kind(element: ET.Element) -> str:
    """TeX's class of an atom: ord, op, bin, rel, open, close, punct, bar or space."""
    core = _core(element)
    if core is None:
        blank = not (element.text or "").strip(" \u00a0") and not len(element)
        space = _name(element) == "mspace" or (_name(element) == "mtext" and blank)
        return "space" if space else "ord"
    text = (core.text or "").strip()
    for kind, symbols in (("bin", _BIN), ("rel", _REL), ("op", _LARGE), ("open", _OPEN),
                          ("close", _CLOSE), ("punct", _PUNCT)):
        if text in symbols:
            return kind
    return "op" if _WORD.fullmatch(text) else "bar" if text == "|" else "ord"


def _space(core: ET.Element, left: str, right: str) -> None:
    core.set("lspace", left)
    core.set("rspace", right)


def _row(children: list[ET.Element]) -> None:
    """TeX's spacing, where MathML Core's operator dictionary gives another."""
    atoms = [(child, _kind(child)) for child in children]
    atoms = [(child, kind) for child, kind in atoms if kind != "space"]
    kinds = [kind for _, kind in atoms]
    bars = 0
    for i, (child, kind) in enumerate(atoms):
        core = _core(child)
        before = kinds[i - 1] if i else None
        after = kinds[i + 1] if i + 1 < len(kinds) else None
        if core is None:
            continue
        if kind == "bar":  # \lvert, \rvert, |: a fence that does not stretch
            bars += 1
            kinds[i] = "open" if bars % 2 else "close"
            core.set("stretchy", "false")
            _space(core, "0", "0")
        elif kind == "bin" and (before in (None, "bin", "op", "rel", "open", "punct")
                                or after in (None, "rel", "close", "punct")):
            kinds[i] = "ord"  # a unary minus, a lone \wedge: no space either side
            _space(core, "0", "0")
        elif kind == "op":  # \max, \log, \operatorname{hrz}, \sum, \bigwedge
            core.tag = f"{{{NS}}}mo"
            _space(core, "0" if before in (None, "op", "bin", "rel", "open", "punct")
                   else _THIN,
                   "0" if after in (None, "open", "rel", "close", "punct") else _THIN)
        # TeX puts space between atoms only: none before the first or after the last
        if before is None:
            core.set("lspace", "0")
        if after is None:
            core.set("rspace", "0")


def _for_core(tree: ET.Element) -> None:
    """Adjust latex2mathml's MathML to what MathML Core renders as TeX would."""
    for element in tree.iter():
        name, text = _name(element), element.text or ""
        width = element.get("width", "")
        if width.removeprefix("negative") in _NAMED_SPACES:
            em = _NAMED_SPACES[width.removeprefix("negative")]
            element.set("width", f"{-em if width.startswith('negative') else em}em")
        if name == "mi" and not len(element) and _CAPITAL_GREEK.fullmatch(text):
            element.set("mathvariant", "normal")  # TeX's capital Greek is upright
        elif name == "mo" and text in _ORDINARY:
            element.tag = f"{{{NS}}}mi"
            element.attrib.clear()
        elif name == "mi" and text == ":":
            element.tag = f"{{{NS}}}mo"  # a relation in TeX
        elif name == "mover" and len(element) == 2 and (element[1].text or "") in _ACCENTS:
            element[1].text = _ACCENTS[element[1].text or ""]
        # k' is msup(mi k, mi PRIME): the prime, a raised glyph, goes after its base
        if (name == "msup" and len(element) == 2 and not len(element[1])
                and (element[1].text or "") in _PRIMES):
            element.tag, element[1].tag = f"{{{NS}}}mrow", f"{{{NS}}}mo"
            element[1].attrib.clear()
            _space(element[1], "0", "0")
    for parent in tree.iter():
        name = _name(parent)
        if name in _ROWS:
            _row(list(parent))
        else:  # a script, or a fraction's part, is a formula of its own
            for child in list(parent)[1 if name in _SCRIPTS else 0:]:
                _row([child])


def to_mathml(tex: str, display: bool) -> str:
    """The MathML of one formula (TeX without its delimiters), or FormulaError."""
    for env in _ENVIRONMENT.findall(tex):
        if env.strip() not in _ENVIRONMENTS:
            raise FormulaError(f"latex2mathml does not know the environment {{{env}}} "
                               f"(it knows {', '.join(sorted(_ENVIRONMENTS))}; for "
                               "{aligned} write {split})")
    if _ROW_SPACING.search(tex):
        raise FormulaError("latex2mathml does not read a row spacing such as \\\\[6pt] "
                           "(it would print it); write \\\\ alone")
    try:
        mathml = convert(tex, display="block" if display else "inline")
    except Exception as exc:  # latex2mathml raises its own errors, and some plain ones
        raise FormulaError(f"latex2mathml cannot convert it: {type(exc).__name__}: {exc}"
                           ) from exc
    try:
        tree = ET.fromstring(mathml)
    except ET.ParseError as exc:
        raise FormulaError(f"latex2mathml made malformed MathML of it ({exc}): {mathml}"
                           ) from exc
    _check(tree, mathml)
    _for_core(tree)
    return ET.tostring(tree, encoding="unicode", short_empty_elements=True)


class _Lines:
    """The page's line of each formula, found in order in its Markdown."""

    def __init__(self, markdown: str) -> None:
        self.markdown, self.at = markdown, 0

    def __call__(self, tex: str) -> str:
        for written in (f"${tex}$", f"\\({tex}\\)", tex.strip()):  # $x$ rather than an x
            at = self.markdown.find(written, self.at)
            if at < 0:
                at = self.markdown.find(written)
            if at >= 0:
                self.at = at + 1
                return f":{self.markdown.count(chr(10), 0, at) + 1}"
        return ""


def on_config(config: Any, **_: Any) -> Any:
    if STYLESHEET not in config.extra_css:
        config.extra_css.append(STYLESHEET)
    return config


def on_files(files: Any, config: Any, **_: Any) -> Any:
    files.append(File.generated(config, STYLESHEET, content=CSS))
    return files


def on_page_content(html_text: str, page: Any, **_: Any) -> str:
    """Every formula of the page as MathML; the build fails on one that cannot be."""
    where = page.file.src_uri
    line = _Lines(page.markdown or "")
    problems: list[str] = []

    def replace(match: re.Match[str]) -> str:
        tag, delimited = match["tag"], html.unescape(match["tex"]).strip()
        bare = tag == "div" and delimited.startswith("\\begin")  # \begin{..}..\end{..}
        tex = delimited if bare else delimited[2:-2]
        here = f"{where}{line(tex)}"
        ends = ("\\(", "\\)") if tag == "span" else ("\\[", "\\]")
        if not bare and (delimited[:2], delimited[-2:]) != ends:
            problems.append(f"{here}: an arithmatex {tag} this hook does not know: "
                            f"{delimited}")
            return match[0]
        try:
            mathml = to_mathml(tex, display=tag == "div")
        except FormulaError as exc:
            problems.append(f"{here}: {exc}\n    formula: {tex.strip()}")
            return match[0]
        return f'<div class="arithmatex">{mathml}</div>' if tag == "div" else mathml

    out = _FORMULA.sub(replace, html_text)
    if not problems:
        prose = _MATHML.sub("", _CODE.sub("", out))
        for m in _RAW_TEX.finditer(prose):
            context = html.unescape(prose[max(0, m.start() - 40):m.end() + 40]).strip()
            problems.append(f"{where}: TeX that is not a formula (arithmatex did not take "
                            f"it; a literal dollar sign is written &#36;): ...{context}...")
    if problems:
        raise PluginError("formulas that cannot be typeset as MathML:\n"
                          + "\n".join(problems))
    return out
