"""Constants every layer shares, each defined once.

* :data:`N_EDGES`: the package edges the method speaks of. The paper's gripper holds a
  rectangular package by its top face; each of its four edges j = 1..4 has its own
  curvature θ_j, loads and FOS (Sec. III of the paper).
* :data:`PAPER_FOS_THRESHOLD`: the paper's safety threshold on the predicted FOS, 1.06
  (Sec. VI-C: the smallest FOS at which none of its calibration transports dropped).
  Planners and models default to it; a trained model stores its own.
"""

from __future__ import annotations

from typing import Final

__all__ = ["N_EDGES", "PAPER_FOS_THRESHOLD"]

#: Package edges (curvature and FOS columns).
N_EDGES: Final = 4
#: The paper's FOS threshold (dimensionless).
PAPER_FOS_THRESHOLD: Final = 1.06
