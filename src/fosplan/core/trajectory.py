"""Timed joint trajectories: validation, dense resampling, CSV and JSON files."""

from __future__ import annotations

import copy
import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from fosplan.core.checks import as_array, check_increasing
from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.core.constants import N_EDGES
from fosplan.core.io import atomic_write
from fosplan.core.limits import JointLimits
from fosplan.core.motion import TcpMotion
from fosplan.errors import FileFormatError, ShapeError, ValidationError

__all__ = [
    "MAX_TRAJECTORY_DURATION_S",
    "MAX_TRAJECTORY_FILE_BYTES",
    "MAX_TRAJECTORY_SAMPLES",
    "TRAJECTORY_FORMAT",
    "TRAJECTORY_VERSION",
    "KinematicModel",
    "Trajectory",
]

TRAJECTORY_FORMAT = "fosplan-trajectory"
TRAJECTORY_VERSION = 1

#: Most samples a trajectory file may hold: 400 s at the 250 Hz of the robot interface,
#: 100 s at 1 kHz. A transport lasts seconds (the slowest refined time law is capped at
#: 60 s, ``fosplan.planning.retime``); a larger file is a mistake or an attack on the
#: memory (a row costs about 0.3 kB parsed).
MAX_TRAJECTORY_SAMPLES = 100_000
#: Longest trajectory a file may describe, ``t[-1] - t[0]``, s (ten minutes).
MAX_TRAJECTORY_DURATION_S = 600.0
#: Largest trajectory file read, bytes (256 MiB: 100 000 rows of 26 numbers at up to
#: 25 characters each fit about three times over).
MAX_TRAJECTORY_FILE_BYTES = 256 * 2**20

#: The compiled extrema kernel can run (:mod:`fosplan.core.extrema_kernel` needs numba).
_HAS_NUMBA = NUMBA_AVAILABLE

# Sample intervals whose interpolant extrema are computed together (bounds the memory
# of the (K, 6, n) coefficient and (K, 4, 4) companion arrays).
_EXTREMA_CHUNK = 8192

# Quintic Hermite basis: p(s) = sum_k C[k] @ [p0, h v0, h^2 a0, p1, h v1, h^2 a1] s^k,
# s = (t - t0) / h in [0, 1]. Rows are powers s^0..s^5 (standard closed form obtained by
# matching value, first and second derivative at both ends).
_QUINTIC = np.array(
    [
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
        [-10.0, -6.0, -1.5, 10.0, -4.0, 0.5],
        [15.0, 8.0, 1.5, -15.0, 7.0, -1.0],
        [-6.0, -3.0, -0.5, 6.0, -3.0, 0.5],
    ]
)
_QUINTIC.flags.writeable = False  # a constant, and the extrema kernel's read-only input


