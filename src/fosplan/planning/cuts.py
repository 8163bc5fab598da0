"""FOS cuts of the re-timing: the per-stage cut set and the ray-root model of a cut.

A cut ``a u + b x <= beta`` on a TOPP-RA stage (``x = sd^2``, ``u = sdd``) is the
tangent to the FOS level line ``F = target`` near a sample; :func:`ray_root` places
that level line on the ray from rest through the sample with the model
``1/F(lambda z) - 1/F_0 = c lambda^p``, and :class:`CutSet` keeps the tightest cut per
stage and normal direction. The iterations that add cuts are in
:mod:`fosplan.planning.retimer`; the method is described in :mod:`fosplan.planning.retime`.
"""

from __future__ import annotations

import logging

import numba
import numpy as np

__all__ = ["CutSet", "concat_ranges", "ray_root"]

logger = logging.getLogger(__name__)

#: Range of the exponent p of the ray model 1/F - 1/F_0 = c lambda^p.
_P_RANGE = (0.5, 4.0)
#: Range of the ray root lambda* (a cut never asks for more than 1/0.02 slow-down in
#: one step, nor places a boundary beyond twice the current point).
_LAMBDA_RANGE = (0.02, 2.0)
#: Shrink factor of a cut whose linearisation is useless (FOS not falling with speed).
_FALLBACK_LAMBDA = 0.7


class CutSet:
    """Per-stage FOS cuts ``a u + b x <= beta`` (``beta > 0``: every cut contains rest).

    Redundant cuts are pruned per stage by the direction of their normal: of the cuts
    whose normal ``(b xs, a us)`` (x and u scaled by their typical magnitudes) falls in
    one of ``sectors`` equal angular sectors, only the tightest (smallest ``beta`` per
    unit normal) is kept. The kept cuts approximate the intersection of all of them
    (the polar of the convex hull of the points ``normal / beta``) by at most
    ``sectors`` rows per stage, which keeps TOPP-RA's stage LPs small.

    Parameters
    ----------
    n_stages : int
        TOPP-RA stages (grid points less one); :meth:`arrays` has a row per grid point.
    sectors : int
        Angular sectors of the pruning.
    xs, us : float
        Typical magnitudes of ``x = sd^2`` and ``u = sdd`` on the path, 1/s^2.
    """

    def __init__(self, n_stages: int, sectors: int, xs: float, us: float) -> None:
        self.n_stages = n_stages
        self.sectors = sectors
        self.xs, self.us = xs, us
        self._rows = np.zeros((0, 4))  # (stage, a, b, beta), sorted by key, one per key
        self._key = np.zeros(0, dtype=np.int64)  # stage * sectors + sector of each row
        self._rel = np.zeros(0)  # beta per unit scaled normal of each row

    def add(self, stage: np.ndarray, a: np.ndarray, b: np.ndarray, beta: np.ndarray) -> int:
        """Add cuts (arrays of equal length); returns how many were given."""
        if stage.size == 0:
            return 0
        rows = np.column_stack([stage, a, b, beta]).astype(np.float64, copy=False)
        stage_i = rows[:, 0].astype(np.int64)
        na, nb = rows[:, 1] * self.us, rows[:, 2] * self.xs
        norm = np.hypot(na, nb)
        ok = norm > 0
        rows, stage_i, na, nb, norm = rows[ok], stage_i[ok], na[ok], nb[ok], norm[ok]
        rel = rows[:, 3] / norm  # beta per unit scaled normal (distance of the line)
        sector = np.floor((np.arctan2(na, nb) + np.pi) / (2 * np.pi) * self.sectors)
        sector = np.minimum(sector.astype(np.int64), self.sectors - 1)
        key = stage_i * self.sectors + sector
        order = np.argsort(key, kind="stable")  # ties keep the order given
        self._key, self._rel, self._rows = _merge(
            self._key, self._rel, self._rows, np.ascontiguousarray(key[order]),
            np.ascontiguousarray(rel[order]), np.ascontiguousarray(rows[order]))
        return int(stage.size)

    @property
    def count(self) -> int:
        """Cuts held after pruning."""
        return int(self._rows.shape[0])

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``a, b, beta`` of shape (n_stages + 1, k); padding rows read ``0 <= 1``."""
        rows = self._rows  # sorted by key, so by stage
        stage = rows[:, 0].astype(np.int64)
        rank = np.arange(stage.shape[0]) - np.searchsorted(stage, stage, side="left")
        k = int(rank.max()) + 1 if rank.size else 1
        a = np.zeros((self.n_stages + 1, k))
        b = np.zeros((self.n_stages + 1, k))
        beta = np.ones((self.n_stages + 1, k))
        a[stage, rank], b[stage, rank], beta[stage, rank] = rows[:, 1], rows[:, 2], rows[:, 3]
        return a, b, beta


@numba.njit(cache=True)
def _merge(key, rel, rows, new_key, new_rel, new_rows):  # pragma: no cover
    """Merge new cuts (sorted by key, ties in the order given) into the held ones.

    The held cuts have one row per key, sorted by key. Per key the result keeps the
    tightest cut (the smallest ``rel``); on a tie the held one, then the first given.
    """
    n, m, w = key.shape[0], new_key.shape[0], rows.shape[1]
    out_key = np.empty(n + m, dtype=np.int64)
    out_rel = np.empty(n + m)
    out_rows = np.empty((n + m, w))
    # rows are copied element by element: an array-to-row assignment costs seconds of
    # compilation (numba's broadcasting machinery) for the same loop
    i = j = k = 0
    while i < n or j < m:
        if j < m and (i >= n or new_key[j] < key[i]):
            # a key not held: the tightest of its new cuts (the first on a tie)
            kk, best = new_key[j], j
            j += 1
            while j < m and new_key[j] == kk:
                if new_rel[j] < new_rel[best]:
                    best = j
                j += 1
            out_key[k], out_rel[k] = kk, new_rel[best]
            for c in range(w):
                out_rows[k, c] = new_rows[best, c]
        else:
            kk = key[i]
            out_key[k], out_rel[k] = kk, rel[i]
            for c in range(w):
                out_rows[k, c] = rows[i, c]
            i += 1
            while j < m and new_key[j] == kk:  # new cuts on a held key
                if new_rel[j] < out_rel[k]:
                    out_rel[k] = new_rel[j]
                    for c in range(w):
                        out_rows[k, c] = new_rows[j, c]
                j += 1
        k += 1
    return out_key[:k], out_rel[:k], out_rows[:k]


def concat_ranges(counts: np.ndarray) -> np.ndarray:
    """``concatenate([arange(c) for c in counts])``, vectorised."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    ends = np.cumsum(counts)
    return np.arange(total) - np.repeat(ends - counts, counts)


