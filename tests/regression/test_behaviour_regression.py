"""Restructuring keeps behaviour: the embedded model and Table V against the baseline.

``baseline.npz`` was written by ``make_baseline.py`` (its commit is stored in it) and is
rewritten only with a deliberate change of behaviour. Counts, statuses, sample times and
transport times must agree exactly or to rounding (rtol 1e-9: BLAS may sum in another
order). The planner's refinement is iterative: a change in the last bit of a predicted
FOS (another summation order: BLAS, a compiled kernel) moves its cuts, and the planned
joint positions move by up to about 1e-8 rad (measured: the compiled TOPP-RA, extrema
and FOS kernels moved them by at most 2e-8 rad and the FOS on them by 6e-7 relative).
Planned positions are therefore compared to 1e-6 rad and the FOS on planned
trajectories to 1e-5 relative: far above that round-off, far below a change of
behaviour (one output period more moves positions by about 1e-3 rad).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from .cases import behaviour

BASELINE = Path(__file__).with_name("baseline.npz")
#: (rtol, atol) by the last part of a figure's name: planned joint positions (rad) and
#: the FOS on planned trajectories (see the module docstring); everything else 1e-9.
_TOLERANCES = {"q": (0.0, 1e-6), "fos": (1e-5, 0.0)}


@pytest.fixture(scope="module")
def now() -> dict[str, np.ndarray]:
    return behaviour()


def test_same_figures_as_the_baseline(now: dict[str, np.ndarray]) -> None:
    with np.load(BASELINE) as f:
        base = {k: f[k] for k in f.files}
    meta = json.loads(str(base.pop("_meta")))
    assert sorted(now) == sorted(base), meta
    for key, want in base.items():
        got = np.asarray(now[key])
        assert got.shape == want.shape, key
        if want.dtype.kind in "US":
            assert str(got) == str(want), key
            continue
        rtol, atol = _TOLERANCES.get(key.rsplit("_", 1)[-1], (1e-9, 1e-12))
        np.testing.assert_allclose(got, want, rtol=rtol, atol=atol,
                                   err_msg=f"{key} (baseline from {meta['commit']})")
