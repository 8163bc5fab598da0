"""Fixtures of the hardening tests: small valid files of every kind fosplan reads."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

PKG = {"name": "box", "mass_kg": 1.4, "envelope_m": [0.34, 0.28],
       "content_m": [0.3, 0.24, 0.05], "edge_distances_m": 0.09}


@pytest.fixture(scope="session")
def pickup_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A pickup folder written by the virtual cell (read-only for the tests)."""
    from fosplan.testbed import VirtualCell
    from fosplan.testbed.files import read_package_file, write_pickup

    d = tmp_path_factory.mktemp("pickup")
    (d / "p.json").write_text(json.dumps(PKG))
    spec, _ = read_package_file(d / "p.json")
    return write_pickup(d / "pick", VirtualCell().pickup(spec, 1), seed=1)


@pytest.fixture(scope="session")
def small_artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small model artifact folder (read-only for the tests)."""
    from fosplan.data.artifact import write_artifact

    d = tmp_path_factory.mktemp("artifact")
    return write_artifact(d / "art", "demo-kind", {"k": 0.5},
                          {"w": np.arange(12.0).reshape(3, 4), "i": np.arange(3)})
