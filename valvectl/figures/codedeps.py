"""Which ``valvectl`` modules a piece of code really uses: the Make prerequisites of the
figure steps, the figures and the report.

Computed from the import statements (parsed with :mod:`ast`, nothing is imported), so a
step reruns exactly when a module it can execute changes:

- in the module of a step (or of the figure registry) only the function itself counts:
  the module's top-level statements, the function, and the module's functions and
  classes it names (transitively) -- so ``waits.laminar`` does not depend on the Fréchet
  fit that ``waits.fit`` imports;
- every other module counts whole: all its imports, also those inside functions (heavy
  imports live there), except under ``if TYPE_CHECKING:``;
- importing ``a.b.c`` runs ``a/__init__.py`` and ``a/b/__init__.py``: they count too;
- ``importlib.import_module("valvectl.x")`` counts; with an f-string such as
  ``f"valvectl.video.sources.{name}"`` every module under that prefix counts.

Known limit: in the step's (or the registry's) own module, a top-level table is not
followed (``FIGURES`` names every draw function; the runner picks one entry, which is the
entry point itself): a step function must call the module's functions it uses directly,
not through a module-level table of functions. ``tests/test_figures_codedeps.py`` runs
steps and checks every module they load is a prerequisite.

Only the package's own modules are followed (numpy, numba, ... are the environment's,
pinned by the install). Files are found beside this package, so it works the same from a
source checkout and from an installed wheel. (This module reads the package's own source,
not data: it is build tooling, not :mod:`valvectl.io`.)
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Iterable
from pathlib import Path

PACKAGE = "valvectl"
_ROOT = Path(__file__).resolve().parents[1]  # .../valvectl


def module_file(name: str) -> Path | None:
    """The source file of module ``name`` (``valvectl.x.y``), or None if there is none."""
    parts = name.split(".")
    if parts[0] != PACKAGE:
        return None
    base = _ROOT.joinpath(*parts[1:])
    for p in (base / "__init__.py", base.with_suffix(".py")):
        if p.is_file():
            return p
    return None


def _is_package(name: str) -> bool:
    f = module_file(name)
    return f is not None and f.name == "__init__.py"


@functools.cache
def _all_modules() -> tuple[str, ...]:
    out = []
    for p in sorted(_ROOT.rglob("*.py")):
        rel = p.relative_to(_ROOT.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out.append(".".join(parts))
    return tuple(out)


@functools.cache
def _tree(name: str) -> ast.Module:
    f = module_file(name)
    if f is None:
        raise ModuleNotFoundError(f"no module {name!r} in {_ROOT}", name=name)
    return ast.parse(f.read_text(encoding="utf-8"), filename=str(f))


def _type_checking(node: ast.AST) -> bool:
    t = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING")
        or (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"))


def _walk(nodes: Iterable[ast.AST]):
    """``ast.walk`` over ``nodes`` skipping ``if TYPE_CHECKING:`` bodies."""
    todo = list(nodes)
    while todo:
        node = todo.pop()
        if _type_checking(node):
            todo.extend(node.orelse)
            continue
        yield node
        todo.extend(ast.iter_child_nodes(node))


def _imports(nodes: Iterable[ast.AST], module: str) -> set[str]:
    """The package's modules imported by the statements ``nodes`` of ``module``."""
    out: set[str] = set()
    for node in _walk(nodes):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = _import_base(node, module)
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names
                       if module_file(f"{base}.{a.name}") is not None)
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.func, ast.Attribute | ast.Name)
              and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"):
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                out.add(arg.value)
            elif (isinstance(arg, ast.JoinedStr) and arg.values
                  and isinstance(arg.values[0], ast.Constant)):
                prefix = str(arg.values[0].value)
                out.update(m for m in _all_modules() if m.startswith(prefix))
    return {m for m in out if m.split(".")[0] == PACKAGE and module_file(m) is not None}


def _with_parents(names: Iterable[str]) -> set[str]:
    out = set()
    for n in names:
        parts = n.split(".")
        out.update(".".join(parts[:i]) for i in range(1, len(parts) + 1))
    return out


_DEF = ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef
_TOP = "<top>"


@functools.cache
def _defs(module: str) -> dict[str, ast.AST]:
    """Top-level functions and classes of ``module`` by name."""
    return {n.name: n for n in _tree(module).body if isinstance(n, _DEF)}


_FUNC = ast.FunctionDef | ast.AsyncFunctionDef


def _node(module: str, item: str) -> ast.AST:
    cls, _, meth = item.partition(".")
    node = _defs(module)[cls]
    if meth:
        node = next(n for n in node.body if isinstance(n, _FUNC) and n.name == meth)
    return node


