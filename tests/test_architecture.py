"""The one-way data flow of DEVELOPERS.md, checked on the source: no import runs back up."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fuzzy", "datasets", "pipeline", "reports")
# What each package may import of the project's own packages.
ALLOWED = {
    "fuzzy": {"fuzzy"},
    "datasets": {"datasets"},
    "pipeline": {"pipeline", "datasets", "fuzzy"},
    "reports": set(PACKAGES),
}


def project_imports(source: Path) -> set[str]:
    tree = ast.parse(source.read_text(), filename=str(source))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names & set(PACKAGES)


@pytest.mark.parametrize("package", PACKAGES)
def test_imports_flow_one_way(package):
    offenders = {
        str(path.relative_to(ROOT)): sorted(project_imports(path) - ALLOWED[package])
        for path in sorted((ROOT / package).rglob("*.py"))
        if project_imports(path) - ALLOWED[package]
    }
    assert not offenders, f"{package}/ imports packages above it: {offenders}"


def test_the_checker_sees_a_forbidden_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy\nfrom pipeline.stereo import x\nimport reports.cli\n")
    assert project_imports(bad) == {"pipeline", "reports"}
