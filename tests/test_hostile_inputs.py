"""The hostile-input matrix (benchmarks/hostile_inputs.py) as tests: slow, `make test-all`.

Every case runs one ``fosplan`` command in a child process on a hostile input and must
be refused cleanly: the expected exit code, no traceback, the field named, at most 5 s
and 1 GiB, nothing partial left behind.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "hostile_inputs.py"
_SPEC = importlib.util.spec_from_file_location("hostile_inputs", _PATH)
hostile = importlib.util.module_from_spec(_SPEC)
sys.modules["hostile_inputs"] = hostile
_SPEC.loader.exec_module(hostile)
CASES = hostile._cases()

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_hostile_input_is_refused_cleanly(case) -> None:
    row = hostile.run_case(case)
    assert row["passed"], row
