"""Figures of the reports, one home: every plot the CLI and the report draw.

Each figure function validates its input, draws with matplotlib (imported lazily, Agg
backend), writes one file atomically and closes its figure, also when writing fails
(:mod:`fosplan.evaluation.figures.canvas`). By subject:

* :mod:`~fosplan.evaluation.figures.planning`: the FOS profile of a trajectory, joint
  speeds against their limits, Table V transport times;
* :mod:`~fosplan.evaluation.figures.models`: static and dynamic curvature with the
  envelope, a real run's curvature series, Model 2's envelope fit;
* :mod:`~fosplan.evaluation.figures.testbed`: the virtual cell's drop check.
"""

from fosplan.evaluation.figures.models import (
    plot_curvature_amplitude,
    plot_curvature_series,
    plot_envelope,
)
from fosplan.evaluation.figures.planning import (
    TRANSPORT_KEYS,
    plot_fos_profile,
    plot_joint_speeds,
    plot_transport_times,
    transport_time_summary,
)
from fosplan.evaluation.figures.testbed import plot_testbed_check

__all__ = [
    "TRANSPORT_KEYS",
    "plot_curvature_amplitude",
    "plot_curvature_series",
    "plot_envelope",
    "plot_fos_profile",
    "plot_joint_speeds",
    "plot_testbed_check",
    "plot_transport_times",
    "transport_time_summary",
]