@functools.cache
def _facts(module: str, item: str, only: frozenset[str] | None = None
           ) -> tuple[frozenset[str], frozenset[tuple[str, str]], frozenset[str]]:
    """What ``item`` of ``module`` uses: ``(modules, (module, item) pairs, attribute
    names)``. ``item`` is ``<top>`` (the module's top-level statements, run on import;
    of its own functions and classes only those in ``only`` when given), a function or
    class name (a class: its decorators, bases and class-level statements, its dunder
    methods) or ``Class.method``."""
    if item == _TOP:
        nodes = [n for n in _tree(module).body if not isinstance(n, _DEF)]
    else:
        node = _node(module, item)
        if isinstance(node, ast.ClassDef):
            nodes = [*node.decorator_list, *node.bases, *(k.value for k in node.keywords),
                     *(n for n in node.body if not isinstance(n, _FUNC))]
        else:
            nodes = [node]
    defs = _defs(module)
    if only is not None:
        defs = {k: v for k, v in defs.items() if k in only}
    mods = _imports(nodes, module)
    items: set[tuple[str, str]] = set()
    attrs: set[str] = set()
    for node in _walk(nodes):
        if isinstance(node, ast.ImportFrom):
            base = _import_base(node, module)
            if module_file(base) is None:
                continue
            for a in node.names:
                if a.name == "*":
                    items.update((base, d) for d in _defs(base))
                elif a.name in _defs(base):
                    items.add((base, a.name))
        elif isinstance(node, ast.Attribute):
            attrs.add(node.attr)
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id in ("getattr", "hasattr") and len(node.args) > 1
              and isinstance(node.args[1], ast.Constant)
              and isinstance(node.args[1].value, str)):
            attrs.add(node.args[1].value)
        elif isinstance(node, ast.Name) and node.id in defs:
            items.add((module, node.id))
    if item != _TOP and isinstance(_node(module, item), ast.ClassDef):
        items.update((module, f"{item}.{n.name}") for n in _node(module, item).body
                     if isinstance(n, _FUNC) and n.name.startswith("__")
                     and n.name.endswith("__"))
    return frozenset(mods), frozenset(items), frozenset(attrs)


@functools.cache
def _callables(module: str) -> dict[str, tuple[str, ...]]:
    """``name -> items`` of the module's functions, classes and methods, for lookups by
    attribute name (``mod.f()``, ``obj.method()``)."""
    out: dict[str, list[str]] = {}
    for name, node in _defs(module).items():
        out.setdefault(name, []).append(name)
        if isinstance(node, ast.ClassDef):
            for n in node.body:
                if isinstance(n, _FUNC):
                    out.setdefault(n.name, []).append(f"{name}.{n.name}")
    return {k: tuple(v) for k, v in out.items()}


class _Reach:
    """Fixed point over ``(module, item)`` pairs (see :func:`_facts`): a function or a
    method also counts when its name is used as an attribute by code already reached (a
    method only when its class is reached)."""

    def __init__(self, entry: str | None = None):
        self.entry = entry          # its top level follows only the functions it calls
        self.done: set[tuple[str, str]] = set()
        self.todo: list[tuple[str, str]] = []
        self.attrs: set[str] = set()
        self.modules: set[str] = set()

    def add(self, module: str, item: str = _TOP) -> None:
        if module_file(module) is None:
            return
        for p in _with_parents([module]):
            if (p, _TOP) not in self.done:
                self.done.add((p, _TOP))
                self.todo.append((p, _TOP))
        if (module, item) not in self.done:
            self.done.add((module, item))
            self.todo.append((module, item))

    def _attr_items(self, module: str, names) -> None:
        table = _callables(module)
        for name in names:
            for item in table.get(name, ()):
                cls, _, meth = item.partition(".")
                if not meth or (module, cls) in self.done:
                    self.add(module, item)

    def run(self) -> set[str]:
        while self.todo:
            module, item = self.todo.pop()
            only = None
            if item == _TOP and module == self.entry:
                top = [n for n in _tree(module).body if not isinstance(n, _DEF)]
                only = frozenset(n.func.id for n in _walk(top) if isinstance(n, ast.Call)
                                 and isinstance(n.func, ast.Name))
            mods, items, attrs = _facts(module, item, only)
            for m in mods:
                self.add(m)
            for it in items:
                self.add(*it)
            new = attrs - self.attrs
            self.attrs |= new
            if module not in self.modules:     # a module just reached: all names so far
                self.modules.add(module)
                self._attr_items(module, self.attrs)
            elif "." not in item and item != _TOP and isinstance(_node(module, item),
                                                                 ast.ClassDef):
                self._attr_items(module, self.attrs)  # a class just reached: its methods
            if new:                             # new names: in every module reached
                for m in self.modules:
                    self._attr_items(m, new)
        return {m for m, _ in self.done}


def _import_base(node: ast.ImportFrom, module: str) -> str:
    if not node.level:
        return node.module or ""
    pkg = module if _is_package(module) else module.rpartition(".")[0]
    parts = pkg.split(".")
    parts = parts[:len(parts) - (node.level - 1)]
    return ".".join(parts + ([node.module] if node.module else []))


def closure(modules: Iterable[str]) -> set[str]:
    """Modules that importing ``modules`` and using all of them can execute: their parent
    packages and everything they import, transitively (the named modules whole)."""
    r = _Reach()
    for m in modules:
        r.add(m)
        for d, node in (_defs(m) if module_file(m) else {}).items():
            r.add(m, d)
            for n in node.body if isinstance(node, ast.ClassDef) else ():
                if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef):
                    r.add(m, f"{d}.{n.name}")
    return r.run()


def function_modules(module: str, func: str, *,
                     also: Iterable[tuple[str, str]] = ()) -> set[str]:
    """Modules that running ``module.func`` can execute: ``module`` (its top level runs on
    import; of its functions and classes only those ``func`` names, transitively), the
    functions, classes and modules those import and name, transitively; a method counts
    when its name is used as an attribute somewhere in that code. ``also``: more
    ``(module, function)`` entry points (e.g. the runner that calls ``func``)."""
    if func not in _defs(module):
        raise ValueError(f"{module} has no function {func!r}")
    r = _Reach(entry=module)
    r.add(module, func)
    for m, f in also:
        if f not in _defs(m):
            raise ValueError(f"{m} has no function {f!r}")
        r.add(m, f)
    return r.run()


def files(modules: Iterable[str]) -> tuple[Path, ...]:
    """Source files of ``modules``, sorted."""
    return tuple(sorted(p for p in (module_file(m) for m in modules) if p is not None))
