"""The package's layout is its architecture: layers whose imports point down, no import circle,
short modules, and the quarantined experimental package imported by nobody outside it.

The import graph is read from the source (every ``import``, the ones inside functions too), so a
lazy import that climbs a layer or closes a circle fails here as well."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "jaxpd"

# Bottom to top. A module may import its own layer and the layers below it, never above.
LAYERS = {
    "checks": 0,
    "io": 0,
    "version": 0,
    "model": 1,
    "solve": 2,
    "figures": 3,
    "studies": 4,
    "inference": 5,
    "cli": 6,
    "experimental": 6,
}
TOP_LEVEL_MODULES = 6
MAX_LINES = 400
MAX_FUNCTION_LINES = 80  # a function a reader takes in at once: longer ones are cut along their steps
MAX_PARAMETERS = 12  # beyond this a signature wants an options object (as RunOptions for the run knobs)


def _name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_name(p): p for p in sorted(PACKAGE.rglob("*.py")) if p.name != "__main__.py"}


def import_graph() -> dict[str, set[str]]:
    """``module -> the jaxpd modules it imports`` (``from . import x`` counts as ``x``)."""
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        out = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in modules:
                    t = t.rpartition(".")[0]
                if t and t != name and t.startswith("jaxpd"):
                    out.add(t)
        graph[name] = out
    return graph


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.get(parts[1]) if len(parts) > 1 else None


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component of more than one module (Tarjan), as sorted lists."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_checker_sees_a_circle_and_a_climb():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set()}) == []
    graph = import_graph()
    assert "jaxpd.model.params" in graph["jaxpd.solve.driver"]  # lazy and relative imports are read


def test_no_import_circle():
    assert circles(import_graph()) == []


def test_imports_point_down_the_layers():
    climbs = [
        (m, t)
        for m, targets in import_graph().items()
        for t in targets
        if _layer(m) is not None and _layer(t) is not None and _layer(t) > _layer(m)
    ]
    assert climbs == []


def test_only_experimental_imports_experimental():
    users = [
        m
        for m, targets in import_graph().items()
        if any(t.startswith("jaxpd.experimental") for t in targets) and not m.startswith("jaxpd.experimental")
    ]
    assert users == []


def test_every_subpackage_is_a_layer():
    subpackages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert subpackages <= set(LAYERS) and len(subpackages) >= 3
    top = [p.name for p in PACKAGE.glob("*.py")]
    assert len(top) <= TOP_LEVEL_MODULES, top
    assert {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"} <= set(LAYERS)


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: _name(p) or "jaxpd")
def test_no_module_over_400_lines(path):
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_LINES, f"{path.name}: {lines} lines"


def _function_sizes(source: str, module: str):
    """``(module:line name, lines, parameters)`` of every function and method in ``source``."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            n_params = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None)
            n_params += a.kwarg is not None
            yield f"{module}:{node.lineno} {node.name}", node.end_lineno - node.lineno + 1, n_params


def _functions():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield from _function_sizes(path.read_text(), _name(path))


def test_no_function_over_80_lines():
    long = [(where, n) for where, n, _ in _functions() if n > MAX_FUNCTION_LINES]
    assert long == []


def test_no_function_over_12_parameters():
    wide = [(where, n) for where, _, n in _functions() if n > MAX_PARAMETERS]
    assert wide == []


def test_the_function_rules_can_fail():
    """A 90-line method with 13 parameters (one of them ``*rest``) is measured as such."""
    params = ", ".join(f"a{i}" for i in range(11))
    source = f"class C:\n    def f(self, {params}, *rest):\n" + "        x = 1\n" * 89
    assert list(_function_sizes(source, "m")) == [("m:2 f", 90, 13)]


ROOT = PACKAGE.parent
READERS = ("jaxpd/**/*.py", "tests/*.py", "benchmarks/*.py", "docs/**/*.md", "notebooks/*.ipynb", "README.md")


def _exported(source: str) -> list[str]:
    """The names of a module's ``__all__`` (empty without one)."""
    for node in ast.parse(source).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in node.targets):
            return [e.value for e in node.value.elts]
    return []


def _classes(source: str) -> set[str]:
    return {n.name for n in ast.parse(source).body if isinstance(n, ast.ClassDef)}


def _unused_exports(module_sources: dict, reader_words: dict) -> list[str]:
    """Names in a module's ``__all__`` that no other file (module, test, benchmark, docs page,
    notebook, README) names: internals, which belong behind a leading underscore. Classes are
    exempt: a caller receives them as results without naming them."""
    out = []
    for path, source in module_sources.items():
        elsewhere = set().union(*(words for p, words in reader_words.items() if p != path))
        classes = _classes(source)
        out += [f"{path}:{n}" for n in _exported(source) if n not in elsewhere and n not in classes]
    return out


def test_every_public_name_is_used_outside_its_module():
    readers = {p: set(re.findall(r"\w+", p.read_text())) for pattern in READERS for p in ROOT.glob(pattern)}
    modules = {p: p.read_text() for p in sorted(PACKAGE.rglob("*.py"))}
    assert _unused_exports(modules, readers) == []


def test_the_surface_rule_can_fail():
    source = '__all__ = ["used", "internal", "Kind"]\nclass Kind: ...\ndef used(): ...\ndef internal(): ...\n'
    readers = {"m": {"used", "internal", "Kind"}, "other": {"used"}}
    assert _unused_exports({"m": source}, readers) == ["m:internal"]
