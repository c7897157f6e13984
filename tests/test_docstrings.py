"""The house rule on docstrings (README of the developers' guide): a module docstring at most 40 lines, any
other at most 30. Measurements and alternatives belong in docs/notes/, not in docstrings."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pipeline", "fuzzy", "reports", "datasets")
SOURCES = sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))


def _docstrings(path: Path):
    """(what, lines, limit) for the module's docstring and every function's and class's."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    text = ast.get_docstring(tree, clean=False)
    if text:
        found.append(("module", len(text.splitlines()), 40))
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            text = ast.get_docstring(node, clean=False)
            if text:
                found.append((f"{node.name} (line {node.lineno})", len(text.splitlines()), 30))
    return found


def test_the_sources_are_found():
    assert len(SOURCES) > 50
    assert ROOT / "pipeline" / "segmentation" / "segment.py" in SOURCES


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_docstrings_keep_to_their_length(path):
    too_long = [f"{what}: {lines} lines (at most {limit})" for what, lines, limit in _docstrings(path)
                if lines > limit]
    assert not too_long, f"{path.relative_to(ROOT)}: " + "; ".join(too_long)


def test_the_check_catches_a_long_docstring(tmp_path):
    source = tmp_path / "long.py"
    source.write_text('def f():\n    """' + "line\n" * 31 + '    """\n', encoding="utf-8")
    assert [lines > limit for _, lines, limit in _docstrings(source)] == [True]


def test_the_longest_signatures_describe_every_parameter():
    """The five functions whose parameter lists were numpydoc tables (condensed to keep to 30 lines) still name
    every parameter they take."""
    import inspect
    import re

    from pipeline.measurement.five_point import five_point_size
    from pipeline.reconstruction.reconstruct import reconstruct
    from pipeline.reconstruction.stereo import compute_disparity_detailed
    from pipeline.segmentation.left_only import find_left_only_rocks
    from pipeline.segmentation.segment import segment_rocks

    for function in (segment_rocks, find_left_only_rocks, reconstruct, compute_disparity_detailed, five_point_size):
        missing = [name for name in inspect.signature(function).parameters
                   if not re.search(rf"\b{name}\b", function.__doc__)]
        assert not missing, f"{function.__name__}: {missing}"
