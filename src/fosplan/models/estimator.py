"""The scikit-learn parameter protocol and the artifact files shared by the estimators.

An estimator lists its constructor parameters in ``_param_names``; :class:`EstimatorParams`
gives it ``get_params``, ``set_params`` (unknown names raise
:class:`~fosplan.errors.ValidationError` naming the valid ones) and a ``repr`` of those
parameters. :class:`ArtifactFiles` gives an estimator with ``to_artifact`` /
``from_artifact`` and an ``_artifact_kind`` its ``save`` / ``load`` of a versioned
artifact folder (:mod:`fosplan.data.artifact`).
"""

from __future__ import annotations

import os
from typing import Any, ClassVar

from fosplan.errors import ArtifactError, ValidationError

__all__ = ["ArtifactFiles", "EstimatorParams"]


class EstimatorParams:
    """``get_params`` / ``set_params`` / ``repr`` over the names in ``_param_names``."""

    _param_names: ClassVar[tuple[str, ...]] = ()

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor parameters (scikit-learn convention)."""
        return {k: getattr(self, k) for k in self._param_names}

    def set_params(self, **params: Any) -> EstimatorParams:
        """Set constructor parameters; unknown names raise ValidationError."""
        for k, v in params.items():
            if k not in self._param_names:
                raise ValidationError(f"unknown {type(self).__name__} parameter {k!r}; "
                                      f"valid: {list(self._param_names)}")
            setattr(self, k, v)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={getattr(self, k)!r}" for k in self._param_names)
        return f"{type(self).__name__}({args})"


class ArtifactFiles:
    """``save`` / ``load`` of an estimator as a versioned JSON + NPZ artifact folder."""

    _artifact_kind: ClassVar[str] = ""

    def to_artifact(self) -> tuple[dict[str, Any], dict[str, Any]]:  # pragma: no cover
        raise NotImplementedError

    @classmethod
    def from_artifact(cls, params: dict[str, Any], arrays: dict[str, Any]) -> Any:
        raise NotImplementedError  # pragma: no cover

    def save(self, directory: str | os.PathLike[str], *, overwrite: bool = False) -> None:
        """Write the fitted estimator as a versioned JSON + NPZ artifact folder.

        See :func:`fosplan.data.artifact.write_artifact`.
        """
        from fosplan.data.artifact import write_artifact

        params, arrays = self.to_artifact()
        write_artifact(directory, self._artifact_kind, params, arrays, overwrite=overwrite)

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> Any:
        """Read an estimator written by ``save``; raises ArtifactError if it was altered."""
        from fosplan.data.artifact import read_artifact

        params, arrays = read_artifact(directory, cls._artifact_kind)
        try:
            return cls.from_artifact(params, arrays)
        except ArtifactError as exc:
            raise ArtifactError(directory, exc.problem) from None
