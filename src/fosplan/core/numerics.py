"""Numerical helpers shared by the fits: forward differences from one batched evaluation.

A least-squares fit of a simulation wants the residual vector ``r(x)`` and its Jacobian
at the same ``x``. When the simulation is batched (``n + 1`` parameter vectors cost
about as much as one), both come from one call on ``x`` and its ``n`` forward
perturbations; :class:`ForwardDifferences` makes that call once per ``x`` and hands
the two halves to ``scipy.optimize.least_squares`` as ``fun`` and ``jac``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["ForwardDifferences"]


class ForwardDifferences:
    """Residuals and their forward-difference Jacobian from one batched call per point.

    Parameters
    ----------
    batch : callable
        ``batch(X) -> R``: ``X`` of shape (n + 1, n) (the point, then the point with
        its i-th coordinate stepped), ``R`` of shape (n + 1, m), the residuals of each
        row.
    upper : ndarray, shape (n,)
        Upper bounds of the parameters: a step that would cross one is taken backwards.
    rel_step : float
        Step relative to ``|x_i|``.
    min_step : float
        Smallest step, in the units of each parameter.

    Attributes
    ----------
    n_evaluations : int
        Batched calls made so far.
    """

    def __init__(self, batch: Callable[[np.ndarray], np.ndarray], upper: np.ndarray, *,
                 rel_step: float = 1e-3, min_step: float) -> None:
        self.batch = batch
        self.upper = np.asarray(upper, dtype=np.float64)
        self.rel_step = rel_step
        self.min_step = min_step
        self.n_evaluations = 0
        self._key: bytes | None = None
        self._value: tuple[np.ndarray, np.ndarray] | None = None

    def _evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=np.float64)
        key = x.tobytes()
        if key != self._key or self._value is None:
            self.n_evaluations += 1
            h = np.maximum(self.rel_step * np.abs(x), self.min_step)
            h = np.where(x + h > self.upper, -h, h)
            r = np.asarray(self.batch(np.vstack([x, x + np.diag(h)])))
            self._key, self._value = key, (r[0], ((r[1:] - r[0]) / h[:, None]).T)
        return self._value

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """r(x), shape (m,)."""
        return self._evaluate(x)[0]

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """dr/dx at ``x`` by forward differences, shape (m, n)."""
        return self._evaluate(x)[1]
