"""A model artifact is refused when any parameter is edited or out of its range.

``model.json`` carries the sha256 of the whole artifact (parameters included); each
model also checks every parameter's type and range when it loads, so a value out of
range is named even when the digest was recomputed, and the embedded model still loads
with bit-identical predictions.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fosplan.data.artifact import manifest_digest
from fosplan.errors import ArtifactError
from fosplan.models.predictor import FOSPredictor, default_model_dir


def _copy(tmp_path: Path) -> Path:
    out = tmp_path / "model"
    shutil.copytree(default_model_dir(), out)
    return out


def _edit(model: Path, path: tuple[str, ...], value: Any, *, fix_digest: bool) -> None:
    doc = json.loads((model / "model.json").read_text())
    node = doc["params"]
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    if fix_digest:
        doc["sha256"] = manifest_digest(doc)
    (model / "model.json").write_text(json.dumps(doc, indent=2, sort_keys=True))


CASES = [
    (("model1", "kappa"), 1e6, r"kappa = 1e\+06 rad/rad is outside the valid range \[-1, 2\]"),
    (("model1", "kappa"), "0.61", "kappa = '0.61' is not a finite number"),
    (("model1", "confidence"), 1.0, r"confidence = 1 is outside \(0, 1\)"),
    (("model1", "kappa_ci"), [0.7, 0.5], "kappa_ci = .* is not ordered"),
    (("model2", "amplitude_max_rad"), -1.0,
     r"amplitude_max_rad = -1 rad is outside the valid range \[0, 3.14159\] rad"),
    (("model2", "n_features_u"), 10**6, "n_features_u = 1e\\+06 is outside"),
    (("model2", "n_samples"), 10.5, "n_samples = 10.5 is not an integer"),
    (("model3", "kernel", "length_scale"), 1e9, r"kernel.length_scale = 1e\+09 is outside"),
    (("model3", "n_train"), True, "n_train = True is not an integer"),
    (("model3", "init", "max_train"), 1, "invalid FOSModel parameters: max_train = 1"),
    (("margin", "model", "intercept"), 1e3, r"intercept = 1000 \(log FOS\) is outside"),
    (("margin", "offset"), -1.0, r"offset = -1 is outside the valid range \[0, 10\]"),
    (("threshold",), 0.0, r"threshold = 0 is outside the valid range \(0, 10\]"),
    (("n_waypoints",), 5.0, "n_waypoints = 5.0 is not an integer"),
    (("step_s",), -0.02, r"step_s = -0.02 is outside the valid range \(0, 1\]"),
]


@pytest.mark.parametrize(("path", "value", "message"), CASES,
                         ids=[".".join(c[0]) + f"={c[1]!r}" for c in CASES])
def test_a_parameter_out_of_range_is_refused_and_named(tmp_path: Path, path: tuple[str, ...],
                                                       value: Any, message: str) -> None:
    model = _copy(tmp_path)
    _edit(model, path, value, fix_digest=True)
    with pytest.raises(ArtifactError, match=message):
        FOSPredictor.load(model)


def test_an_edited_parameter_fails_the_digest_and_is_named(tmp_path: Path) -> None:
    model = _copy(tmp_path)
    _edit(model, ("model1", "kappa"), 1e6, fix_digest=False)
    with pytest.raises(ArtifactError, match=r"model.json: sha256 .* of the manifest does not "
                       r"match .*; besides, kappa = 1e\+06 rad/rad is outside") as info:
        FOSPredictor.load(model)
    assert "StaticCurvatureModel" in str(info.value)
    # an edit inside the range: the digest alone refuses it
    model = _copy(tmp_path / "b")
    _edit(model, ("model1", "kappa"), 0.7, fix_digest=False)
    with pytest.raises(ArtifactError, match=r"does not match its recorded .*parameters "
                       r"edited\?\) or corrupted$"):
        FOSPredictor.load(model)


def test_the_embedded_model_loads_and_round_trips(tmp_path: Path) -> None:
    base = FOSPredictor.default()
    base.save(tmp_path / "again")
    again = FOSPredictor.load(tmp_path / "again")
    from fosplan.models.predictor import PackageState
    from fosplan.planning import min_jerk_move
    from fosplan.testbed import VirtualCell, table_one

    robot_q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    cell = VirtualCell()
    state = PackageState.from_observation(cell.pickup(table_one()["P12"], 3).observation)
    traj = min_jerk_move(robot_q0, robot_q0 + np.deg2rad([40, 10, 0, 20, 0, -10, 30]),
                         cell.robot.limits, scale=0.8)
    np.testing.assert_array_equal(again.predict(state, traj).fos, base.predict(state, traj).fos)
    doc = json.loads((default_model_dir() / "model.json").read_text())
    assert doc["sha256"] == manifest_digest(doc)
