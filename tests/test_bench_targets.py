"""The targets section of ``benchmarks/results.md``: verdicts read off the rows."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

RUN = Path(__file__).resolve().parents[1] / "benchmarks" / "run.py"
RESULTS = RUN.parent / "results.md"


@pytest.fixture(scope="module")
def run_module():
    spec = importlib.util.spec_from_file_location("bench_run", RUN)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _name(pattern: str) -> str:
    """A row name that ``pattern`` matches: its escapes undone, a version for a number."""
    return re.sub(r"\\(.)", r"\1", pattern.replace(r"[\d.]+", "4.1.0")) + " (test)"


def _rows(mod, values: dict[str, float]) -> list[dict[str, object]]:
    """One row per target, whose figure is ``values[what]`` (targets not in it: no row)."""
    rows = []
    for what, pattern, key, *_ in mod.TARGETS:
        if what in values:
            rows.append({"benchmark": _name(pattern), "median_s": 1.0, "min_s": 1.0,
                         "repeats": 1, key: values[what]})
    return rows


def _verdicts(text: str) -> dict[str, str]:
    out = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[3] in ("met", "**missed**", "-"):
            out[cells[0]] = cells[3]
    return out


def test_verdicts_follow_the_bounds(run_module) -> None:
    targets = {t[0]: t for t in run_module.TARGETS}
    values = {}
    for what, (_, _, _, bound, sense, _, _) in targets.items():
        # just inside the bound for the first half of the targets, just outside after
        inside = len(values) % 2 == 0
        factor = 0.99 if (sense == "max") == inside else 1.01
        values[what] = bound * factor
    got = _verdicts(run_module._targets(_rows(run_module, values)))
    for k, what in enumerate(values):
        assert got[what] == ("met" if k % 2 == 0 else "**missed**"), what


def test_a_bound_itself_is_met(run_module) -> None:
    values = {t[0]: t[3] for t in run_module.TARGETS}
    assert set(_verdicts(run_module._targets(_rows(run_module, values))).values()) == {"met"}


def test_a_target_without_its_row_is_not_run(run_module) -> None:
    first = run_module.TARGETS[0][0]
    got = _verdicts(run_module._targets(_rows(run_module, {})))
    assert got[first] == "-" and len(got) == len(run_module.TARGETS)


def test_the_ratio_of_the_planning_tail_to_the_bare_solve(run_module) -> None:
    rows = [{"benchmark": "Table V planning: 540 plans (test)", "median_s": 0.05,
             "min_s": 0.001, "repeats": 540, "p95_s": 0.12, "mean_duration_s": 0.9872},
            {"benchmark": "anchor planning: bare toppra solve (test)", "median_s": 0.04,
             "min_s": 0.04, "repeats": 7}]
    text = run_module._targets(rows)
    assert "| 3 |" in text                      # 0.12 s / 0.04 s
    assert "mean transport time 0.9872 s" in text


def test_results_have_a_row_for_every_target(run_module) -> None:
    if not RESULTS.exists():
        pytest.skip("benchmarks/results.md not written yet")
    names = [line.split("|")[1].strip() for line in RESULTS.read_text().splitlines()
             if line.startswith("| ") and line.count("|") >= 6]
    for what, pattern, *_ in run_module.TARGETS:
        assert any(re.match(pattern, n) for n in names), what
    for what, pattern, _ in run_module.ANCHOR_RATIOS:
        assert any(re.match(pattern, n) for n in names), what


def test_every_pattern_matches_its_own_example(run_module) -> None:
    for _, pattern, *_ in run_module.TARGETS + run_module.ANCHOR_RATIOS:
        assert re.match(pattern, _name(pattern)), pattern
