"""Measured margins (vacuum derating): the value type and the bisection protocol."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from fosplan.data import DERATING_STATUSES, VacuumDerating, bisect_vacuum
from fosplan.data.derating import bisect_steps, check_derate_settings
from fosplan.errors import ValidationError


def test_bisection_finds_a_known_threshold_to_the_tolerance() -> None:
    # a transport that holds exactly when v >= v_true: FOS = 1 / v_true
    for v_true in (0.3001, 0.41, 0.5, 0.77, 0.999):
        trials: list[float] = []

        def holds(v: float, v_true: float = v_true, trials: list[float] = trials) -> bool:
            trials.append(v)
            return v >= v_true

        d = bisect_vacuum(holds)
        assert d.status == "bracketed"
        assert abs(d.critical_fraction - v_true) <= d.tolerance / 2
        lo, hi = d.log_fos_bounds()
        assert lo <= math.log(1 / v_true) <= hi and hi - lo < 0.05
        # 2 end trials + ceil(log2(0.7 / 0.01)) = 7 bisection steps
        assert len(trials) == 2 + 7 == 2 + bisect_steps(0.3, 1.0, 0.01)
        assert trials[:2] == [1.0, 0.3]


def test_one_sided_outcomes_and_their_log_fos_intervals() -> None:
    drops = bisect_vacuum(lambda v: False)
    assert (drops.status, drops.critical_fraction) == ("drops_at_full", 1.0)
    assert drops.log_fos_bounds() == (-math.inf, 0.0)  # FOS < 1
    holds = bisect_vacuum(lambda v: True)
    assert (holds.status, holds.critical_fraction) == ("holds_at_min", 0.3)
    assert holds.log_fos_bounds() == (pytest.approx(math.log(1 / 0.3)), math.inf)
    # other bounds: the statuses name the bounds used
    narrow = bisect_vacuum(lambda v: v >= 0.6, bounds=(0.5, 0.8), tol=0.001)
    assert narrow.status == "bracketed" and abs(narrow.critical_fraction - 0.6) <= 0.0005
    assert (narrow.lower, narrow.upper, narrow.tolerance) == (0.5, 0.8, 0.001)
    above = bisect_vacuum(lambda v: v >= 0.9, bounds=(0.5, 0.8))
    assert above.status == "drops_at_full" and above.log_fos_bounds()[1] == pytest.approx(
        math.log(1 / 0.8))


def test_bracketed_bounds_are_clipped_to_the_search_range() -> None:
    d = VacuumDerating(0.302, "bracketed", 0.3, 1.0, 0.01)
    lo, hi = d.log_fos_bounds()
    assert hi == pytest.approx(math.log(1 / 0.3)) and lo == pytest.approx(math.log(1 / 0.307))
    top = VacuumDerating(0.998, "bracketed")
    assert top.log_fos_bounds()[0] == 0.0 and top.fos == pytest.approx(1 / 0.998)


def test_values_are_validated() -> None:
    assert DERATING_STATUSES == ("bracketed", "drops_at_full", "holds_at_min")
    with pytest.raises(ValidationError, match="status = 'slipped'"):
        VacuumDerating(0.5, "slipped")
    with pytest.raises(ValidationError, match=r"critical_fraction = 1.2 .* \(0, 1\]"):
        VacuumDerating(1.2, "bracketed")
    with pytest.raises(ValidationError, match=r"critical_fraction = 0.2 .* \[0.3, 1\]"):
        VacuumDerating(0.2, "bracketed")
    with pytest.raises(ValidationError, match="must equal the bound 1"):
        VacuumDerating(0.5, "drops_at_full")
    with pytest.raises(ValidationError, match="must equal the bound 0.3"):
        VacuumDerating(0.5, "holds_at_min")
    with pytest.raises(ValidationError, match=r"derate_bounds\[0\] = 0 "):
        VacuumDerating(0.5, "bracketed", lower=0.0)
    with pytest.raises(ValidationError, match="lower fraction must be below"):
        VacuumDerating(0.5, "bracketed", lower=0.6, upper=0.5)
    with pytest.raises(ValidationError, match=r"derate_tol = 0.8 .* \(0, 0.7\)"):
        VacuumDerating(0.5, "bracketed", tolerance=0.8)
    with pytest.raises(ValidationError, match="critical_fraction = nan"):
        VacuumDerating(float("nan"), "bracketed")
    with pytest.raises(ValidationError, match="derate_bounds"):
        check_derate_settings((0.3,), 0.01)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="derate_tol = True"):
        check_derate_settings((0.3, 1.0), True)  # type: ignore[arg-type]


def test_value_round_trips() -> None:
    d = VacuumDerating(np.float64(0.55), "bracketed", 0.3, 1.0, 0.01)
    assert type(d.critical_fraction) is float
    assert VacuumDerating(**d.to_dict()) == d
    assert pickle.loads(pickle.dumps(d)) == d
