"""Dependencies run one way, down the data flow: datamodules → lit_modules → reports → app."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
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
