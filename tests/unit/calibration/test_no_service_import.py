"""calibration/ never imports service (the station imports calibration, not the reverse)."""

from __future__ import annotations

import ast
from pathlib import Path

import calibration

PACKAGE = Path(calibration.__file__).parent


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_calibration_does_not_import_service() -> None:
    files = sorted(PACKAGE.glob("*.py"))
    assert len(files) >= 10
    offenders = [f.name for f in files if "service" in _imports(f)]
    assert offenders == []
