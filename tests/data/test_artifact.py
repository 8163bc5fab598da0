"""Versioned JSON + NPZ model artifacts: round trips, and every way one can be bad."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fosplan.data.artifact import (
    ARRAYS_FILE,
    ARTIFACT_VERSION,
    MANIFEST_FILE,
    manifest_digest,
    read_artifact,
    write_artifact,
)
from fosplan.errors import ArtifactError, FileFormatError, ValidationError
from fosplan.models.fos import FOS_ARTIFACT_KIND, FOSModel

PARAMS = {"name": "demo", "k": 0.7465, "tags": ["a", "b"], "nested": {"n": 3, "ok": True}}


def _arrays() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {"weights": rng.normal(size=(5, 4)), "index": np.arange(7, dtype=np.int32),
            "mask": np.array([True, False, True]), "scalar": np.float64(2.5)}


@pytest.fixture
def artifact(tmp_path: Path) -> Path:
    return write_artifact(tmp_path / "art", "demo-kind", PARAMS, _arrays())


@pytest.fixture(scope="module")
def model() -> FOSModel:
    rng = np.random.default_rng(1)
    x = rng.uniform([0.05, 0.0, 0.0, 8.0], [0.4, 0.15, 12.0, 20.0], size=(120, 4))
    y = 2.0 / (x @ np.array([0.8, 4.0, 0.06, 0.05])) + rng.normal(scale=0.01, size=120)
    return FOSModel(random_state=3).fit(x, y)


def test_round_trip_keeps_values_dtypes_and_params(artifact: Path) -> None:
    params, arrays = read_artifact(artifact, "demo-kind")
    assert params == PARAMS
    want = _arrays()
    assert set(arrays) == set(want)
    for name, a in want.items():
        np.testing.assert_array_equal(arrays[name], a)
        assert arrays[name].dtype == np.asarray(a).dtype
    manifest = json.loads((artifact / MANIFEST_FILE).read_text())
    assert manifest["format_version"] == ARTIFACT_VERSION
    assert manifest["kind"] == "demo-kind" and "fosplan_version" in manifest
    assert manifest["arrays"]["weights"] == {"shape": [5, 4], "dtype": "<f8"}
    assert sorted(p.name for p in artifact.parent.iterdir()) == ["art"]  # no temp left


def test_fos_model_round_trip_predicts_bitwise_identically(model: FOSModel,
                                                           tmp_path: Path) -> None:
    model.save(tmp_path / "m")
    loaded = FOSModel.load(tmp_path / "m")
    rng = np.random.default_rng(2)
    q = rng.uniform([0.0, 0.0, 0.0, 5.0], [0.5, 0.2, 15.0, 25.0], size=(50, 4, 4))
    mean, std = model.predict(q, return_std=True)
    mean2, std2 = loaded.predict(q, return_std=True)
    np.testing.assert_array_equal(mean2, mean)
    np.testing.assert_array_equal(std2, std)
    np.testing.assert_array_equal(loaded.lower_bound(q), model.lower_bound(q))
    assert loaded.get_params() == model.get_params()
    assert loaded.kernel_.get_params() == model.kernel_.get_params()
    # In memory, without files, too.
    again = FOSModel.from_artifact(*model.to_artifact())
    np.testing.assert_array_equal(again.predict(q), mean)


def test_other_format_version_names_both_versions(tmp_path: Path) -> None:
    d = write_artifact(tmp_path / "v2", "demo-kind", PARAMS, _arrays(), format_version=2)
    with pytest.raises(ArtifactError, match=r"format version 2 .* not supported; this "
                       rf"fosplan reads format version {ARTIFACT_VERSION}"):
        read_artifact(d, "demo-kind")


def test_wrong_kind(artifact: Path) -> None:
    with pytest.raises(ArtifactError, match="holds a 'demo-kind' artifact, expected 'fos-model'"):
        read_artifact(artifact, FOS_ARTIFACT_KIND)
    with pytest.raises(ArtifactError, match="expected 'fos-model'"):
        FOSModel.load(artifact)


def test_flipped_byte_is_detected(artifact: Path) -> None:
    npz = artifact / ARRAYS_FILE
    data = bytearray(npz.read_bytes())
    data[len(data) // 2] ^= 0x01
    npz.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match="sha256 .* does not match .* altered"):
        read_artifact(artifact, "demo-kind")


def test_truncated_npz_is_detected(artifact: Path) -> None:
    npz = artifact / ARRAYS_FILE
    npz.write_bytes(npz.read_bytes()[:-100])
    with pytest.raises(ArtifactError, match="truncated"):
        read_artifact(artifact, "demo-kind")


@pytest.mark.parametrize("name, message", [(MANIFEST_FILE, "missing: not a fosplan artifact"),
                                           (ARRAYS_FILE, "missing: the manifest")])
def test_missing_file(artifact: Path, name: str, message: str) -> None:
    (artifact / name).unlink()
    with pytest.raises(ArtifactError, match=message) as info:
        read_artifact(artifact, "demo-kind")
    assert info.value.path == artifact / name
    assert isinstance(info.value, FileFormatError)


def test_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(ArtifactError, match="no such artifact folder"):
        read_artifact(tmp_path / "nowhere", "demo-kind")


def test_unparseable_and_foreign_manifest(artifact: Path) -> None:
    m = artifact / MANIFEST_FILE
    m.write_text('{"format": "fosplan-artifact", "kind": ')
    with pytest.raises(ArtifactError, match="unparseable manifest"):
        read_artifact(artifact, "demo-kind")
    m.write_text('{"format": "something-else"}')
    with pytest.raises(ArtifactError, match="is not a fosplan-artifact manifest"):
        read_artifact(artifact, "demo-kind")


def _rewrite(m: Path, manifest: dict) -> None:
    """Write an edited manifest with a matching digest (as a careful forger would)."""
    manifest["sha256"] = manifest_digest(manifest)
    m.write_text(json.dumps(manifest))


def test_shapes_that_differ_from_the_manifest(artifact: Path) -> None:
    m = artifact / MANIFEST_FILE
    manifest = json.loads(m.read_text())
    manifest["arrays"]["weights"]["shape"] = [4, 5]
    _rewrite(m, manifest)
    with pytest.raises(ArtifactError, match=r"'weights' has shape \(5, 4\) .* shape \(4, 5\)"):
        read_artifact(artifact, "demo-kind")
    manifest["arrays"] = {"weights": {"shape": [5, 4], "dtype": "<f8"}}
    _rewrite(m, manifest)
    with pytest.raises(ArtifactError, match="the manifest lists"):
        read_artifact(artifact, "demo-kind")


def test_edited_parameters_are_detected(artifact: Path) -> None:
    m = artifact / MANIFEST_FILE
    manifest = json.loads(m.read_text())
    assert manifest["sha256"] == manifest_digest(manifest)
    manifest["params"]["k"] = 1e6
    m.write_text(json.dumps(manifest, indent=4))
    with pytest.raises(ArtifactError, match=r"model.json: sha256 .* of the manifest does not "
                       r"match .*parameters edited"):
        read_artifact(artifact, "demo-kind")
    del manifest["sha256"]
    m.write_text(json.dumps(manifest))
    with pytest.raises(ArtifactError, match="lacks 'sha256'"):
        read_artifact(artifact, "demo-kind")


def test_the_digest_ignores_layout_only(artifact: Path) -> None:
    m = artifact / MANIFEST_FILE
    manifest = json.loads(m.read_text())
    m.write_text(json.dumps(manifest, indent=None, sort_keys=False))
    assert read_artifact(artifact, "demo-kind")[0] == PARAMS


def test_inconsistent_fos_params_are_an_artifact_error(model: FOSModel) -> None:
    params, arrays = model.to_artifact()
    arrays = dict(arrays, alpha=arrays["alpha"][:-1])
    with pytest.raises(ArtifactError, match="'alpha' has shape"):
        FOSModel.from_artifact(params, arrays)
    with pytest.raises(ArtifactError, match="malformed"):
        FOSModel.from_artifact({"model": "FOSModel", "features": ["theta", "amplitude",
                                "lateral", "axial"]}, arrays)


def test_write_refuses_pickles_nan_and_bad_names(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="dtype object"):
        write_artifact(tmp_path / "a", "demo-kind", {}, {"x": np.array([{}, 1], dtype=object)})
    with pytest.raises(ValidationError, match="JSON-ready"):
        write_artifact(tmp_path / "a", "demo-kind", {"k": float("nan")}, {})
    with pytest.raises(ValidationError, match="array name"):
        write_artifact(tmp_path / "a", "demo-kind", {}, {"../x": np.zeros(1)})
    with pytest.raises(ValidationError, match="kind"):
        write_artifact(tmp_path / "a", "Bad Kind", {}, {})
    assert not (tmp_path / "a").exists()


def test_overwrite_is_explicit_and_replaces_whole(artifact: Path) -> None:
    with pytest.raises(ArtifactError, match="not empty; pass overwrite=True"):
        write_artifact(artifact, "demo-kind", {"v": 2}, {"only": np.ones(2)})
    write_artifact(artifact, "demo-kind", {"v": 2}, {"only": np.ones(2)}, overwrite=True)
    params, arrays = read_artifact(artifact, "demo-kind")
    assert params == {"v": 2} and list(arrays) == ["only"]
    assert sorted(p.name for p in artifact.parent.iterdir()) == ["art"]


def test_failed_write_leaves_the_old_artifact_and_no_debris(artifact: Path,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    import os

    def boom(fd: int) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError, match="disk full"):
        write_artifact(artifact, "demo-kind", {"v": 2}, {"x": np.ones(3)}, overwrite=True)
    monkeypatch.undo()
    assert read_artifact(artifact, "demo-kind")[0] == PARAMS
    assert sorted(p.name for p in artifact.parent.iterdir()) == ["art"]
