"""The paper-A core never opens files or sockets and never reads the clock (ARCHITECTURE.md).

Only service/mark/api.py, the HTTP adapter, may; every other module is parsed here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import service.mark

MARK_DIR = Path(service.mark.__file__).parent
ADAPTERS = {"api.py"}
FORBIDDEN_MODULES = {"socket", "tempfile", "time", "datetime", "urllib", "http", "subprocess"}
FORBIDDEN_CALLS = {"open", "imread", "imwrite", "VideoCapture", "read_text", "write_text"}
CORE = sorted(p for p in MARK_DIR.glob("*.py") if p.name not in ADAPTERS)


def test_core_modules_found() -> None:
    assert {p.name for p in CORE} >= {"equations.py", "measure.py", "exact.py", "render.py"}


@pytest.mark.parametrize("path", CORE, ids=[p.name for p in CORE])
def test_core_module_does_no_io(path: Path) -> None:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            names = {(node.module or "").split(".")[0]}
        else:
            names = set()
        assert not names & FORBIDDEN_MODULES, f"{path.name} imports {names & FORBIDDEN_MODULES}"
        if isinstance(node, ast.Call):
            func = node.func
            name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", "")
            assert name not in FORBIDDEN_CALLS, f"{path.name} calls {name}() (line {node.lineno})"
