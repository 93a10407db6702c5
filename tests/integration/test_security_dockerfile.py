"""The Dockerfile: hadolint-clean, non-root, recordings on a volume, healthcheck on /api/health."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCKERFILE = ROOT / "Dockerfile"


def test_hadolint_is_clean() -> None:
    hadolint = Path(sys.executable).with_name("hadolint")
    p = subprocess.run([str(hadolint), str(DOCKERFILE)], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr


def test_runs_as_non_root_with_a_volume_and_a_healthcheck() -> None:
    text = DOCKERFILE.read_text(encoding="utf-8")
    users = re.findall(r"^USER\s+(\S+)", text, re.MULTILINE)
    assert users and users[-1].split(":")[0] not in ("root", "0")
    assert re.search(r"^FROM python:3\.\d+-slim", text, re.MULTILINE)
    assert re.search(r'^VOLUME \["/data"\]', text, re.MULTILINE)
    assert "RUNWAY_TRACKER_RECORDER__PATH=/data/" in text
    health = re.search(r"^HEALTHCHECK .*\n.*", text, re.MULTILINE)
    assert health and "/api/health" in health.group(0)
    assert "pip install --no-cache-dir -e ." in text  # the README's editable install


def test_dockerignore_keeps_local_state_out() -> None:
    ignored = (ROOT / ".dockerignore").read_text(encoding="utf-8").split()
    for entry in (".git", ".venv", "recordings", "*.sqlite"):
        assert entry in ignored
