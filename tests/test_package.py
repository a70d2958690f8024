"""The package's one public face: every name in ``__all__`` resolves, the type checker's
imports and the lazy table name the same modules, importing ``jaxik`` imports neither JAX
nor the viewer layer (names load on first use), and no module imports itself back."""

import ast
import pathlib
import subprocess
import sys

import jaxik as jk

SRC = pathlib.Path(jk.__file__).parent


def test_every_public_name_resolves_from_the_module_the_type_checker_reads():
    tree = ast.parse((SRC / "__init__.py").read_text())
    typed = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom)
                for alias in imp.names:
                    assert alias.asname == alias.name  # an explicit re-export
                    typed[alias.name] = "." * imp.level + (imp.module or "")
    assert typed == jk._WHERE
    for name in jk.__all__:
        value = getattr(jk, name)
        module = sys.modules["jaxik" + typed[name]]
        assert getattr(module, name) is value, name
    assert not hasattr(jk, "compile_count") and not hasattr(jk, "fast_solve")


def _imports(path: pathlib.Path) -> set[str]:
    """The jaxik modules a source file imports at run time (any depth, functions too;
    not the annotations-only ``if TYPE_CHECKING:`` blocks)."""
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    package = parts if parts[-1] == "__init__" else parts[:-1]
    package = [p for p in package if p != "__init__"]
    out: set[str] = set()
    tree = ast.parse(path.read_text())
    skip = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING"
        for n in ast.walk(node)
    }
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("jaxik")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("jaxik"):
                continue
            for alias in node.names:  # `from . import _checks`: the module itself
                sub = f"{mod}.{alias.name}"
                out.add(sub if _module_path(sub) else mod)
    return {m for m in out if _module_path(m)}


def _module_path(name: str) -> pathlib.Path | None:
    base = SRC.parent.joinpath(*name.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.exists():
            return p
    return None


def test_the_import_graph_has_no_cycle():
    graph = {}
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC.parent).with_suffix("")
        name = ".".join(p for p in rel.parts if p != "__init__")
        graph[name] = _imports(path) - {name}
    assert "jaxik._solve" in graph["jaxik._motion"]  # the parser sees relative imports
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                cycle = path[path.index(n) :] + [n]
                raise AssertionError(f"import cycle: {' → '.join(cycle)}")
            if n not in state:
                visit(n)
        path.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_import_is_light():
    code = (
        "import sys, jaxik; "
        "print(sorted(m for m in ('jax', 'numpy', 'viser', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