def _unit_roots(f: np.ndarray) -> np.ndarray:
    """Candidate roots in [0, 1] of a stack of polynomials of degree m >= 1.

    Parameters
    ----------
    f : ndarray, shape (P, m + 1)
        Coefficients, lowest power first.

    Returns
    -------
    ndarray, shape (P, m)
        The real parts of the roots, clipped to [0, 1]: in closed form for m = 2,
        otherwise the eigenvalues of each polynomial's companion matrix. A leading
        coefficient that vanishes (the polynomial has a lower degree) is replaced by
        ``1e-13`` of the largest one, which adds a root far outside [0, 1] and leaves
        the others in place.
    """
    n_p, m1 = f.shape
    m = m1 - 1
    scale = np.abs(f).max(axis=1)
    floor = np.where(scale > 0, 1e-13 * scale, 1.0)
    lead = np.where(np.abs(f[:, -1]) <= floor, np.copysign(floor, f[:, -1]), f[:, -1])
    if m == 2:
        # s = (-b -+ sqrt(b^2 - 4ac)) / 2a in the cancellation-free form; a complex pair
        # gives its real part twice
        c0, c1 = f[:, 0], f[:, 1]
        disc = c1**2 - 4.0 * lead * c0
        root = np.sqrt(np.maximum(disc, 0.0))
        qq = -0.5 * (c1 + np.copysign(root, c1))
        safe = np.where(qq == 0.0, 1.0, qq)
        real = np.where(disc >= 0.0, 1.0, 0.0)
        roots = np.column_stack([
            np.where(real > 0, qq / lead, -c1 / (2.0 * lead)),
            np.where(real > 0, np.where(qq == 0.0, 0.0, c0 / safe), -c1 / (2.0 * lead))])
    else:
        comp = np.zeros((n_p, m, m))
        comp[:, 1:, :-1] = np.eye(m - 1)
        # an infinite or subnormal polynomial gives inf / nan here; nan_to_num below
        # maps them into [0, 1] as the compiled kernel does, so numpy need not warn
        with np.errstate(divide="ignore", invalid="ignore"):
            comp[:, :, -1] = -f[:, :-1] / lead[:, None]
        try:
            roots = np.linalg.eigvals(comp).real
        except np.linalg.LinAlgError:  # no convergence: a fine grid instead of the roots
            roots = np.broadcast_to(np.linspace(0.0, 1.0, 65), (n_p, 65))
    return np.clip(np.nan_to_num(roots, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)


def _check_file_size(path: Path) -> None:
    """Refuse a trajectory file larger than :data:`MAX_TRAJECTORY_FILE_BYTES`."""
    size = path.stat().st_size
    if size > MAX_TRAJECTORY_FILE_BYTES:
        raise FileFormatError(path, f"the file has {size} bytes, more than the "
                              f"{MAX_TRAJECTORY_FILE_BYTES} bytes a trajectory file may have")


class KinematicModel(Protocol):
    """What :meth:`Trajectory.tcp_motion` needs of a robot (``fosplan.robot.Robot``)."""

    def tcp_motion(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> TcpMotion: ...


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Joint positions, velocities and accelerations at strictly increasing times.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Timestamps, s, strictly increasing, T >= 2.
    q, qd, qdd : ndarray, shape (T, n)
        Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2).
    fos : ndarray, shape (T, 4), optional
        Predicted Factor of Safety per waypoint and package edge (dimensionless).
    limits : JointLimits, optional
        When given, every sample is checked against it (positions, velocities,
        accelerations) and a :class:`~fosplan.errors.JointLimitError` names the
        first violation.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    fos: np.ndarray | None = None
    limits: JointLimits | None = None

    def __post_init__(self) -> None:
        t = as_array("t", self.t, (None,), unit="s")
        if t.shape[0] < 2:
            raise ShapeError(f"t has {t.shape[0]} sample(s); a trajectory needs at least 2")
        check_increasing("t", t, unit="s")
        n_t = t.shape[0]
        q = as_array("q", self.q, (n_t, None), unit="rad")
        n = q.shape[1]
        qd = as_array("qd", self.qd, (n_t, n), unit="rad/s")
        qdd = as_array("qdd", self.qdd, (n_t, n), unit="rad/s^2")
        for name, value in (("t", t), ("q", q), ("qd", qd), ("qdd", qdd)):
            object.__setattr__(self, name, value)
        if self.fos is not None:
            object.__setattr__(self, "fos", as_array("fos", self.fos, (n_t, N_EDGES)))
        if self.limits is not None:
            if self.limits.n != n:
                raise ShapeError(f"q has {n} joints but limits describe {self.limits.n}")
            self.limits.check(q, qd, qdd)

    # ------------------------------------------------------------------ basics
    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.q.shape[1])

    @property
    def duration(self) -> float:
        """t[-1] - t[0], s."""
        return float(self.t[-1] - self.t[0])

    def with_fos(self, fos: np.ndarray | None) -> Trajectory:
        """A copy carrying per-edge FOS of shape (T, 4).

        The copy shares this trajectory's samples, which were checked when it was made;
        only ``fos`` is checked (the planner attaches a FOS to every candidate it
        weighs, and checking the samples again cost it about 0.2 ms each time).
        """
        out = copy.copy(self)
        object.__setattr__(out, "fos", None if fos is None
                           else as_array("fos", fos, (len(self), N_EDGES)))
        return out

    def tcp_motion(self, robot: KinematicModel) -> TcpMotion:
        """TCP pose, velocity and acceleration at every sample, through ``robot``."""
        return robot.tcp_motion(self.q, self.qd, self.qdd)

    # -------------------------------------------------------------- resampling
    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate the quintic Hermite interpolant through the samples.

        The interpolant matches q, qd and qdd at every sample, so a trajectory that
        is a quintic polynomial between samples is reproduced exactly.

        Parameters
        ----------
        times : ndarray, shape (K,)
            Query times within [t[0], t[-1]], s.

        Returns
        -------
        q, qd, qdd : ndarray, shape (K, n)
        """
        ts = np.asarray(times, dtype=np.float64)
        if ts.ndim != 1:
            raise ShapeError.expected("times", ts.shape, "(K,)")
        t0, t1 = self.t[0], self.t[-1]
        span_tol = 1e-9 * max(1.0, abs(t1))
        if ts.size and (ts.min() < t0 - span_tol or ts.max() > t1 + span_tol):
            raise ValidationError(
                f"sample times span [{ts.min():.9g}, {ts.max():.9g}] s, outside the "
                f"trajectory [{t0:.9g}, {t1:.9g}] s"
            )
        ts = np.clip(ts, t0, t1)
        k = np.clip(np.searchsorted(self.t, ts, side="right") - 1, 0, len(self) - 2)
        c, h = self._coefficients(k)  # (K, 6, n), (K, 1)
        s = ((ts - self.t[k])[:, None]) / h
        pw = s[:, :, None] ** np.arange(6)[None, None, :]  # (K, 1, 6)
        pos = np.einsum("kop,kpn->kn", pw, c)
        d1 = np.arange(1, 6) * c[:, 1:, :].transpose(0, 2, 1)  # (K, n, 5)
        vel = np.einsum("kop,knp->kn", pw[:, :, :5], d1) / h
        d2 = (np.arange(2, 6) * np.arange(1, 5)) * c[:, 2:, :].transpose(0, 2, 1)
        acc = np.einsum("kop,knp->kn", pw[:, :, :4], d2) / h**2
        return pos, vel, acc

    def _coefficients(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Polynomial coefficients of the interpolant on the intervals ``k``.

        Parameters
        ----------
        k : ndarray of int, shape (K,)
            Interval indices in ``[0, T - 2]``; interval ``k`` is ``[t[k], t[k + 1]]``.

        Returns
        -------
        c : ndarray, shape (K, 6, n)
            ``q(t) = sum_p c[:, p] s^p`` with ``s = (t - t[k]) / h`` in [0, 1], rad.
        h : ndarray, shape (K, 1)
            Interval lengths, s.
        """
        h = (self.t[k + 1] - self.t[k])[:, None]
        b = np.stack(
            [self.q[k], h * self.qd[k], h**2 * self.qdd[k],
             self.q[k + 1], h * self.qd[k + 1], h**2 * self.qdd[k + 1]],
            axis=1,
        )  # (K, 6, n)
        return np.matmul(_QUINTIC, b), h

    def extrema(self, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact smallest and largest value of the interpolant per joint, and when.

        The interpolant of :meth:`sample` is a polynomial of degree 5 on each sample
        interval; its derivative of ``order`` is one of degree ``m = 5 - order``. Its
        Bernstein coefficients on the interval bound it (a polynomial on [0, 1] lies
        within the hull of its Bernstein coefficients, and the first and last are its
        end values), so only the intervals whose bound reaches beyond the extreme
        sample values are searched: there the extrema lie at the ends or at real roots
        of the next derivative, the eigenvalues of its companion matrix. Every
        eigenvalue's real part clipped to the interval is evaluated, so a complex pair
        near a double root or an inexact root only adds a candidate point.

        Parameters
        ----------
        order : {0, 1, 2}
            0: positions (rad), 1: velocities (rad/s), 2: accelerations (rad/s^2).

        Returns
        -------
        lo, t_lo, hi, t_hi : ndarray, shape (n,)
            Per joint: the smallest value of the interpolant's derivative of ``order``
            and a time at which it occurs (s), the largest value and a time (s).
        """
        if isinstance(order, bool) or order not in (0, 1, 2):
            raise ValidationError(f"order = {order!r} must be 0, 1 or 2 (q, qd or qdd)")
        return self.extrema_by_order((order,))[order]

    def extrema_by_order(self, orders: tuple[int, ...] = (0, 1, 2), *, kernel: str = "auto"
                         ) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """:meth:`extrema` of several orders at once (the coefficients computed once).

        Parameters
        ----------
        orders : tuple of {0, 1, 2}, default (0, 1, 2)
            Derivative orders: positions, velocities, accelerations.
        kernel : {"auto", "numba", "numpy"}, default "auto"
            "numba": the compiled loop of :mod:`fosplan.core.extrema_kernel` (the same
            values to round-off, about 6 times faster); "numpy": the array code below,
            the reference; "auto": the compiled loop when numba is installed.

        Returns
        -------
        dict
            ``{order: (lo, t_lo, hi, t_hi)}``, each array of shape (n,), as
            :meth:`extrema` returns them.
        """
        for order in orders:
            if isinstance(order, bool) or order not in (0, 1, 2):
                raise ValidationError(f"order = {order!r} must be 0, 1 or 2 (q, qd or qdd)")
        if kernel not in ("auto", "numba", "numpy"):
            raise ValidationError(f"kernel = {kernel!r} must be 'auto', 'numba' or 'numpy'")
        if kernel == "numba" or (kernel == "auto" and _HAS_NUMBA):
            from fosplan.core.extrema_kernel import extrema

            return extrema(self.t, self.q, self.qd, self.qdd, _QUINTIC, tuple(orders))
        n_int, n = len(self) - 1, self.n_joints
        c, h = np.empty((n_int, 6, n)), np.empty((n_int, 1))
        for start in range(0, n_int, _EXTREMA_CHUNK):
            k = np.arange(start, min(start + _EXTREMA_CHUNK, n_int))
            c[k], h[k] = self._coefficients(k)
        cols = np.arange(n)
        out = {}
        for order in orders:
            m = 5 - order
            # the derivative of ``order``: e_i = c_{i+order} (i+order)! / i! / h^order
            fac = np.array([math.perm(i + order, order) for i in range(m + 1)], dtype=float)
            e = c[:, order:, :] * (fac[None, :, None] / (h**order)[:, :, None])
            bern = np.matmul(np.array([[math.comb(k, i) / math.comb(m, i) if i <= k else 0.0
                                        for i in range(m + 1)] for k in range(m + 1)]), e)
            ends = (self.q, self.qd, self.qdd)[order]  # the end values, exactly
            i_lo, i_hi = ends.argmin(axis=0), ends.argmax(axis=0)
            lo, hi = ends[i_lo, cols].copy(), ends[i_hi, cols].copy()
            t_lo, t_hi = self.t[i_lo].copy(), self.t[i_hi].copy()
            # intervals that may hold a value beyond the extreme samples
            k_all, j_all = np.nonzero((bern.max(axis=1) > hi) | (bern.min(axis=1) < lo))
            for start in range(0, k_all.shape[0], _EXTREMA_CHUNK):
                k = k_all[start:start + _EXTREMA_CHUNK]
                j = j_all[start:start + _EXTREMA_CHUNK]
                ek = e[k, :, j]  # (P, m + 1)
                cand = np.concatenate([np.zeros((k.shape[0], 1)), np.ones((k.shape[0], 1)),
                                       _unit_roots(ek[:, 1:] * np.arange(1, m + 1))], axis=1)
                val = np.zeros_like(cand)
                for p in range(m, -1, -1):  # Horner
                    val = val * cand + ek[:, p : p + 1]
                times = self.t[k][:, None] + cand * h[k]
                rows = np.arange(k.shape[0])
                v_hi, v_lo = val.max(axis=1), val.min(axis=1)
                w_hi = times[rows, val.argmax(axis=1)]
                w_lo = times[rows, val.argmin(axis=1)]
                # the best candidate of each joint: one column per joint, -inf elsewhere
                grid_hi = np.full((k.shape[0], n), -np.inf)
                grid_lo = np.full((k.shape[0], n), np.inf)
                grid_hi[rows, j], grid_lo[rows, j] = v_hi, v_lo
                r_hi, r_lo = grid_hi.argmax(axis=0), grid_lo.argmin(axis=0)
                up = grid_hi[r_hi, cols] > hi
                down = grid_lo[r_lo, cols] < lo
                hi[up], t_hi[up] = grid_hi[r_hi, cols][up], w_hi[r_hi][up]
                lo[down], t_lo[down] = grid_lo[r_lo, cols][down], w_lo[r_lo][down]
            out[order] = (lo, t_lo, hi, t_hi)
        return out

    def peak_jerk(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact largest jerk magnitude of the interpolant per joint, and when.

        On each sample interval the interpolant of :meth:`sample` is a quintic, so its
        jerk is a quadratic in time; its largest magnitude lies at an end of the
        interval or at the quadratic's vertex.

        Returns
        -------
        peak : ndarray, shape (n,)
            Largest ``|d^3 q / dt^3|`` per joint, rad/s^3.
        t_peak : ndarray, shape (n,)
            A time at which it occurs, s.
        """
        n_int, n = len(self) - 1, self.n_joints
        peak = np.zeros(n)
        t_peak = np.full(n, self.t[0])
        for start in range(0, n_int, _EXTREMA_CHUNK):
            k = np.arange(start, min(start + _EXTREMA_CHUNK, n_int))
            c, h = self._coefficients(k)  # (K, 6, n), (K, 1)
            # jerk(s) = (6 c3 + 24 c4 s + 60 c5 s^2) / h^3, s in [0, 1]
            a0, a1, a2 = 6.0 * c[:, 3], 24.0 * c[:, 4], 60.0 * c[:, 5]
            with np.errstate(divide="ignore", invalid="ignore"):
                vertex = np.where(a2 != 0.0, -a1 / (2.0 * a2), 0.0)
            cand = np.stack([np.zeros_like(a0), np.ones_like(a0), np.clip(vertex, 0.0, 1.0)])
            val = np.abs(a0 + a1 * cand + a2 * cand**2) / (h**3)[None]  # (3, K, n)
            i_c = val.argmax(axis=0)  # (K, n)
            best = np.take_along_axis(val, i_c[None], axis=0)[0]
            i_k = best.argmax(axis=0)  # (n,)
            cols = np.arange(n)
            v = best[i_k, cols]
            up = v > peak
            s_best = np.take_along_axis(cand, i_c[None], axis=0)[0][i_k, cols]
            peak[up] = v[up]
            t_peak[up] = (self.t[k][i_k] + s_best * h[i_k, 0])[up]
        return peak, t_peak

    def resample(self, dt: float | None = None, *, n: int | None = None) -> Trajectory:
        """A dense copy at a fixed step ``dt`` (s) or with ``n`` evenly spaced samples.

        The last sample is always ``t[-1]``. FOS is not carried over (it belongs to
        the original waypoints).
        """
        if (dt is None) == (n is None):
            raise ValidationError("give exactly one of dt (s) or n (samples)")
        if dt is not None:
            if not np.isfinite(dt) or dt <= 0:
                raise ValidationError(f"dt = {dt:g} s must be > 0 s")
            times = np.arange(self.t[0], self.t[-1], dt)
            if times.size == 0 or self.t[-1] - times[-1] > 1e-12:
                times = np.append(times, self.t[-1])
            if times.size >= 2 and times[-1] - times[-2] < 1e-9 * dt:
                times = np.delete(times, -2)
        else:
            if int(n) < 2:
                raise ValidationError(f"n = {n} samples must be >= 2")
            times = np.linspace(self.t[0], self.t[-1], int(n))
        q, qd, qdd = self.sample(times)
        return Trajectory(times, q, qd, qdd, None, self.limits)

    # ---------------------------------------------------------------- file I/O
    def _columns(self) -> list[str]:
        n = self.n_joints
        cols = ["t_s"]
        cols += [f"q{i + 1}_rad" for i in range(n)]
        cols += [f"qd{i + 1}_rad_s" for i in range(n)]
        cols += [f"qdd{i + 1}_rad_s2" for i in range(n)]
        if self.fos is not None:
            cols += [f"fos{j + 1}" for j in range(N_EDGES)]
        return cols

    def to_csv(self, path: str | Path) -> None:
        """Write ``t_s, q*_rad, qd*_rad_s, qdd*_rad_s2[, fos1..fos4]``, exactly round-trippable.

        Floats are written with Python's shortest round-trip representation, so
        :meth:`from_csv` returns bit-identical arrays. The write is atomic.
        """
        parts = [self.t[:, None], self.q, self.qd, self.qdd]
        if self.fos is not None:
            parts.append(self.fos)
        table = np.hstack(parts)
        with atomic_write(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self._columns())
            for row in table.tolist():
                w.writerow([repr(x) for x in row])

    @classmethod
    def from_csv(cls, path: str | Path, *, limits: JointLimits | None = None) -> Trajectory:
        """Read a file written by :meth:`to_csv`; malformed files raise FileFormatError.

        Files larger than :data:`MAX_TRAJECTORY_FILE_BYTES`, with more than
        :data:`MAX_TRAJECTORY_SAMPLES` rows or lasting longer than
        :data:`MAX_TRAJECTORY_DURATION_S` are refused before they fill the memory.
        """
        path = Path(path)
        try:
            _check_file_size(path)
            with open(path, newline="") as fh:
                reader = csv.reader(fh)
                rows = []
                for row in reader:
                    rows.append(row)
                    if len(rows) > MAX_TRAJECTORY_SAMPLES + 1:
                        raise FileFormatError(
                            path, f"more than {MAX_TRAJECTORY_SAMPLES} samples (rows); a "
                            f"trajectory file holds at most {MAX_TRAJECTORY_SAMPLES}")
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise FileFormatError(path, f"cannot read trajectory CSV: {exc}") from None
        if not rows:
            raise FileFormatError(path, "empty file, expected a header row t_s,q1_rad,...")
        header, body = rows[0], rows[1:]
        q_cols = [c for c in header if c.startswith("q") and c.endswith("_rad")]
        n = len(q_cols)
        has_fos = any(c.startswith("fos") for c in header)
        expected = cls._header(n, has_fos)
        if header != expected:
            raise FileFormatError(
                path, f"header {header[:4]}... is not a fosplan trajectory header {expected[:4]}..."
            )
        for i, r in enumerate(body):
            if len(r) != len(expected):
                raise FileFormatError(
                    path, f"row {i + 2} has {len(r)} fields, expected {len(expected)} "
                    "(truncated file?)"
                )
        if not body:
            raise FileFormatError(path, "header only, no samples")
        try:
            table = np.array([[float(x) for x in r] for r in body], dtype=np.float64)
        except ValueError as exc:
            raise FileFormatError(path, f"non-numeric value: {exc}") from None
        return cls._from_arrays(path, table[:, 0], table[:, 1 : 1 + n],
                                table[:, 1 + n : 1 + 2 * n], table[:, 1 + 2 * n : 1 + 3 * n],
                                table[:, 1 + 3 * n :] if has_fos else None, limits)

    @staticmethod
    def _header(n: int, has_fos: bool) -> list[str]:
        cols = ["t_s"] + [f"q{i + 1}_rad" for i in range(n)]
        cols += [f"qd{i + 1}_rad_s" for i in range(n)] + [f"qdd{i + 1}_rad_s2" for i in range(n)]
        if has_fos:
            cols += [f"fos{j + 1}" for j in range(N_EDGES)]
        return cols

    @classmethod
    def _from_arrays(cls, path: Path, t: Any, q: Any, qd: Any, qdd: Any, fos: Any,
                     limits: JointLimits | None) -> Trajectory:
        n_t = len(t) if isinstance(t, list | np.ndarray) else None
        if n_t is not None and n_t > MAX_TRAJECTORY_SAMPLES:
            raise FileFormatError(path, f"t has {n_t} samples; a trajectory file holds at "
                                  f"most {MAX_TRAJECTORY_SAMPLES}")
        try:
            traj = cls(t, q, qd, qdd, fos, limits)
        except ValidationError as exc:
            raise FileFormatError(path, str(exc)) from None
        if traj.duration > MAX_TRAJECTORY_DURATION_S:
            raise FileFormatError(
                path, f"the trajectory lasts t[-1] - t[0] = {traj.duration:.6g} s, more than "
                f"the {MAX_TRAJECTORY_DURATION_S:g} s a trajectory file may describe")
        return traj

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (format name and version included)."""
        d: dict[str, Any] = {
            "format": TRAJECTORY_FORMAT,
            "version": TRAJECTORY_VERSION,
            "units": {"t": "s", "q": "rad", "qd": "rad/s", "qdd": "rad/s^2"},
            "t": self.t.tolist(),
            "q": self.q.tolist(),
            "qd": self.qd.tolist(),
            "qdd": self.qdd.tolist(),
        }
        if self.fos is not None:
            d["fos"] = self.fos.tolist()
        return d

    def to_json(self, path: str | Path) -> None:
        """Write :meth:`to_dict` as JSON atomically (floats round-trip exactly)."""
        with atomic_write(path, "w") as fh:
            json.dump(self.to_dict(), fh)

    @classmethod
    def from_json(cls, path: str | Path, *, limits: JointLimits | None = None) -> Trajectory:
        """Read a file written by :meth:`to_json`, within the size limits of :meth:`from_csv`."""
        path = Path(path)
        try:
            _check_file_size(path)
            d = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise FileFormatError(path, f"cannot read trajectory JSON: {exc}") from None
        if not isinstance(d, dict) or d.get("format") != TRAJECTORY_FORMAT:
            raise FileFormatError(path, f"not a {TRAJECTORY_FORMAT} file")
        if d.get("version") != TRAJECTORY_VERSION:
            raise FileFormatError(
                path, f"format version {d.get('version')!r}; this fosplan reads version "
                f"{TRAJECTORY_VERSION}"
            )
        missing = [k for k in ("t", "q", "qd", "qdd") if k not in d]
        if missing:
            raise FileFormatError(path, f"missing keys {missing}")
        return cls._from_arrays(path, d["t"], d["q"], d["qd"], d["qdd"], d.get("fos"), limits)

    @classmethod
    def read(cls, path: str | Path, *, limits: JointLimits | None = None) -> Trajectory:
        """Read a ``.csv`` or ``.json`` trajectory, chosen by extension."""
        suffix = Path(path).suffix.lower()
        if suffix == ".csv":
            return cls.from_csv(path, limits=limits)
        if suffix == ".json":
            return cls.from_json(path, limits=limits)
        raise FileFormatError(path, f"unknown trajectory extension {suffix!r}; use .csv or .json")

    def write(self, path: str | Path) -> None:
        """Write ``.csv`` or ``.json``, chosen by extension."""
        suffix = Path(path).suffix.lower()
        if suffix == ".csv":
            self.to_csv(path)
        elif suffix == ".json":
            self.to_json(path)
        else:
            raise ValidationError(f"unknown trajectory extension {suffix!r}; use .csv or .json")


