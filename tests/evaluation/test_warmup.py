"""The kernel warm-up: its checks, and that a group's workload runs and leaves the
kernels compiled for the types the library passes them."""

from __future__ import annotations

import pytest

from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.errors import ValidationError
from fosplan.evaluation import warmup

needs_numba = pytest.mark.skipif(not NUMBA_AVAILABLE, reason="numba is not installed")


def test_unknown_groups_and_bad_worker_counts_are_refused() -> None:
    with pytest.raises(ValidationError, match=r"unknown kernel group\(s\) 'nope'.*valid: "
                                              r"planning, testbed"):
        warmup.compile_kernels(["testbed", "nope"])
    with pytest.raises(ValidationError, match="no kernel group given; valid: planning"):
        warmup.compile_kernels([])
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValidationError, match="must be a positive integer"):
            warmup.compile_kernels(["testbed"], workers=bad)


def test_without_numba_there_is_nothing_to_compile(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(warmup, "NUMBA_AVAILABLE", False)
    with pytest.raises(ValidationError, match="numba is not installed"):
        warmup.compile_kernels()


@needs_numba
def test_the_testbed_group_leaves_its_kernels_compiled() -> None:
    """After the group's workload, the testbed's kernels hold compiled variants, and a
    campaign chunk of other experiments needs no new one (the same argument types)."""
    from fosplan.testbed import interface_kernel, swing_kernel
    from fosplan.testbed.campaign import build_campaign, run_experiments

    kernels = (swing_kernel._run, swing_kernel._hot, interface_kernel._interface,
               interface_kernel._loads)
    assert warmup._run_group("testbed") > 0
    before = [len(k.signatures) for k in kernels]
    assert all(n >= 1 for n in before)
    specs = build_campaign("training")
    run_experiments(specs[-3:], 5, workers=1)
    assert [len(k.signatures) for k in kernels] == before


@needs_numba
def test_compile_kernels_reports_every_group_it_ran() -> None:
    res = warmup.compile_kernels(["planning", "planning"], workers=2)  # runs once
    assert list(res.seconds) == ["planning"]
    assert res.workers == 1
    assert 0 < res.seconds["planning"] <= res.total_s
