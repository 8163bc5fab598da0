"""Fixtures of the service tests: observations from the virtual cell, one app per module.

The apps run their workers as threads of the test process sharing one
:class:`~fosplan.service.context.CellContext` (built once per session), so a module
starts in milliseconds; ``test_process_pool.py`` runs the real worker processes.
"""

from __future__ import annotations

import base64
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

pytest.importorskip("fastapi")

from fastapi.testclient import TestClient

from fosplan.service.app import create_app
from fosplan.service.context import CellContext
from fosplan.service.settings import ServiceSettings

TOKEN = "test-token-0123456789abcdef"


def observation_doc(name: str, seed: int = 0, *, encoded: bool = True) -> tuple[dict[str, Any],
                                                                               np.ndarray]:
    """An inline observation document of Table I package ``name`` and its points (N, 3), m."""
    from fosplan.data.cell_config import read_cell_config
    from fosplan.testbed import VirtualCell, table_one

    cfg = read_cell_config(None)
    cell = VirtualCell(cfg.build_robot(), gripper=cfg.gripper)
    obs = cell.pickup(table_one()[name], seed).observation
    pts = np.asarray(obs.point_cloud, dtype="<f8")
    pts = np.ascontiguousarray(pts[np.isfinite(pts).all(axis=1)])
    cloud: Any = ({"encoding": "float64-le", "data_b64": base64.b64encode(pts.tobytes()).decode()}
                  if encoded else pts.tolist())
    doc = {"format": "fosplan-observation", "version": 3, "package": obs.spec.to_dict(),
           "mass_estimate_kg": obs.mass_estimate_kg, "point_cloud": cloud}
    return doc, pts


@pytest.fixture(scope="session")
def cell_context() -> CellContext:
    return CellContext.build()


@pytest.fixture(scope="session")
def p11() -> tuple[dict[str, Any], np.ndarray]:
    return observation_doc("P11")


@pytest.fixture(scope="session")
def p15() -> tuple[dict[str, Any], np.ndarray]:
    return observation_doc("P15")


@pytest.fixture(scope="module")
def client(cell_context: CellContext) -> Iterator[TestClient]:
    """An app with a token, thread workers, the shared context."""
    app = create_app(ServiceSettings(token=TOKEN, pool="thread", workers=2),
                     context=cell_context)
    with TestClient(app, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        yield c
