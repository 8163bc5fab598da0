"""The library Θ(X, U) of Model 2 (Eq. 5 of the paper), built from PySINDy's libraries.

:class:`LibrarySpec` holds the layout chosen by
:class:`~fosplan.models.amplitude.AmplitudeModel`'s parameters and builds the PySINDy
library over Z = [X, U] (``"eq5"``: Eq. 5 literally, a polynomial over
[Z, sin Z]; ``"tensored"``: the terms that scale with the number of waypoints
linearly; both described on the model). :func:`compile_active_terms` turns the
names of the terms a sparse fit kept into an :class:`ActiveTerms` evaluator that
computes only those terms from Z.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from fosplan.models.amplitude_inputs import now_columns

__all__ = ["ActiveTerms", "KernelTerms", "LibraryChain", "LibrarySpec", "compile_active_terms"]

logger = logging.getLogger(__name__)

# One factor of a PySINDy term name: "sin(k v)", "cos(k v)", "v" or "v^p".
_FACTOR = re.compile(r"(sin|cos)\((\d+) ([^\s()]+)\)|([^\s^]+)(?:\^(\d+))?")


class LibraryChain:
    """Θ = PolynomialLibrary(W) of W = base(Z): Eq. 5 literally (two PySINDy libraries).

    Parameters
    ----------
    base : pysindy library
        Library of W from Z (identity plus Fourier terms).
    poly : pysindy.PolynomialLibrary
        Polynomial of W.
    """

    def __init__(self, base: Any, poly: Any) -> None:
        self.base, self.poly = base, poly

    def fit(self, z: np.ndarray) -> LibraryChain:
        """Fit both libraries on rows ``z`` of shape (N, p); returns self."""
        self.base.fit(z)
        self.poly.fit(np.asarray(self.base.transform(z)))
        return self

    def get_feature_names(self, names: list[str] | None = None) -> list[str]:
        """Names of the terms of Θ, given the names of the p columns of Z."""
        return self.poly.get_feature_names(self.base.get_feature_names(names))

    def transform(self, z: np.ndarray) -> np.ndarray:
        """Θ(z), shape (N, n_terms), of rows ``z`` of shape (N, p)."""
        return np.asarray(self.poly.transform(np.asarray(self.base.transform(z))))


@dataclass(frozen=True)
class LibrarySpec:
    """Layout of the library Θ(X, U) (see :class:`~fosplan.models.amplitude.AmplitudeModel`).

    Parameters
    ----------
    kind : {"tensored", "eq5"}
        Library layout.
    degree : {1, 2}
        ``"eq5"``: degree of the polynomial over W. ``"tensored"``: 2 adds the
        products of the current waypoint's rates and accelerations.
    fourier_frequencies : int
        Harmonics k of sin(k Z) (>= 0).
    include_cos : bool
        Add cos(k Z) as well.
    features : {"paper", "inertial"}
        Control feature set of U (:data:`~fosplan.models.amplitude_inputs.CONTROL_FEATURES`):
        which of the first waypoint's columns are rates and accelerations.
    """

    kind: str
    degree: int
    fourier_frequencies: int
    include_cos: bool
    features: str = "paper"

    def library(self, n_x: int, n_u: int) -> Any:
        """The unfitted PySINDy library over Z = [X, U] of n_x + n_u columns."""
        import pysindy as ps

        k = int(self.fourier_frequencies)
        cos = bool(self.include_cos)
        if self.kind == "eq5":
            base = ps.IdentityLibrary()
            if k > 0:
                base = base + ps.FourierLibrary(n_frequencies=k, include_cos=cos)
            return LibraryChain(base, ps.PolynomialLibrary(degree=int(self.degree),
                                                           include_bias=True))
        xs = list(range(n_x))
        us = list(range(n_x, n_x + n_u))
        # Current-waypoint rates and accelerations (columns 6..17 of the first block of
        # Eq. 4; every channel of the inertial set).
        cols = now_columns(self.features)
        now = [n_x + c for c in range(cols.start, cols.stop)] if n_u >= cols.stop else us
        libs = [ps.PolynomialLibrary(degree=2, include_bias=True),   # 1, X, X⊗X
                ps.IdentityLibrary(),                                # U
                ps.IdentityLibrary()]                                # X (tensor factor only)
        inputs = [xs, us, xs]
        exclude = [2]
        tensors = [[0, 1, 1]]                                        # X⊗U
        if k > 0:
            libs += [ps.FourierLibrary(n_frequencies=k, include_cos=cos),  # sin U
                     ps.FourierLibrary(n_frequencies=k, include_cos=cos)]  # sin X
            inputs += [us, xs]
            tensors = [[0, 1, 1, 0, 0], [0, 0, 1, 1, 0]]             # X⊗U, X⊗sin U
        if int(self.degree) == 2:
            libs.append(ps.PolynomialLibrary(degree=2, include_bias=False))  # u_now⊗u_now
            inputs.append(now)
            tensors = [[*row, 0] for row in tensors]
        return ps.GeneralizedLibrary(libs, tensor_array=tensors, inputs_per_library=inputs,
                                     exclude_libraries=exclude)

    def build(self, z: np.ndarray, n_x: int, names: list[str]
              ) -> tuple[Any, np.ndarray, list[str]]:
        """The fitted library, the columns of its distinct terms and their names.

        Parameters
        ----------
        z : ndarray, shape (N >= 1, n_x + n_u)
            Rows of Z = [X, U]; the library is fitted on the first.
        n_x : int
            Columns of X.
        names : list of str
            Names of the columns of Z.

        Returns
        -------
        library : pysindy library
            Fitted on ``z[:1]``.
        cols : ndarray of int, shape (n_terms,)
            Columns of the library's output that are kept.
        term_names : list of str
            Their names.
        """
        lib = self.library(n_x, z.shape[1] - n_x)
        lib.fit(z[:1])
        all_names = list(lib.get_feature_names(names))
        # GeneralizedLibrary repeats a term that two sub-libraries both produce (the
        # linear u_now terms); keep the first copy of each name.
        seen: set[str] = set()
        cols = []
        for i, nm in enumerate(all_names):
            if nm not in seen:
                seen.add(nm)
                cols.append(i)
        return lib, np.asarray(cols), [all_names[i] for i in cols]

    def n_terms(self, n_x: int, n_u: int) -> int:
        """Number of distinct terms for X of n_x and U of n_u columns (without data)."""
        lib = self.library(n_x, n_u)
        lib.fit(np.zeros((1, n_x + n_u)))
        return len(set(lib.get_feature_names()))


class KernelTerms(NamedTuple):
    """:class:`ActiveTerms` as the integer and float arrays of a compiled kernel
    (:func:`fosplan.models.fos_kernels.motion_inputs`).

    Attributes
    ----------
    column, kind, harmonic : ndarray of int64, shape (F,)
        Input column of Z, kind (0 the input, 1 sin(k v), 2 cos(k v)) and harmonic k of
        every distinct factor.
    products : ndarray of int64, shape (K, width)
        Factor columns multiplied into each term, 1-based (0 is the constant 1).
    coef : ndarray, shape (K,)
        Coefficients of the terms, rad per unit of the term.
    """

    column: np.ndarray
    kind: np.ndarray
    harmonic: np.ndarray
    products: np.ndarray
    coef: np.ndarray


_KIND_CODES = {"id": 0, "sin": 1, "cos": 2}


@dataclass(frozen=True, eq=False)
class ActiveTerms:
    """The library terms a sparse fit kept, evaluated directly from Z.

    Each term is a product of factors ``v``, ``sin(k v)`` or ``cos(k v)`` of the
    inputs; the distinct factors are computed once (a few dozen columns instead of
    the whole library) and every term is a product of a few of them.

    Attributes
    ----------
    index : ndarray of int, shape (k,)
        Positions of the kept terms among the library terms.
    coef : ndarray, shape (k,)
        Their coefficients, rad per unit of the term.
    factor_specs : list of tuple (int, str, int)
        Distinct factors ``(input column, "id" | "sin" | "cos", harmonic k)``.
    products : ndarray of int, shape (k, width)
        Factor columns multiplied into each term (0 is the constant 1, padding).
    parsed : bool
        False when a term name did not parse (then :meth:`matrix` is not to be used).
    """

    index: np.ndarray
    coef: np.ndarray
    factor_specs: list[tuple[int, str, int]]
    products: np.ndarray
    parsed: bool

    def kernel_arrays(self) -> KernelTerms:
        """The terms as contiguous arrays for a compiled kernel (:class:`KernelTerms`)."""
        spec = self.factor_specs
        return KernelTerms(np.array([c for c, _, _ in spec], dtype=np.int64),
                           np.array([_KIND_CODES[f] for _, f, _ in spec], dtype=np.int64),
                           np.array([k for _, _, k in spec], dtype=np.int64),
                           np.ascontiguousarray(self.products, dtype=np.int64),
                           np.ascontiguousarray(self.coef, dtype=np.float64))

    def matrix(self, z: np.ndarray) -> np.ndarray:
        """The kept terms at rows ``z`` of shape (N, p): shape (N, k), column-major.

        The factors and the products are formed one term at a time over all rows
        (contiguous rows of a (k, N) array, whose transpose is returned): the same
        products, in the same order, as gathering factor columns of a row-major
        array, and the same column-major layout as the library's own Θ.
        """
        if self.products.shape[1] == 0:
            return np.ones((z.shape[0], self.products.shape[0]))
        f = np.empty((len(self.factor_specs) + 1, z.shape[0]))
        f[0] = 1.0
        for c, (i, fn, k) in enumerate(self.factor_specs, start=1):
            v = z[:, i]
            f[c] = v if fn == "id" else (np.sin(k * v) if fn == "sin" else np.cos(k * v))
        out = f[self.products[:, 0]]
        for s in range(1, self.products.shape[1]):
            out *= f[self.products[:, s]]
        return out.T


def compile_active_terms(term_names: list[str], input_names: list[str],
                         coef: np.ndarray) -> ActiveTerms:
    """Parse the names of the non-zero terms into an :class:`ActiveTerms` evaluator.

    Parameters
    ----------
    term_names : list of str
        PySINDy names of the terms with a non-zero coefficient, in library order.
    input_names : list of str
        Names of the columns of Z.
    coef : ndarray, shape (n_terms,)
        Coefficients of all library terms (the non-zero ones are kept).

    Returns
    -------
    ActiveTerms
        ``parsed`` is False when a name holds an unknown input or pattern.
    """
    index = {n: i for i, n in enumerate(input_names)}
    factors: list[tuple[int, str, int]] = []
    slot: dict[tuple[int, str, int], int] = {}
    terms: list[list[int]] = []
    ok = True
    for nm in term_names:
        cols: list[int] = []
        for m in ([] if nm == "1" else _FACTOR.finditer(nm)):
            var = m.group(3) if m.group(1) else m.group(4)
            if var not in index:
                ok = False
                break
            key = ((index[var], m.group(1), int(m.group(2))) if m.group(1)
                   else (index[var], "id", 1))
            if key not in slot:
                slot[key] = len(factors) + 1   # column 0 is the constant 1
                factors.append(key)
            cols.extend([slot[key]] * (1 if m.group(1) else int(m.group(5) or 1)))
        terms.append(cols)
    active = np.flatnonzero(coef)
    width = max((len(c) for c in terms), default=0)
    products = np.array([c + [0] * (width - len(c)) for c in terms],
                        dtype=np.int64).reshape(len(terms), width)
    return ActiveTerms(active, np.asarray(coef)[active], factors, products, ok)
