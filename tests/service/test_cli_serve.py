"""``fosplan serve`` on the command line: dry runs, the token rule, the missing extra, Docker."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from fosplan.cli.root import app

from .conftest import TOKEN

ROOT = Path(__file__).resolve().parents[2]


def _run(args: list[str], env: dict[str, str] | None = None):
    return CliRunner().invoke(app, args, env=env or {"FOSPLAN_TOKEN": ""})


def test_dry_run_prints_the_settings() -> None:
    r = _run(["serve", "--dry-run", "--json", "--workers", "1", "--port", "9000"])
    assert r.exit_code == 0, r.output
    info = json.loads(r.output)
    assert info["host"] == "127.0.0.1" and info["port"] == 9000 and info["token"] == "off"


def test_a_public_address_without_a_token_is_refused() -> None:
    r = _run(["serve", "--host", "0.0.0.0", "--dry-run"])
    assert r.exit_code == 2
    assert "FOSPLAN_TOKEN" in r.output


def test_without_the_extra_the_message_names_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "fastapi", None)  # import raises ImportError
    r = _run(["serve", "--dry-run"])
    assert r.exit_code == 2
    assert "pip install 'fosplan[service]'" in r.output


def _docker_cmd() -> list[str]:
    lines = (ROOT / "Dockerfile").read_text().splitlines()
    cmd = [ln for ln in lines if ln.startswith("CMD ")]
    assert len(cmd) == 1
    return json.loads(cmd[0][4:])


def test_the_image_command_line_parses() -> None:
    cmd = _docker_cmd()
    assert cmd[:2] == ["fosplan", "serve"]
    ok = _run([*cmd[1:], "--dry-run", "--json"], env={"FOSPLAN_TOKEN": TOKEN})
    assert ok.exit_code == 0, ok.output
    assert json.loads(ok.output)["token"] == "required"
    refused = _run([*cmd[1:], "--dry-run"])
    assert refused.exit_code == 2 and "FOSPLAN_TOKEN" in refused.output


def test_the_image_runs_as_a_non_root_user() -> None:
    text = (ROOT / "Dockerfile").read_text()
    assert "FROM python:3.11-slim" in text
    users = [ln.split()[1] for ln in text.splitlines() if ln.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    assert 'pip install ".[service]"' in text
