"""The identity of a Python simulator: its code and every value it closes over.

A stored run may only be continued by the simulator that made it. Hashing a function's
source alone let an edited global, closure value or default continue the old run (a
run stopped with ``GAIN = 1.0`` and resumed with ``GAIN = 2.0`` stored half of each),
while a `functools.partial` or a callable instance, whose ``repr`` holds a memory
address, was refused on every resume. `fingerprint` describes a callable by what
decides its results, one line per value, so that a refusal can name what changed:

- the code: the source of the function (of a partial's function, of a bound method's
  function, of a callable instance's class), its code object where there is no source;
- the globals its code reads (a user-written helper function is described the same
  way, recursively), its closure cells, its defaults and keyword-only defaults;
- a partial's positional and keyword arguments; a bound method's or callable
  instance's state (its attributes), and the class attributes of a user class.

Values are rendered canonically (floats by ``repr``, arrays by dtype, shape and a
digest of their bytes, sets sorted, objects through their pickling state), never by
an address. A value whose state cannot be read (an open file, a lock, a C object that
does not pickle, a value too large to hash) is listed in ``unknown``: then the
simulator's identity cannot be established, and a stored run needs an explicit
``version=`` from its author.
"""

from __future__ import annotations

import dis
import functools
import hashlib
import inspect
import math
import sys
import sysconfig
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Fingerprint", "fingerprint", "identity_lines", "unknown_identity", "UNKNOWN"]

_SHORT = 60  # a rendered value longer than this is shown by its digest
_BUDGET = 20_000  # values rendered per simulator before it is "too large to hash"


@dataclass
class Fingerprint:
    """``code``: a digest of the code; ``lines``: ``(what, value)`` pairs of the values
    it closes over (``("global GAIN", "1.0")``); ``unknown``: what could not be read."""

    code: str
    lines: list[tuple[str, str]] = field(default_factory=list)
    unknown: list[str] = field(default_factory=list)

    def digest(self) -> str:
        text = "\n".join([self.code, *(f"{k} = {v}" for k, v in self.lines),
                          *(f"unknown {u}" for u in self.unknown)])
        return _sha(text)


def _sha(text: str | bytes) -> str:
    data = text.encode() if isinstance(text, str) else text
    return hashlib.sha256(data).hexdigest()[:16]


@functools.cache
def _library_roots() -> tuple[str, ...]:
    """Folders of the standard library and installed packages: their functions are
    named, not hashed (their versions are the environment's, not the user's code)."""
    paths = sysconfig.get_paths()
    roots = {paths.get(k) for k in ("stdlib", "platstdlib", "purelib", "platlib")}
    roots |= {p for p in sys.path if p.endswith(("site-packages", "dist-packages"))}
    return tuple(sorted(str(Path(r).resolve()) for r in roots if r))


def _is_library(obj: object) -> bool:
    module = getattr(obj, "__module__", None) or ""
    if module.split(".")[0] in ("stlopt", "builtins") or module in sys.builtin_module_names:
        return True
    code = getattr(obj, "__code__", None)
    filename = code.co_filename if code is not None else None
    if filename is None:
        mod = sys.modules.get(module)
        filename = getattr(mod, "__file__", None)
    if not filename:
        return module != "__main__" and module in sys.modules and not hasattr(
            sys.modules[module], "__file__")
    try:
        resolved = str(Path(filename).resolve())
    except (OSError, ValueError):
        return False
    return resolved.startswith(_library_roots())


def _name(obj: object) -> str:
    module = getattr(obj, "__module__", None) or "?"
    return f"{module}:{getattr(obj, '__qualname__', getattr(obj, '__name__', '?'))}"


class _Unknown(Exception):
    """A value whose state cannot be read: the message says what it is."""


