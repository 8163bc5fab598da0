"""observation.json: exact round trip and clear errors naming the file and key."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fosplan.core import PackageSpec
from fosplan.data.observation import read_observation, write_observation
from fosplan.data.recording import PackageObservation
from fosplan.errors import FileFormatError

SPEC = PackageSpec("P8", 1.5, [0.30, 0.25], [0.16, 0.14, 0.05], [0.09, 0.065, 0.09, 0.065])


def test_round_trip(tmp_path: Path) -> None:
    cloud = np.random.default_rng(0).normal(size=(200, 3)) * 0.1
    obs = PackageObservation(SPEC, 1.47, point_cloud=cloud)
    write_observation(tmp_path / "o" / "observation.json", obs)
    back = read_observation(tmp_path / "o" / "observation.json")
    assert back.spec == SPEC and back.mass_estimate_kg == 1.47
    np.testing.assert_array_equal(back.point_cloud, cloud)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.pop("mass_estimate_kg"), "missing key 'mass_estimate_kg'"),
    (lambda d: d.update(colour="red"), r"unknown key\(s\) \['colour'\]"),
    (lambda d: d.update(version=9), "version = 9"),
    (lambda d: d.update(mass_estimate_kg=-1), "mass_estimate_kg = -1"),
    (lambda d: d["package"].update(edge_distances_m=[0.09, 0.065]), "edge_distances_m"),
    (lambda d: d.update(point_cloud="gone.ply"), "'gone.ply' not found"),
])
def test_bad_files_name_the_key(tmp_path: Path, edit, message: str) -> None:
    path = write_observation(tmp_path / "observation.json", PackageObservation(SPEC, 1.5))
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match=message) as info:
        read_observation(path)
    assert "observation.json" in str(info.value)
