"""Seeded trials on the virtual cell: the random numbers every experiment draws.

An experiment names what it draws (``key``), and the draws come from a
``numpy.random.SeedSequence`` of the experiment's seed and that name: the same
pickups (packing states, clouds, mass estimates) and the same execution noise on every
run, in any order, in any process, whatever else the experiment does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fosplan.core import PackageSpec, Trajectory
from fosplan.testbed import VirtualCell
from fosplan.testbed.pickup import Pickup

__all__ = ["seeded_drops", "seeded_pickups", "seeded_rngs"]


def seeded_rngs(seed: int, key: str, n: int) -> list[np.random.Generator]:
    """``n`` independent generators for what ``key`` names under ``seed``."""
    root = np.random.SeedSequence([seed, *key.encode()])
    return [np.random.default_rng(s) for s in root.spawn(n)]


def seeded_pickups(cell: VirtualCell, spec: PackageSpec, n: int, seed: int,
                   key: str) -> list[Pickup]:
    """``n`` pickups of ``spec``: each draws its own packing state, cloud and mass."""
    return [cell.pickup(spec, rng) for rng in seeded_rngs(seed, key, n)]


def seeded_drops(cell: VirtualCell, pickups: Sequence[Pickup],
                 trajectories: Sequence[Trajectory], seed: int, key: str) -> np.ndarray:
    """Execute ``trajectories[i]`` with ``pickups[i]``: dropped or not, shape (n,) bool."""
    rngs = seeded_rngs(seed, key, len(trajectories))
    runs = cell.run_batch(list(pickups), list(trajectories), rngs)
    return np.array([e.recording.dropped for e in runs], dtype=bool)
