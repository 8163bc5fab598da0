"""The cut set keeps, per stage and normal sector, the tightest cut: against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosplan.planning.cuts import CutSet


def _brute_force(batches: list[np.ndarray], sectors: int, xs: float, us: float
                 ) -> dict[tuple[int, int], tuple[float, ...]]:
    """Per (stage, sector), the first row with the smallest beta / |scaled normal|."""
    best: dict[tuple[int, int], tuple[float, tuple[float, ...]]] = {}
    for rows in batches:
        for stage, a, b, beta in rows:
            na, nb = a * us, b * xs
            norm = math.hypot(na, nb)
            if norm == 0:
                continue
            sector = min(math.floor((math.atan2(na, nb) + math.pi) / (2 * math.pi)
                                        * sectors), sectors - 1)
            key = (int(stage), sector)
            rel = beta / norm
            if key not in best or rel < best[key][0]:
                best[key] = (rel, (stage, a, b, beta))
    return {k: v[1] for k, v in best.items()}


@pytest.mark.parametrize("seed", range(5))
def test_incremental_pruning_equals_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_stages, sectors, xs, us = 40, 16, 3.0, 7.0
    cuts = CutSet(n_stages, sectors, xs, us)
    batches = []
    for _ in range(12):
        m = int(rng.integers(0, 60))
        stage = rng.integers(0, n_stages + 1, size=m).astype(float)
        a = rng.normal(size=m)
        b = rng.normal(size=m)
        a[rng.random(m) < 0.1] = 0.0  # some pure x cuts, and some empty rows
        b[rng.random(m) < 0.1] = 0.0
        beta = rng.uniform(0.1, 2.0, size=m)
        dup = rng.random(m) < 0.2  # exact duplicates of earlier rows: the first is kept
        if batches and dup.any() and batches[-1].shape[0]:
            src = batches[-1][rng.integers(0, batches[-1].shape[0], size=int(dup.sum()))]
            stage[dup], a[dup], b[dup], beta[dup] = src.T
        rows = np.column_stack([stage, a, b, beta])
        batches.append(rows)
        assert cuts.add(stage.astype(np.int64), a, b, beta) == m
        want = _brute_force(batches, sectors, xs, us)
        assert cuts.count == len(want)
        A, B, beta_arr = cuts.arrays()
        got = set()
        for i in range(n_stages + 1):
            for k in range(A.shape[1]):
                if A[i, k] == 0 and B[i, k] == 0:
                    assert beta_arr[i, k] == 1.0  # padding: 0 u + 0 x <= 1
                    continue
                got.add((float(i), A[i, k], B[i, k], beta_arr[i, k]))
        assert got == {tuple(float(v) for v in row) for row in want.values()}
