"""observation.json: exact round trip and clear errors naming the file and key."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fosplan.core import PackageSpec
from fosplan.data.observation import read_observation, read_observation_file, write_observation
from fosplan.data.recording import (
    MASS_MISMATCH_WARN_FACTOR,
    MassMismatchWarning,
    PackageObservation,
    mass_mismatch_factor,
)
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


def _doc(path: Path) -> dict:
    return json.loads(path.read_text())


def test_the_cloud_is_tied_to_its_observation(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    a = write_observation(tmp_path / "a" / "observation.json",
                          PackageObservation(SPEC, 1.5, point_cloud=rng.normal(size=(50, 3))))
    b = write_observation(tmp_path / "b" / "observation.json",
                          PackageObservation(SPEC, 1.5, point_cloud=rng.normal(size=(50, 3))))
    assert _doc(a)["version"] == 3 and len(_doc(a)["point_cloud_sha256"]) == 64
    (a.parent / "cloud.ply").write_bytes((b.parent / "cloud.ply").read_bytes())
    with pytest.raises(FileFormatError, match=r"cloud.ply: sha256 .* differs from the recorded "
                       ".*another pickup"):
        read_observation(a)
    doc = _doc(a)
    del doc["point_cloud_sha256"]
    a.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match="missing key 'point_cloud_sha256'"):
        read_observation(a)


def test_version_1_without_checksums_is_still_read(tmp_path: Path) -> None:
    path = write_observation(tmp_path / "observation.json",
                             PackageObservation(SPEC, 1.5, point_cloud=np.ones((4, 3))))
    doc = _doc(path)
    doc["version"] = 1
    del doc["point_cloud_sha256"]
    path.write_text(json.dumps(doc))
    assert read_observation_file(path).version == 1
    doc["pickup_id"] = "a" * 32
    path.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match="need version 2"):
        read_observation(path)


@pytest.mark.parametrize("where", ["../outside/cloud.ply", "/tmp/cloud.ply", ".hidden.ply",
                                   "sub/../../cloud.ply", "cloud.txt", "a\\b.ply", ""])
def test_point_cloud_must_stay_in_the_folder(tmp_path: Path, where: str) -> None:
    path = write_observation(tmp_path / "pick" / "observation.json",
                             PackageObservation(SPEC, 1.5, point_cloud=np.ones((4, 3))))
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "cloud.ply").write_bytes((path.parent / "cloud.ply").read_bytes())
    doc = _doc(path)
    doc["point_cloud"] = where
    path.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match="point_cloud = .* must name a .ply or .pcd file "
                       "relative to this file"):
        read_observation(path)


def test_a_symlink_out_of_the_folder_is_refused(tmp_path: Path) -> None:
    path = write_observation(tmp_path / "pick" / "observation.json",
                             PackageObservation(SPEC, 1.5, point_cloud=np.ones((4, 3))))
    (tmp_path / "elsewhere.ply").write_bytes((path.parent / "cloud.ply").read_bytes())
    (path.parent / "link.ply").symlink_to(tmp_path / "elsewhere.ply")
    doc = _doc(path)
    doc["point_cloud"] = "link.ply"
    path.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match="resolves to .* outside the folder"):
        read_observation(path)


@pytest.mark.parametrize(("estimate", "message"), [
    (1e-12, r"mass_estimate_kg = 1e-12 kg is outside the valid range \[0.001, 7\] kg"),
    (8.0, r"mass_estimate_kg = 8 kg is outside the valid range \[0.001, 7\] kg"),
    (3.5, r"mass_estimate_kg = 3.5 kg and the mass_kg = 1.5 kg of package 'P8' differ by a "
          r"factor 2.29 \(both plus 0.05 kg\), more than 2: re-weigh"),
    ("1.5", "mass_estimate_kg = '1.5': Input should be a valid number"),
    (True, "mass_estimate_kg = True: Input should be a valid number"),
])
def test_implausible_mass_estimates_are_refused(tmp_path: Path, estimate, message) -> None:
    path = write_observation(tmp_path / "observation.json", PackageObservation(SPEC, 1.5))
    doc = _doc(path)
    doc["mass_estimate_kg"] = estimate
    path.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match=message):
        read_observation(path)


def test_a_noticeable_mass_mismatch_warns() -> None:
    with pytest.warns(MassMismatchWarning, match="differ by a factor 1.32"):
        obs = PackageObservation(SPEC, 2.0)
    assert obs.mass_estimate_kg == 2.0
    # light packages: the slack absorbs the torque sensor's offset (30 g estimated for 40 g)
    assert mass_mismatch_factor(0.04, 0.03) < MASS_MISMATCH_WARN_FACTOR
    assert mass_mismatch_factor(1.5, 1.5) == 1.0


@pytest.mark.parametrize("text", ['{"format": "fosplan-observation", "version": 2, '
                                  '"mass_estimate_kg": 1e400}',
                                  '{"format": "fosplan-observation", "format": "x"}',
                                  '[' * 40 + ']' * 40, "{\"a\": NaN}", ""])
def test_malformed_json_is_a_clean_error(tmp_path: Path, text: str) -> None:
    path = tmp_path / "observation.json"
    path.write_text(text)
    with pytest.raises(FileFormatError):
        read_observation(path)
