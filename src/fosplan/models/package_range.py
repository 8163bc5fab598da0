"""The range of package shapes a predictor was trained on, for what no model input covers.

Model 2's package features X_j = [m, θ_j^s(0), l_j] are the only package inputs of the
FOS models (Eq. 4; the margin model adds θ_j^s(0)). Two properties of a package that
load its cups are not among them, so a trained model has learnt them only as they were
in its training packages:

- **the content height** (``PackageSpec.content_m[2]``): the content's centre of mass
  lies about half of it below the suction face, so an acceleration across the face
  loads the cups with a moment that grows with it. Table I's packages, the paper's and
  the training campaign's, are all 0.026-0.084 m high; the models have no term for
  a taller one.
- **the shortest edge distance** l_j: the FOS models are fitted where every l_j lies in
  the training range. A shorter edge is not always the safer one: on the virtual cell
  a package with l = 0.11 m on one pair of edges and 0.034 m on the other dropped on a
  generated path where the same package with either pair inside the range (0.1025 m,
  or 0.065 m) kept a margin of 1.76 (``docs/fos.md``).

:class:`PackageRange` holds those two ranges of the training recordings, fitted with
the predictor and saved in its artifact, and names what lies outside them. The
predictor refuses to plan for such a package unless told to extrapolate
(:meth:`fosplan.models.predictor.FOSPredictor.for_planning`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from fosplan.core import PackageSpec
from fosplan.core.checks import check_positive
from fosplan.core.package import MAX_PACKAGE_EDGE_M
from fosplan.errors import ArtifactError, ValidationError
from fosplan.models.estimator import artifact_number

__all__ = ["LENGTH_TOLERANCE_M", "PACKAGE_RANGE_KEYS", "PackageRange"]

#: How far, m, a length may lie outside the training range and still count as inside:
#: the dimensions of a soft package are known to a few millimetres (seams, bulge, a
#: ruler or a camera), so a package 1 mm taller than the tallest training package is
#: not a new kind of package.
LENGTH_TOLERANCE_M: Final = 0.005
#: The artifact's keys, each ``[lowest, highest]`` in m, with what they describe.
PACKAGE_RANGE_KEYS: Final = (("content_height_m", "content height"),
                             ("edge_distance_m", "edge distance l"))


@dataclass(frozen=True)
class PackageRange:
    """Content heights and edge distances of the training packages, m.

    Parameters
    ----------
    content_height_m : tuple of float
        (lowest, highest) content height of the training packages, m.
    edge_distance_m : tuple of float
        (lowest, highest) edge distance l_j over every edge of the training packages, m.
    """

    content_height_m: tuple[float, float]
    edge_distance_m: tuple[float, float]

    def __post_init__(self) -> None:
        for key, _ in PACKAGE_RANGE_KEYS:
            lo, hi = (float(v) for v in getattr(self, key))
            if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo <= hi
                    <= MAX_PACKAGE_EDGE_M):
                raise ValidationError(
                    f"{key} = ({lo:g}, {hi:g}) m must be a range 0 < lowest <= highest <= "
                    f"{MAX_PACKAGE_EDGE_M:g} m")
            object.__setattr__(self, key, (lo, hi))

    @classmethod
    def from_specs(cls, specs: Iterable[PackageSpec]) -> PackageRange:
        """The range of a set of packages (the training recordings' specs).

        Raises
        ------
        ValidationError
            No package given.
        """
        specs = list(specs)
        if not specs:
            raise ValidationError("no package to take the training range from")
        height = np.array([float(s.content_m[2]) for s in specs])
        edges = np.concatenate([np.asarray(s.edge_distances_m, dtype=np.float64)
                                for s in specs])
        return cls((float(height.min()), float(height.max())),
                   (float(edges.min()), float(edges.max())))

    def outside(self, content_height_m: float | None, edge_distances_m: np.ndarray, *,
                tolerance_m: float = LENGTH_TOLERANCE_M) -> tuple[str, ...]:
        """What of a package lies where no model input accounts for it.

        A content higher than the highest training content, and an edge distance
        shorter than the shortest training one, each by more than ``tolerance_m``. The
        other sides are inputs of the models or safer: a flatter content sits closer
        to the cups, a longer edge distance is Model 2's l_j
        (:meth:`FOSPredictor.beyond_training`).

        Parameters
        ----------
        content_height_m : float or None
            The package's content height, m (None: not known, not checked).
        edge_distances_m : ndarray, shape (4,)
            l_j, m.
        tolerance_m : float, default :data:`LENGTH_TOLERANCE_M`
            How far outside the range a length still counts as inside, m (>= 0).

        Returns
        -------
        tuple of str
            One description per finding, naming value, bound, unit and edge (1-4); empty
            inside the range.
        """
        tol = check_positive("tolerance_m", tolerance_m, unit="m", strict=False)
        beyond = f" by more than {1e3 * tol:g} mm"
        out = []
        top = self.content_height_m[1]
        if content_height_m is not None and content_height_m > top + tol:
            out.append(f"the content height {content_height_m:.4g} m exceeds the training "
                       f"packages' {top:.4g} m{beyond}")
        lj = np.asarray(edge_distances_m, dtype=np.float64)
        j = int(np.argmin(lj))
        if lj[j] < self.edge_distance_m[0] - tol:
            out.append(f"the edge distance l of edge {j + 1} {lj[j]:.4g} m is shorter than "
                       f"the training packages' {self.edge_distance_m[0]:.4g} m{beyond}")
        return tuple(out)

    def to_params(self) -> dict[str, list[float]]:
        """JSON-ready ``{"content_height_m": [lo, hi], "edge_distance_m": [lo, hi]}``."""
        return {key: list(getattr(self, key)) for key, _ in PACKAGE_RANGE_KEYS}

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> PackageRange:
        """Rebuild from :meth:`to_params` output.

        Raises
        ------
        ArtifactError
            A missing key, a value that is not a pair of lengths in (0, 0.8] m in order.
        """
        where = "<FOSPredictor artifact: package_range>"
        if not isinstance(params, Mapping):
            raise ArtifactError(where, f"expected a mapping, got {type(params).__name__}")
        pairs = {}
        for key, _ in PACKAGE_RANGE_KEYS:
            value = params.get(key)
            if not isinstance(value, list | tuple) or len(value) != 2:
                raise ArtifactError(where, f"{key} = {value!r} is not a pair [lowest, "
                                    "highest] in m")
            pairs[key] = tuple(float(artifact_number(where, {key: v}, key, lower=0.0,
                                                     upper=MAX_PACKAGE_EDGE_M, unit="m",
                                                     open_lower=True)) for v in value)
        try:
            return cls(**pairs)
        except ValidationError as exc:
            raise ArtifactError(where, str(exc)) from None
