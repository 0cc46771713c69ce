"""House style: ruff lint and format, line length 99 (pyproject.toml)."""

import subprocess
import sys
from pathlib import Path

from helpers import ROOT

RUFF = Path(sys.executable).parent / "ruff"


def test_ruff_lint_is_clean():
    r = subprocess.run([RUFF, "check", "."], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_ruff_format_is_clean():
    r = subprocess.run([RUFF, "format", "--check", "."], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
