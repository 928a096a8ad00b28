"""Dependencies run one way, down the data flow: datamodules → lit_modules → reports → app."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# Package -> packages it must never import.
FORBIDDEN = {
    "datamodules": ("lit_modules", "reports", "app"),
    "lit_modules": ("reports", "app"),
    "reports": ("app",),
}


def imports(path: Path) -> set[str]:
    """Top-level packages a module imports (absolute imports, anywhere in the file)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_runs_against_the_data_flow(package):
    bad = {
        str(p.relative_to(ROOT)): sorted(imports(p) & set(FORBIDDEN[package]))
        for p in (ROOT / package).rglob("*.py")
    }
    assert not {k: v for k, v in bad.items() if v}


def test_the_check_sees_a_violation(tmp_path):
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from reports.analysis import analyze\n")
    assert "reports" in imports(module)


def _runtime_nodes(tree: ast.AST):
    """Every node but those under ``if TYPE_CHECKING:`` (imports for type hints only)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            test = getattr(child, "test", None) if isinstance(child, ast.If) else None
            if ast.unparse(test).endswith("TYPE_CHECKING") if test is not None else False:
                stack.extend(child.orelse)
                continue
            stack.append(child)


def module_imports(path: Path, root: Path) -> set[str]:
    """The project modules a file imports at run time, at module level or inside functions
    (absolute imports of the four packages), as dotted names."""
    out = set()
    for node in _runtime_nodes(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for name in names:
            if name.split(".")[0] in (*FORBIDDEN, "app") and _module_file(name, root):
                out.add(name)
    return out


def _module_file(name: str, root: Path) -> Path | None:
    base = root.joinpath(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.exists():
            return candidate
    return None


def cycles(root: Path, packages=("datamodules", "lit_modules", "reports", "app")) -> list:
    """Every import cycle between the project's modules (a module importing, directly or
    through others, a module that imports it back; a package's ``__init__`` re-exporting
    its own modules is not one)."""
    graph = {}
    for package in packages:
        for path in (root / package).rglob("*.py"):
            name = ".".join(path.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
            graph[name] = {
                m
                for m in module_imports(path, root)
                if m != name and not (path.name == "__init__.py" and m.startswith(name + "."))
            }
    found, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                found.append([*stack[stack.index(nxt) :], nxt])
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return found


def test_no_import_cycle_between_modules():
    assert cycles(ROOT) == []


def test_the_cycle_check_sees_a_cycle(tmp_path):
    pkg = tmp_path / "lit_modules"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from lit_modules.b import x\n")
    (pkg / "b.py").write_text("def f():\n    from lit_modules.a import y\n")
    assert cycles(tmp_path, ("lit_modules",)) == [
        ["lit_modules.a", "lit_modules.b", "lit_modules.a"]
    ]