class _Renderer:
    def __init__(self) -> None:
        self.budget = _BUDGET
        self.active: set[int] = set()  # ids on the path being rendered: cycles

    def value(self, v: object, depth: int = 0) -> str:
        self.budget -= 1
        if self.budget < 0:
            raise _Unknown("too large to hash")
        if v is None or isinstance(v, bool | int | str | bytes | complex):
            return _cap(repr(v))
        if isinstance(v, float):
            return repr(v) if math.isfinite(v) else f"float({repr(v)!r})"
        if depth > 12:
            raise _Unknown("nested too deeply to hash")
        if id(v) in self.active:
            return f"<cycle {type(v).__qualname__}>"
        self.active.add(id(v))
        try:
            return self._compound(v, depth)
        finally:
            self.active.discard(id(v))

    def _compound(self, v: object, depth: int) -> str:
        import numpy as np

        if isinstance(v, np.ndarray):
            if v.dtype.hasobject:
                return _cap("array[" + ", ".join(self.value(x, depth + 1)
                                                 for x in v.ravel().tolist()) + "]")
            data = np.ascontiguousarray(v)
            return f"array {data.dtype.str} {tuple(data.shape)} sha256 {_sha(data.tobytes())}"
        if isinstance(v, np.generic):
            return f"{type(v).__name__}({v.item()!r})"
        if isinstance(v, tuple | list):
            inner = ", ".join(self.value(x, depth + 1) for x in v)
            return _cap(f"{type(v).__name__}[{inner}]")
        if isinstance(v, set | frozenset):
            inner = ", ".join(sorted(self.value(x, depth + 1) for x in v))
            return _cap(f"{type(v).__name__}{{{inner}}}")
        if isinstance(v, dict):
            items = sorted(f"{self.value(k, depth + 1)}: {self.value(x, depth + 1)}"
                           for k, x in v.items())
            return _cap(f"{type(v).__name__}{{{', '.join(items)}}}")
        if isinstance(v, types.ModuleType):
            return f"module {v.__name__}"
        if isinstance(v, type):
            return self.klass(v, depth)
        if callable(v) and _is_named(v):
            return f"named {_name(v)}"
        if callable(v) and not _is_plain_instance(v):
            fp = self.callable(v, depth + 1)
            if fp.unknown:
                raise _Unknown("; ".join(fp.unknown))
            return f"{_describe(v)} sha256 {fp.digest()}"
        if hasattr(v, "detach") and hasattr(v, "cpu") and hasattr(v, "numpy"):  # a tensor
            return "tensor " + self.value(v.detach().cpu().numpy(), depth + 1)
        return self.instance(v, depth)

    def instance(self, v: object, depth: int) -> str:
        """An object by its pickling state (what defines it, without its address)."""
        cls = type(v)
        try:
            reduced = v.__reduce_ex__(4)
        except Exception as exc:  # an open file, a lock, a C object that does not pickle
            raise _Unknown(f"a {cls.__module__}.{cls.__qualname__}, whose state cannot be "
                           f"read ({type(exc).__name__}: {exc})") from None
        if isinstance(reduced, str):  # a module-level singleton, pickled by name
            return f"{cls.__module__}.{reduced}"
        parts = list(reduced) + [None] * (6 - len(reduced))
        ctor, args, state, listitems, dictitems = parts[:5]
        shown = [self.klass(cls, depth)]
        if ctor is not None and getattr(ctor, "__name__", "") not in ("__newobj__",
                                                                       "_reconstructor"):
            shown.append(f"made by {_name(ctor)}")
        rest = [a for a in (args or ()) if a is not cls]
        if rest:
            shown.append("args " + self.value(tuple(rest), depth + 1))
        if state is not None:
            shown.append("state " + self.value(state, depth + 1))
        if listitems is not None:
            shown.append("items " + self.value(list(listitems), depth + 1))
        if dictitems is not None:
            shown.append("entries " + self.value(dict(dictitems), depth + 1))
        return _cap(" ".join(shown))

    def klass(self, cls: type, depth: int) -> str:
        if _is_library(cls):
            return f"class {_name(cls)}"
        fp = Fingerprint(_source_digest(cls))
        for key, attr in sorted(vars(cls).items()):
            if key.startswith("__") and key.endswith("__") and key != "__call__":
                continue
            target = attr.__func__ if isinstance(attr, classmethod | staticmethod) else attr
            if isinstance(target, types.FunctionType):
                inner = self.callable(target, depth + 1)
                fp.lines += [(f"{key}: {k}", v) for k, v in inner.lines]
                fp.unknown += [f"{key}: {u}" for u in inner.unknown]
            elif not isinstance(target, property | types.MemberDescriptorType
                                | types.GetSetDescriptorType):
                fp.lines.append((f"class attribute {key}", self.value(target, depth + 1)))
        if fp.unknown:
            raise _Unknown("; ".join(fp.unknown))
        return f"class {_name(cls)} sha256 {fp.digest()}"

    def callable(self, fn: object, depth: int = 0) -> Fingerprint:
        """The fingerprint of any callable: function, partial, bound method, instance."""
        if isinstance(fn, functools.partial):
            inner = self.callable(fn.func, depth + 1)
            out = Fingerprint(inner.code, list(inner.lines), list(inner.unknown))
            for i, a in enumerate(fn.args):
                self._put(out, f"partial argument {i + 1}", a, depth)
            for k, a in sorted(fn.keywords.items()):
                self._put(out, f"partial keyword {k}", a, depth)
            return out
        if isinstance(fn, types.MethodType):
            inner = self.callable(fn.__func__, depth + 1)
            out = Fingerprint(inner.code, list(inner.lines), list(inner.unknown))
            self._put(out, "self", fn.__self__, depth)
            return out
        if isinstance(fn, types.FunctionType):
            return self.function(fn, depth)
        if _is_named(fn):
            return Fingerprint(f"named {_describe(fn)}")
        # a callable instance: its class (code and class attributes) and its state
        out = Fingerprint(_source_digest(type(fn)))
        try:
            out.lines.append(("class", self.klass(type(fn), depth + 1)))
        except _Unknown as exc:
            out.unknown.append(f"its class {_name(type(fn))}: {exc}")
        self._put(out, "instance", fn, depth)
        return out

    def function(self, fn: types.FunctionType, depth: int) -> Fingerprint:
        if _is_library(fn):
            return Fingerprint(f"named {_name(fn)}")
        out = Fingerprint(_source_digest(fn))
        for name in sorted(_global_names(fn.__code__)):
            if name in fn.__globals__:
                value = fn.__globals__[name]
                if isinstance(value, types.ModuleType):
                    continue  # a module by name: what it holds is the environment's
                self._put(out, f"global {name}", value, depth)
        for name, cell in zip(fn.__code__.co_freevars, fn.__closure__ or (), strict=True):
            try:
                value = cell.cell_contents
            except ValueError:  # an empty cell: a name assigned after the function
                out.lines.append((f"closure {name}", "<unassigned>"))
                continue
            self._put(out, f"closure {name}", value, depth)
        names = fn.__code__.co_varnames[:fn.__code__.co_argcount]
        for name, value in zip(names[len(names) - len(fn.__defaults__ or ()):],
                               fn.__defaults__ or (), strict=True):
            self._put(out, f"default {name}", value, depth)
        for name, value in sorted((fn.__kwdefaults__ or {}).items()):
            self._put(out, f"default {name}", value, depth)
        return out

    def _put(self, out: Fingerprint, what: str, value: object, depth: int) -> None:
        """One line for ``value``, or, for a user function or an object with
        attributes, one line per thing in it (so that a refusal names the global a
        helper reads, or the attribute of an instance, that changed)."""
        try:
            if id(value) not in self.active and depth < 12:
                if isinstance(value, types.FunctionType) and not _is_library(value):
                    self.active.add(id(value))
                    try:
                        inner = self.function(value, depth + 1)
                    finally:
                        self.active.discard(id(value))
                    out.lines.append((f"{what}: code", f"{_name(value)} sha256 {inner.code}"))
                    out.lines += [(f"{what}: {k}", v) for k, v in inner.lines]
                    out.unknown += [f"{what}: {u}" for u in inner.unknown]
                    return
                attrs = _attributes(value)
                if attrs is not None:
                    out.lines.append((f"{what}", f"an instance of {_name(type(value))}"))
                    self.active.add(id(value))
                    try:
                        for key, attr in attrs:
                            self._put(out, f"{what}.{key}", attr, depth + 1)
                    finally:
                        self.active.discard(id(value))
                    return
            shown = self.value(value, depth + 1)
        except _Unknown as exc:
            out.unknown.append(f"{what} ({exc})")
            return
        out.lines.append((what, shown))


