"""The core never opens files or sockets and never reads the clock (ARCHITECTURE.md).

Parses the imports of every core module; the paper-A package has its own test
(tests/unit/mark/test_purity.py)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2] / "service"
CORE = sorted(
    [
        *ROOT.glob("vision/*.py"),
        *ROOT.glob("geometry/*.py"),
        *ROOT.glob("tracking/*.py"),
        *ROOT.glob("dme/*.py"),
        ROOT / "pipeline.py",
        ROOT / "guidance" / "compute.py",
        ROOT / "guidance" / "gate.py",
    ]
)
FORBIDDEN_MODULES = {"time", "socket", "os", "subprocess", "threading", "sqlite3", "urllib"}
FORBIDDEN_CALLS = {"open", "imread", "imwrite", "VideoCapture", "VideoWriter"}


def _offences(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.split(".")[0] in FORBIDDEN_MODULES]
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.module.split(".")[0] in FORBIDDEN_MODULES:
                found.append(node.module)
        elif isinstance(node, ast.Call):
            f = node.func
            name = (
                f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
            )
            if name in FORBIDDEN_CALLS:
                found.append(f"{name}() at line {node.lineno}")
    return found


def test_core_modules_are_found() -> None:
    assert len(CORE) >= 15
    assert all(p.is_file() for p in CORE)


@pytest.mark.parametrize("path", CORE, ids=lambda p: str(p.relative_to(ROOT)))
def test_core_module_does_no_io_and_reads_no_clock(path: Path) -> None:
    assert _offences(path) == []
