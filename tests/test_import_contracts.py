"""The layer contracts in pyproject.toml are enforced: a planted violation is reported."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")

pytestmark = pytest.mark.skipif(not LINT.exists(), reason="import-linter is not installed")


def _copy_project(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "src" / "fosplan", tmp_path / "src" / "fosplan",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def _lint(project: Path) -> subprocess.CompletedProcess[str]:
    env = {"PYTHONPATH": str(project / "src"), "PATH": str(LINT.parent)}
    return subprocess.run(
        [str(LINT), "--no-cache", "--no-logo", "pyproject.toml"],
        cwd=project, env=env, capture_output=True, text=True, timeout=120,
    )


def test_clean_copy_keeps_every_contract(tmp_path: Path) -> None:
    result = _lint(_copy_project(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


@pytest.mark.parametrize(
    ("importer", "imported", "contract"),
    [
        ("planning", "fosplan.testbed", "Method layer"),
        ("models", "fosplan.cli", "Method layer"),
        ("perception", "fosplan.evaluation", "Method layer"),
        ("core", "fosplan.models", "Foundation"),
        ("robot", "fosplan.testbed", "Foundation"),
        ("models", "fosplan.planning", "Perception, models and planning"),
        ("planning", "fosplan.perception", "Perception, models and planning"),
        ("testbed", "fosplan.models", "Layers"),
        ("testbed", "fosplan.evaluation", "Layers"),
        ("evaluation", "fosplan.cli", "Layers"),
    ],
)
def test_planted_violation_is_reported(
    tmp_path: Path, importer: str, imported: str, contract: str
) -> None:
    project = _copy_project(tmp_path)
    target = project / "src" / "fosplan" / importer / "_planted_violation.py"
    target.write_text(f"import {imported}  # deliberate layer violation\n")
    result = _lint(project)
    assert result.returncode != 0
    broken = [ln for ln in result.stdout.splitlines() if " BROKEN" in ln]
    assert any(ln.startswith(contract) for ln in broken), result.stdout
    assert f"fosplan.{importer}._planted_violation -> {imported}" in result.stdout
