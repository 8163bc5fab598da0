"""The closed choices of planning, named once: strategies, FOS models, decision rules.

The planner (:data:`fosplan.planning.STRATEGIES`), the predictor
(:data:`fosplan.models.predictor.FOS_MODELS`), the command line (its ``--strategy``,
``--fos-model`` and ``--decision`` options) and the planning service (its request
schemas) all take their values from these enums, so a new choice is added in one place.
They are string enums: a member equals its value (``Strategy.fast == "fast"``).
"""

from __future__ import annotations

import enum

__all__ = ["Decision", "FosModel", "Strategy"]


class Strategy(enum.StrEnum):
    """How :func:`fosplan.planning.plan` times a path (docs/planning.md, "Strategies")."""

    optimized = "optimized"
    retime = "retime"
    sqp = "sqp"
    fast = "fast"
    uniform = "uniform"


class FosModel(enum.StrEnum):
    """The FOS model that decides: the paper's Model 3 or the measured-margin model."""

    paper = "paper"
    margin = "margin"


class Decision(enum.StrEnum):
    """FOS used against the threshold: the GPR mean, or its lower bound (mean - 1.645 std)."""

    mean = "mean"
    lower_bound = "lower-bound"
