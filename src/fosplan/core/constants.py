"""Constants every layer shares, each defined once.

* :data:`N_EDGES`: the package edges the method speaks of. The paper's gripper holds a
  rectangular package by its top face; each of its four edges j = 1..4 has its own
  curvature θ_j, loads and FOS (Sec. III of the paper).
* :data:`PAPER_FOS_THRESHOLD`: the paper's safety threshold on the predicted FOS, 1.06
  (Sec. VI-C: the smallest FOS at which none of its calibration transports dropped).
  Planners and models default to it; a trained model stores its own.
* :data:`GRAVITY_M_S2`: standard gravity, 9.80665 m/s^2 (the conventional value adopted
  by the 3rd CGPM, 1901), and :data:`GRAVITY_BASE`, the gravity vector in the robot's
  base frame (z up). The virtual cell's physics and the models' loads use the same g.
"""

from __future__ import annotations

from typing import Final

__all__ = ["GRAVITY_BASE", "GRAVITY_M_S2", "N_EDGES", "PAPER_FOS_THRESHOLD"]

#: Package edges (curvature and FOS columns).
N_EDGES: Final = 4
#: The paper's FOS threshold (dimensionless).
PAPER_FOS_THRESHOLD: Final = 1.06
#: Standard gravity, m/s^2.
GRAVITY_M_S2: Final = 9.80665
#: Gravitational acceleration in the robot's base frame (z up), m/s^2.
GRAVITY_BASE: Final = (0.0, 0.0, -GRAVITY_M_S2)
