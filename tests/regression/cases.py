"""The behaviour pinned by the regression baseline: one function, run before and after.

Embedded model: the FOS profile (both decision models) of a τ3 and a τ5 plan for a
light and a heavy evaluation package; Table V on a small slice (τ3, P11 and P19, two
pickups each, seed 5) with the paper's Model 3. All numbers come from fixed seeds.
"""

from __future__ import annotations

import numpy as np

from fosplan.evaluation.table5 import table_five
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import joint_path, load_task, plan
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one


def behaviour() -> dict[str, np.ndarray]:
    """Every pinned figure, by name (arrays of float, int or str)."""
    robot = Robot()
    cell = VirtualCell(robot)
    base = FOSPredictor.default()
    out: dict[str, np.ndarray] = {}
    for task in ("tau3", "tau5"):
        path = joint_path(robot, load_task(task)).path
        for name in ("P11", "P19"):
            pick = cell.pickup(table_one()[name], 5)
            state = PackageState.from_observation(pick.observation)
            for rule in ("paper", "margin"):
                pred = base.with_options(fos_model=rule)
                res = plan(robot, path, pred.for_planning(state),
                           threshold=pred.active_threshold)
                key = f"{task}_{name}_{rule}"
                out[f"{key}_status"] = np.array(res.status.name)
                if res.trajectory is not None:
                    tr = res.trajectory
                    out[f"{key}_t"] = tr.t
                    out[f"{key}_q"] = tr.q
                    out[f"{key}_fos"] = pred.predict(state, tr).fos
    pred = base.with_options(conservative_z=None, fos_model="paper")
    res = table_five(pred, tasks=("tau3",), packages=("P11", "P19"), repeats=2, seed=5)
    for row in res["rows"]:
        for k, v in row.items():
            # planning latencies are measured wall-clock times, not behaviour
            if isinstance(v, (int, float)) and not isinstance(v, bool) and "time" not in k:
                out[f"table5_{row['package']}_{k}"] = np.array(float(v))
    return out
