"""Timed joint trajectories: validation, dense resampling, CSV and JSON files."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from fosplan.core.checks import as_array, check_increasing
from fosplan.core.constants import N_EDGES
from fosplan.core.io import atomic_write
from fosplan.core.limits import JointLimits
from fosplan.core.motion import TcpMotion
from fosplan.errors import FileFormatError, ShapeError, ValidationError

__all__ = ["TRAJECTORY_FORMAT", "TRAJECTORY_VERSION", "KinematicModel", "Trajectory"]

TRAJECTORY_FORMAT = "fosplan-trajectory"
TRAJECTORY_VERSION = 1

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
        """A copy carrying per-edge FOS of shape (T, 4)."""
        return Trajectory(self.t, self.q, self.qd, self.qdd, fos, self.limits)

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
        h = (self.t[k + 1] - self.t[k])[:, None]
        s = ((ts - self.t[k])[:, None]) / h
        b = np.stack(
            [self.q[k], h * self.qd[k], h**2 * self.qdd[k],
             self.q[k + 1], h * self.qd[k + 1], h**2 * self.qdd[k + 1]],
            axis=1,
        )  # (K, 6, n)
        c = np.einsum("pj,kjn->kpn", _QUINTIC, b)  # polynomial coefficients (K, 6, n)
        pw = s[:, :, None] ** np.arange(6)[None, None, :]  # (K, 1, 6)
        pos = np.einsum("kop,kpn->kn", pw, c)
        d1 = np.arange(1, 6) * c[:, 1:, :].transpose(0, 2, 1)  # (K, n, 5)
        vel = np.einsum("kop,knp->kn", pw[:, :, :5], d1) / h
        d2 = (np.arange(2, 6) * np.arange(1, 5)) * c[:, 2:, :].transpose(0, 2, 1)
        acc = np.einsum("kop,knp->kn", pw[:, :, :4], d2) / h**2
        return pos, vel, acc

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
        """Read a file written by :meth:`to_csv`; malformed files raise FileFormatError."""
        path = Path(path)
        try:
            with open(path, newline="") as fh:
                rows = list(csv.reader(fh))
        except (OSError, UnicodeDecodeError) as exc:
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
        try:
            return cls(t, q, qd, qdd, fos, limits)
        except ValidationError as exc:
            raise FileFormatError(path, str(exc)) from None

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
        """Read a file written by :meth:`to_json`."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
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


