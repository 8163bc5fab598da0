"""The scikit-learn parameter protocol shared by the project's estimators.

An estimator lists its constructor parameters in ``_param_names``; this base gives it
``get_params``, ``set_params`` (unknown names raise :class:`~fosplan.errors.ValidationError`
naming the valid ones) and a ``repr`` of those parameters.
"""

from __future__ import annotations

from typing import Any, ClassVar

from fosplan.errors import ValidationError

__all__ = ["EstimatorParams"]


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