def _attributes(v: object) -> list[tuple[str, object]] | None:
    """The attributes of an instance of a user class (its ``__dict__`` and slots),
    sorted; None for anything else (rendered whole)."""
    cls = type(v)
    if isinstance(v, type | types.ModuleType | types.FunctionType | functools.partial
                  | types.MethodType) or _is_library(cls) or cls.__reduce_ex__ is not \
            object.__reduce_ex__ or getattr(cls, "__reduce__", None) is not object.__reduce__:
        return None
    if getattr(cls, "__getstate__", object.__getstate__) is not object.__getstate__:
        return None  # the class says what its state is: rendered through pickling
    out = dict(getattr(v, "__dict__", {}) or {})
    for klass in cls.__mro__:
        for slot in getattr(klass, "__slots__", ()) or ():
            if isinstance(slot, str) and slot not in ("__dict__", "__weakref__") \
                    and hasattr(v, slot):
                out[slot] = getattr(v, slot)
    return sorted(out.items())


def _is_named(fn: object) -> bool:
    """A callable of the standard library or an installed package (a builtin, a numpy
    ufunc): named, not hashed; its behaviour is the environment's."""
    if isinstance(fn, types.BuiltinFunctionType | types.BuiltinMethodType
                  | types.MethodWrapperType | types.WrapperDescriptorType
                  | types.MethodDescriptorType | types.ClassMethodDescriptorType):
        bound = getattr(fn, "__self__", None)
        return bound is None or isinstance(bound, types.ModuleType)
    if isinstance(fn, types.FunctionType):
        return _is_library(fn)
    return (_is_plain_instance(fn) and _is_library(type(fn))
            and isinstance(getattr(fn, "__name__", None), str))