def ray_root(f1: np.ndarray, f0: np.ndarray, slope: np.ndarray,
             target: float) -> np.ndarray:
    """Root ``lambda*`` of ``F(lambda z) = target`` on the ray from rest through ``z``.

    Model ``1/F(lambda z) - 1/F_0 = c lambda^p`` matched to ``F(0) = f0``, ``F(z) = f1``
    and ``dF/dlambda (1) = slope``; exact for ``p = 1`` and ``p = 2``.

    Parameters
    ----------
    f1, f0, slope : ndarray, shape (M,)
        FOS at the sample, FOS at rest in the same pose, and the directional derivative
        ``g . z`` of the FOS along the ray at the sample (arrays of one shape).
    target : float
        FOS the boundary point is placed at.

    Returns
    -------
    ndarray, shape (M,)
        ``lambda*`` within ``_LAMBDA_RANGE``; NaN where no cut is needed (the model's
        boundary lies beyond that range and the sample is safe).
    """
    lo, hi = _LAMBDA_RANGE
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        psi1 = 1.0 / f1 - 1.0 / f0
        dpsi1 = -slope / f1**2
        p = np.clip(dpsi1 / psi1, *_P_RANGE)
        lam = ((1.0 / target - 1.0 / f0) / psi1) ** (1.0 / p)
    # The FOS hardly falls with speed along the ray: a plain shrink when unsafe.
    flat = ~((psi1 > 1e-12) & (dpsi1 > 0.0))
    lam = np.where(flat, np.where(f1 < target, _FALLBACK_LAMBDA, np.nan), lam)
    lam = np.where(~flat & (lam >= hi) & (f1 >= target), np.nan, lam)
    # Cannot be held at rest here (with the margin): stop almost.
    lam = np.where(f0 <= target, lo, lam)
    return np.clip(lam, lo, hi)
