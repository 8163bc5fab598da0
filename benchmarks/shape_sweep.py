"""What ``content_height.py`` and ``edge_distance.py`` share: one package, planned and run.

:func:`sweep_row` picks a package up a few times, plans every pickup on every path with
the embedded model as ``fosplan plan --allow-outside-training`` plans it, executes each
plan a few times on the virtual cell and summarises the drops.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from fosplan.core import PackageSpec
from fosplan.errors import ValidationError
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import joint_path, plan
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell


class Sweep:
    """The robot, the cell, the predictor (outside packages allowed) and the paths."""

    def __init__(self, tasks: Sequence[Any]) -> None:
        self.robot = Robot()
        self.cell = VirtualCell(self.robot)
        self.predictor = FOSPredictor.default().with_options(allow_outside_training=True)
        self.tasks = list(tasks)
        self.paths = [joint_path(self.robot, t).path for t in self.tasks]
        #: half the cup pattern's extent along TCP x and y, m (the envelope is this plus l)
        self.half = np.abs(self.cell.gripper.cup_positions_m[:, :2]).max(axis=0)

    def row(self, spec: PackageSpec, pickups: int, repeats: int, pickup_seed: int,
            execution_seed: int) -> dict[str, Any]:
        """Plans, feasible plans, executions, drops, the smallest true margin and the
        paths that dropped, for ``pickups`` pickups of ``spec`` (a pickup whose cloud
        gives no curvature on an edge is left out, as the cell would re-image it)."""
        picks, trajs, where, plans = [], [], [], 0
        for k in range(pickups):
            pick = self.cell.pickup(spec, np.random.default_rng([pickup_seed, k]))
            try:
                state = PackageState.from_observation(pick.observation)
            except ValidationError:
                continue
            for task, path in zip(self.tasks, self.paths, strict=True):
                res = plan(self.robot, path, self.predictor.for_planning(state))
                plans += 1
                if res.ok:
                    picks += [pick] * repeats
                    trajs += [res.trajectory] * repeats
                    where += [task.name] * repeats
        ex = self.cell.run_batch(picks, trajs, execution_seed) if picks else []
        return {"plans": plans, "feasible": len(picks) // repeats, "executions": len(ex),
                "drops": int(sum(e.recording.dropped for e in ex)),
                "smallest_true_margin": round(min(float(e.truth.margin) for e in ex), 3)
                if ex else None,
                "paths_dropped": sorted({w for w, e in zip(where, ex, strict=True)
                                         if e.recording.dropped})}