def _is_plain_instance(v: object) -> bool:
    """A callable object that is neither a function, method, partial, class nor builtin
    (an instance with ``__call__``): its state decides its results."""
    return not isinstance(v, types.FunctionType | types.MethodType | functools.partial
                          | types.BuiltinFunctionType | types.BuiltinMethodType | type
                          | types.MethodWrapperType | types.WrapperDescriptorType
                          | types.MethodDescriptorType | types.ClassMethodDescriptorType)


def _describe(fn: object) -> str:
    if isinstance(fn, functools.partial):
        return f"partial({_describe(fn.func)})"
    if isinstance(fn, types.MethodType):
        return f"method {_name(fn.__func__)}"
    if _is_plain_instance(fn):
        return f"instance of {_name(type(fn))}"
    return f"function {_name(fn)}"


def _cap(text: str) -> str:
    return text if len(text) <= _SHORT else f"sha256 {_sha(text)} ({len(text)} chars)"


def _source_digest(obj: object) -> str:
    try:
        return _sha(inspect.getsource(obj))
    except (OSError, TypeError):
        code = getattr(obj, "__code__", None)
        if code is None:
            return f"named {_name(obj)}"
        return "code " + _sha(repr(_code_parts(code)))


def _code_parts(code: types.CodeType) -> tuple[object, ...]:
    """A code object without its source, by what it does (no addresses, no line
    numbers): the bytecode, constants (nested code too) and names."""
    consts = tuple(_code_parts(c) if isinstance(c, types.CodeType) else repr(c)
                   for c in code.co_consts)
    return (code.co_code, consts, code.co_names, code.co_varnames, code.co_freevars)


def _global_names(code: types.CodeType) -> set[str]:
    """The global names a code object (and the code nested in it) loads."""
    out: set[str] = set()
    for ins in dis.get_instructions(code):
        if ins.opname in ("LOAD_GLOBAL", "LOAD_NAME") and isinstance(ins.argval, str):
            out.add(ins.argval)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            out |= _global_names(const)
    return out


def fingerprint(fn: Callable[..., object]) -> Fingerprint:
    """What decides ``fn``'s results: its code and the values it closes over."""
    return _Renderer().callable(fn)


UNKNOWN = "stlopt: identity unknown:"  # marks a task text whose runs cannot be stored


def identity_lines(fn: Callable[..., object], fn_batch: Callable[..., object] | None,
                   dt: float | None, version: str | None) -> list[str]:
    """The comment lines of a Python task's text that make its runs' identity: the code
    digests (the line stlopt wrote before, so a function that closes over nothing keeps
    its stored runs), then one line per value closed over; what cannot be read is
    marked `UNKNOWN` (`unknown_identity` refuses to store such a run), or, with
    ``version=``, named and left to the version."""
    import json

    main = fingerprint(fn)
    batch = fingerprint(fn_batch) if fn_batch is not None else None
    out = [f"# simulate source sha256 {main.code}; simulate_batch "
           f"{batch.code if batch is not None else 'none'}; dt {dt}"]
    if version is not None:
        out.append(f"# simulate version = {json.dumps(version)}")
    for role, fp in (("simulate", main), ("simulate_batch", batch)):
        if fp is None:
            continue
        out += [f"# {role} {what} = {value}" for what, value in fp.lines]
        for what in fp.unknown:
            out.append(f"# {UNKNOWN} {role} {what}" if version is None else
                       f"# {role} {what}: not hashed, version {json.dumps(version)} "
                       "stands for it")
    return [line.replace("\n", " ").replace("\r", " ") for line in out]


def unknown_identity(text: str | None) -> list[str]:
    """What makes a Python task's identity unknown (empty: it is established)."""
    if not text:
        return []
    mark = f"# {UNKNOWN} "
    return [line[len(mark):] for line in text.splitlines() if line.startswith(mark)]
