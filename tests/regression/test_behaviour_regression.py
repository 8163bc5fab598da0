"""Restructuring keeps behaviour: the embedded model and Table V against the baseline.

``baseline.npz`` was written by ``make_baseline.py`` (its commit is stored in it) and is
rewritten only with a deliberate change of behaviour. Floating-point figures must agree
to rounding (rtol 1e-9: BLAS may sum in another order), counts and statuses exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from .cases import behaviour

BASELINE = Path(__file__).with_name("baseline.npz")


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
        else:
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12,
                                       err_msg=f"{key} (baseline from {meta['commit']})")
