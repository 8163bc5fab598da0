"""The base of the fitted models: scikit-learn's estimator protocol and one artifact style.

* :class:`Estimator` is :class:`sklearn.base.BaseEstimator` (``get_params``,
  ``set_params``, ``clone``-ability and ``repr`` from the constructor signature) with
  the project's error family: an unknown parameter name raises
  :class:`~fosplan.errors.ValidationError` naming the valid ones. A subclass names
  the attribute that exists once it is fitted (``_fitted_attribute``) and what to
  call to fit it (``_fit_advice``); :func:`check_fitted` is
  :func:`sklearn.utils.validation.check_is_fitted` raising
  :class:`~fosplan.errors.NotFittedError`.
* :class:`ArtifactFiles` gives an object with ``to_artifact`` / ``from_artifact`` and
  an ``_artifact_kind`` its ``save`` / ``load`` of a versioned artifact folder
  (:mod:`fosplan.data.artifact`).
* :func:`artifact_fields`, :func:`check_artifact_model`,
  :func:`artifact_float_arrays`, :func:`artifact_number`, :func:`check_artifact_params`
  and :func:`json_params` are the checks and conversions that every ``from_artifact`` /
  ``to_artifact`` shares: a loaded model's every parameter is strictly typed and inside
  its physical or numerical range, so an edited ``model.json`` (``kappa`` 1e6, a
  negative ``amplitude_max_rad``) is refused rather than planned with.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any, ClassVar

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.exceptions import NotFittedError as SklearnNotFittedError
from sklearn.utils.validation import check_is_fitted

from fosplan.errors import ArtifactError, NotFittedError, ValidationError

__all__ = [
    "ArtifactFiles",
    "Estimator",
    "artifact_fields",
    "artifact_float_arrays",
    "artifact_number",
    "artifact_part",
    "check_artifact_model",
    "check_artifact_params",
    "check_fitted",
    "json_params",
]


class Estimator(BaseEstimator):
    """scikit-learn's ``BaseEstimator`` whose errors belong to :mod:`fosplan.errors`.

    Subclasses take keyword-only constructor parameters and store them unchanged;
    the fitted state lives in attributes ending in ``_``.
    """

    #: Attribute set by ``fit`` (and ``from_artifact``): its presence means fitted.
    _fitted_attribute: ClassVar[str] = ""
    #: Second half of the NotFittedError message, e.g. ``"call fit(x, y) first"``.
    _fit_advice: ClassVar[str] = "call fit first"

    def __sklearn_is_fitted__(self) -> bool:
        """Whether ``fit`` has run (scikit-learn's fitted-state protocol)."""
        return hasattr(self, self._fitted_attribute)

    def set_params(self, **params: Any) -> Estimator:
        """Set constructor parameters (validated at the next ``fit``).

        Parameters
        ----------
        **params
            New values by constructor parameter name.

        Returns
        -------
        self

        Raises
        ------
        ValidationError
            When a name is not a constructor parameter (nested ``a__b`` names
            included: no parameter of these estimators is itself an estimator).
        """
        valid = self._get_param_names()
        for name in params:
            if name not in valid:
                raise ValidationError(f"unknown {type(self).__name__} parameter {name!r}; "
                                      f"valid: {valid}")
        return super().set_params(**params)


def check_fitted(estimator: Estimator) -> None:
    """Raise NotFittedError unless ``estimator`` is fitted.

    Parameters
    ----------
    estimator : Estimator
        The estimator about to predict or be saved.

    Raises
    ------
    NotFittedError
        ``"<name> is not fitted yet; <estimator._fit_advice>"``.
    """
    advice = estimator._fit_advice.replace("%", "%%")
    try:
        check_is_fitted(estimator, msg=f"%(name)s is not fitted yet; {advice}")
    except SklearnNotFittedError as exc:
        raise NotFittedError(str(exc)) from None


class ArtifactFiles:
    """``save`` / ``load`` of an object as a versioned JSON + NPZ artifact folder.

    A subclass sets ``_artifact_kind`` and implements ``to_artifact`` (JSON-ready
    parameters and numeric arrays) and the class method ``from_artifact`` (their
    inverse, raising :class:`~fosplan.errors.ArtifactError` on malformed input).
    """

    _artifact_kind: ClassVar[str] = ""

    def to_artifact(self) -> tuple[dict[str, Any], dict[str, Any]]:  # pragma: no cover
        raise NotImplementedError

    @classmethod
    def from_artifact(cls, params: dict[str, Any], arrays: dict[str, Any]) -> Any:
        raise NotImplementedError  # pragma: no cover

    def save(self, directory: str | os.PathLike[str], *, overwrite: bool = False) -> None:
        """Write the fitted object as a versioned JSON + NPZ artifact folder.

        Parameters
        ----------
        directory : path
            Destination folder (see :func:`fosplan.data.artifact.write_artifact`).
        overwrite : bool
            Replace an existing artifact.
        """
        from fosplan.data.artifact import write_artifact

        params, arrays = self.to_artifact()
        write_artifact(directory, self._artifact_kind, params, arrays, overwrite=overwrite)

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> Any:
        """Read an object written by ``save``.

        Raises
        ------
        ArtifactError
            Missing files, another kind or format version, altered arrays, an edited
            manifest (naming the invalid parameter when one is out of its range) or
            malformed parameters; the message names ``directory``.
        """
        from fosplan.data.artifact import ManifestDigestError, read_artifact

        try:
            params, arrays = read_artifact(directory, cls._artifact_kind)
        except ManifestDigestError as exc:
            # refused either way; name the invalid value too when there is one
            try:
                cls.from_artifact(exc.params, exc.arrays)
            except ArtifactError as inner:
                err = ArtifactError(exc.path, f"{exc.problem}; besides, {inner.problem} "
                                    f"({inner.path})")
                err.field = inner.field
                raise err from None
            raise
        try:
            return cls.from_artifact(params, arrays)
        except ArtifactError as exc:
            err = ArtifactError(directory, exc.problem)
            err.field = exc.field
            raise err from None


@contextmanager
def artifact_fields(where: str, params: Mapping[str, Any], model: str,
                    features: Sequence[str] | None = None) -> Iterator[None]:
    """Guard the reading of artifact parameters: malformed fields raise ArtifactError.

    On entry the parameters are checked to describe ``model``
    (:func:`check_artifact_model`); inside the block, a missing key or a value of the
    wrong type (KeyError, TypeError, ValueError, AttributeError) becomes
    ``ArtifactError(where, "malformed <model> params: ...")``.

    Parameters
    ----------
    where : str
        What the error message names, e.g. ``"<FOSModel artifact>"``.
    params : mapping
        The artifact's JSON parameters.
    model : str
        Expected class name.
    features : sequence of str, optional
        Expected feature names (not checked when None).
    """
    try:
        check_artifact_model(where, params, model, features)
        yield
    except ArtifactError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ArtifactError(where, f"malformed {model} params: {exc!r}") from None


def _article(name: str) -> str:
    return "an" if name[:1] in "AEIOU" else "a"


def check_artifact_model(where: str, params: Mapping[str, Any], model: str,
                         features: Sequence[str] | None = None) -> None:
    """Check that artifact parameters describe ``model`` with these input features.

    Parameters
    ----------
    where : str
        What the error message names, e.g. ``"<FOSModel artifact>"``.
    params : mapping
        The artifact's JSON parameters; ``params["model"]`` is the class name and
        ``params["features"]`` the input feature names.
    model : str
        Expected class name.
    features : sequence of str, optional
        Expected feature names (not checked when None).

    Raises
    ------
    ArtifactError
        When the model name or the feature names differ.
    """
    if params.get("model") != model:
        raise ArtifactError(where, f"params describe {params.get('model')!r}, "
                            f"not {_article(model)} {model!r}")
    if features is not None and list(params.get("features", [])) != list(features):
        raise ArtifactError(where, f"features {params.get('features')!r} differ from "
                            f"{list(features)}")


def check_artifact_params(where: str, model: str, init: Mapping[str, Any],
                          valid: Sequence[str]) -> None:
    """Check that stored constructor parameters are all known to the estimator.

    Parameters
    ----------
    where : str
        What the error message names.
    model : str
        Class name, for the message.
    init : mapping
        Stored constructor parameters.
    valid : sequence of str
        The constructor's parameter names.

    Raises
    ------
    ArtifactError
        Naming the unknown parameters, sorted.
    """
    unknown = sorted(set(init) - set(valid))
    if unknown:
        raise ArtifactError(where, f"unknown {model} parameters {unknown}")


def artifact_float_arrays(where: str, arrays: Mapping[str, np.ndarray],
                          shapes: Mapping[str, tuple[int, ...]]) -> dict[str, np.ndarray]:
    """The named arrays of an artifact, each checked to be finite float64 of its shape.

    Parameters
    ----------
    where : str
        What the error message names.
    arrays : mapping of str to ndarray
        The artifact's arrays.
    shapes : mapping of str to tuple of int
        Expected shape of each required array, in checking order.

    Returns
    -------
    dict of str to ndarray
        The required arrays, by name.

    Raises
    ------
    ArtifactError
        When an array is missing, has another shape or dtype, or holds NaN or ±inf.
    """
    got: dict[str, np.ndarray] = {}
    for name, shape in shapes.items():
        if name not in arrays:
            raise ArtifactError(where, f"lacks array {name!r}")
        a = np.asarray(arrays[name])
        if a.shape != shape or a.dtype != np.float64:
            raise ArtifactError(where, f"array {name!r} has shape {a.shape} and dtype "
                                f"{a.dtype}, expected {shape} float64")
        if not np.isfinite(a).all():
            raise ArtifactError(where, f"array {name!r} holds NaN or infinity")
        got[name] = a
    return got


def artifact_number(where: str, params: Mapping[str, Any], key: str, *,
                    lower: float | None = None, upper: float | None = None, unit: str = "",
                    integer: bool = False, open_lower: bool = False,
                    name: str | None = None) -> Any:
    """``params[key]``, checked to be a number of the right type inside its range.

    Parameters
    ----------
    where : str
        What the error message names, e.g. ``"<AmplitudeModel artifact>"``.
    params : mapping
        The artifact's JSON parameters.
    key : str
        The parameter.
    lower, upper : float, optional
        The valid range, inclusive (``lower`` exclusive when ``open_lower``).
    unit : str
        Unit of the parameter, for the message.
    integer : bool, default False
        Require an integer (JSON ``3``, not ``3.0``); otherwise any finite number.
    open_lower : bool, default False
        Exclude ``lower`` itself.
    name : str, optional
        Name in the message (default ``key``).

    Returns
    -------
    int or float

    Raises
    ------
    ArtifactError
        A missing key, a string, boolean or non-finite value, a float where an integer
        belongs, or a value outside the range (``amplitude_max_rad = -1 rad is outside
        the valid range [0, 3.14159] rad``).
    """
    label = name or key

    def refuse(problem: str) -> ArtifactError:
        err = ArtifactError(where, problem)
        err.field = label
        return err

    if key not in params:
        raise refuse(f"lacks parameter {label!r}")
    v = params[key]
    u = f" {unit}" if unit else ""
    kinds = (int,) if integer else (int, float)
    if isinstance(v, bool) or not isinstance(v, kinds) or (
            isinstance(v, float) and not math.isfinite(v)):
        want = "an integer" if integer else "a finite number"
        raise refuse(f"{label} = {repr(v)[:40]} is not {want}{u}")
    too_low = lower is not None and (v <= lower if open_lower else v < lower)
    if too_low or (upper is not None and v > upper):
        lo = "-inf" if lower is None else f"{lower:g}"
        hi = "inf" if upper is None else f"{upper:g}"
        raise refuse(f"{label} = {v:g}{u} is outside the valid range "
                     f"{'(' if open_lower else '['}{lo}, {hi}]{u}")
    return v


def artifact_part(arrays: Mapping[str, np.ndarray], prefix: str) -> dict[str, np.ndarray]:
    """The arrays of one model inside a combined artifact: those named ``prefix + name``.

    Parameters
    ----------
    arrays : mapping of str to ndarray
        The combined artifact's arrays (e.g. ``m2_coef``, ``m3_L``).
    prefix : str
        The model's prefix (e.g. ``"m2_"``).

    Returns
    -------
    dict of str to ndarray
        By name without the prefix.
    """
    return {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}


def json_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """``params`` with numpy scalars turned into Python numbers (JSON-ready).

    Parameters
    ----------
    params : mapping
        Constructor parameters, e.g. ``get_params()``.

    Returns
    -------
    dict
        The same keys; ``numpy.generic`` values replaced by ``value.item()``.
    """
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in params.items()}
