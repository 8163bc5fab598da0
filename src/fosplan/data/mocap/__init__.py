"""Motion-capture recordings of a package carried by a suction tool.

A run named ``NAME`` is two files side by side:

- ``NAME.npz``: arrays over ``N`` frames (time, tool pose, velocity and acceleration,
  the inner object's motion) and the envelope markers of all frames stacked in one
  ``(M, 3)`` array, frame ``i`` owning ``marker_xyz[marker_offsets[i]:marker_offsets[i + 1]]``;
- ``NAME.json``: metadata (frame rate, masses, dimensions, factor levels, source).

:func:`read_mocap_run` loads and validates one run into a :class:`MocapRun`;
:func:`list_mocap_runs` and :func:`iter_mocap_runs` walk a directory of runs. The
format is described field by field in ``docs/data-format.md``.

- :mod:`fosplan.data.mocap.schema`: the required arrays and metadata keys, validated.
- :mod:`fosplan.data.mocap.run`: the value type :class:`MocapRun`.
- :mod:`fosplan.data.mocap.files`: reading runs from disk, finding the recordings.
"""

from __future__ import annotations

from fosplan.data.mocap.files import (
    MOCAP_DIR_ENV,
    SHARED_RELATIVE,
    default_mocap_dir,
    find_mocap_dir,
    iter_mocap_runs,
    list_mocap_runs,
    read_mocap_run,
)
from fosplan.data.mocap.run import MocapRun
from fosplan.data.mocap.schema import (
    ARRAY_KEYS,
    FRAME_RATE_RTOL,
    MASS_ATOL_KG,
    METADATA_KEYS,
    QUAT_NORM_TOL,
)

__all__ = [
    "ARRAY_KEYS",
    "FRAME_RATE_RTOL",
    "MASS_ATOL_KG",
    "METADATA_KEYS",
    "MOCAP_DIR_ENV",
    "QUAT_NORM_TOL",
    "SHARED_RELATIVE",
    "MocapRun",
    "default_mocap_dir",
    "find_mocap_dir",
    "iter_mocap_runs",
    "list_mocap_runs",
    "read_mocap_run",
]
