"""The estimator base and the artifact checks every model's from_artifact shares."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.utils.validation import check_is_fitted

from fosplan.errors import ArtifactError, NotFittedError, ValidationError
from fosplan.models.estimator import (
    Estimator,
    artifact_fields,
    artifact_float_arrays,
    check_artifact_model,
    check_artifact_params,
    check_fitted,
    json_params,
)

WHERE = "<Toy artifact>"


class Toy(Estimator):
    """The smallest estimator on the base: y = slope · x."""

    _fitted_attribute = "slope_"
    _fit_advice = "call fit(x, y) first (100 % needed)"

    def __init__(self, *, scale: float = 1.0) -> None:
        self.scale = scale

    def fit(self, x: np.ndarray, y: np.ndarray) -> Toy:
        self.slope_ = float(np.dot(x, y) / np.dot(x, x)) * self.scale
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        check_fitted(self)
        return self.slope_ * np.asarray(x)


def test_fitted_state_uses_the_sklearn_protocol_and_the_project_error() -> None:
    toy = Toy()
    # the advice may hold "%": check_is_fitted formats its message with %-style
    with pytest.raises(NotFittedError, match=r"^Toy is not fitted yet; call fit\(x, y\) "
                       r"first \(100 % needed\)$"):
        toy.predict([1.0])
    toy.fit(np.array([1.0, 2.0]), np.array([2.0, 4.0]))
    check_is_fitted(toy)
    np.testing.assert_array_equal(toy.predict([3.0]), [6.0])


def test_parameters_come_from_the_signature() -> None:
    toy = Toy(scale=2.0)
    assert toy.get_params() == {"scale": 2.0}
    assert toy.set_params(scale=3.0) is toy and toy.scale == 3.0
    assert repr(toy) == "Toy(scale=3.0)"
    with pytest.raises(ValidationError, match=r"unknown Toy parameter 'slope'; valid: \['scale'\]"):
        toy.set_params(slope=1.0)
    with pytest.raises(ValidationError, match="unknown Toy parameter 'scale__x'"):
        toy.set_params(scale__x=1.0)


def test_artifact_model_and_parameter_checks() -> None:
    check_artifact_model(WHERE, {"model": "Toy", "features": ["a", "b"]}, "Toy", ("a", "b"))
    with pytest.raises(ArtifactError, match="params describe 'Other', not a 'Toy'"):
        check_artifact_model(WHERE, {"model": "Other"}, "Toy")
    with pytest.raises(ArtifactError, match="not an 'AmplitudeModel'"):
        check_artifact_model(WHERE, {}, "AmplitudeModel")
    with pytest.raises(ArtifactError, match=r"features \['b'\] differ from \['a'\]"):
        check_artifact_model(WHERE, {"model": "Toy", "features": ["b"]}, "Toy", ["a"])
    check_artifact_params(WHERE, "Toy", {"scale": 1.0}, ["scale"])
    with pytest.raises(ArtifactError, match=r"unknown Toy parameters \['a', 'b'\]"):
        check_artifact_params(WHERE, "Toy", {"b": 1, "a": 2, "scale": 1.0}, ["scale"])


def test_artifact_fields_turn_malformed_fields_into_artifact_errors() -> None:
    with artifact_fields(WHERE, {"model": "Toy", "n": "3"}, "Toy"):
        n = int({"model": "Toy", "n": "3"}["n"])
    assert n == 3
    for bad in ({"model": "Toy"}, {"model": "Toy", "n": "three"}):
        with pytest.raises(ArtifactError, match="malformed Toy params") as info:
            with artifact_fields(WHERE, bad, "Toy"):
                int(bad["n"])
        assert str(info.value).startswith(WHERE)


def test_artifact_float_arrays() -> None:
    good = {"a": np.zeros(3), "b": np.ones((2, 2)), "extra": np.zeros(1)}
    got = artifact_float_arrays(WHERE, good, {"a": (3,), "b": (2, 2)})
    assert set(got) == {"a", "b"} and np.array_equal(got["b"], good["b"])
    with pytest.raises(ArtifactError, match="lacks array 'c'"):
        artifact_float_arrays(WHERE, good, {"c": (1,)})
    with pytest.raises(ArtifactError, match=r"array 'a' has shape \(3,\) and dtype float64, "
                       r"expected \(4,\) float64"):
        artifact_float_arrays(WHERE, good, {"a": (4,)})
    with pytest.raises(ArtifactError, match="dtype int64"):
        artifact_float_arrays(WHERE, {"a": np.zeros(3, dtype=np.int64)}, {"a": (3,)})
    with pytest.raises(ArtifactError, match="array 'a' holds NaN or infinity"):
        artifact_float_arrays(WHERE, {"a": np.array([0.0, np.inf, 1.0])}, {"a": (3,)})


def test_json_params_turns_numpy_scalars_into_python_numbers() -> None:
    out = json_params({"a": np.float64(1.5), "b": np.int64(3), "c": "x", "d": None})
    assert out == {"a": 1.5, "b": 3, "c": "x", "d": None}
    assert type(out["a"]) is float and type(out["b"]) is int
