"""Sparse K(p), M(p) and their exact derivatives.

A :class:`ParametricModel` is what every algorithm downstream sees: sparse
stiffness and mass matrices written as a polynomial in the parameters,

    K(p) = sum_k  (prod_{j in key_k} p_j) K_k ,   M(p) likewise,

where each ``key_k`` is a tuple of parameter indices (the empty tuple for the
part no parameter touches).  Element properties enter linearly (E, A, I, J,
spring rates, masses, densities), so a key holds a parameter at most once and
the derivative follows from the product rule, exactly.  The common case is
affine (every key has at most one index): K(p) = K_0 + sum_j p_j K_j.

Matrices exported from another FE code (the matrix case format) are affine by
construction: K(p) = K + sum_j (p_j - p_j^0) dK_j.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .dofs import DofMap, ModelError
from .prior import PRIOR_KINDS, Prior

__all__ = ["Parameter", "ParametricModel"]


@dataclass(frozen=True)
class Parameter:
    """An uncertain parameter of a model.

    Parameters
    ----------
    name : str
        Unique name.
    initial : float
        Initial (prior mean) value; 1.0 for a multiplier of nominal values.
    prior_cov : float or None
        Prior coefficient of variation (fraction, e.g. 0.03 for 3 %); the prior
        standard deviation is ``prior_cov * |initial|``.  ``None``: no prior.
    description : str
        Words for reports (what the parameter scales, where).
    positive : bool
        Whether the parameter must stay positive (physical multipliers).
    prior : {"normal", "lognormal"}
        The prior's kind (:mod:`bayesupdate.fem.prior`): ``normal`` (the paper's,
        mean ``initial``) or ``lognormal`` (median ``initial``, Gaussian in ln p).
    """

    name: str
    initial: float = 1.0
    prior_cov: float | None = None
    description: str = ""
    positive: bool = True
    prior: str = "normal"

    def __post_init__(self) -> None:
        if self.prior not in PRIOR_KINDS:
            raise ModelError(f"parameter {self.name!r}: unknown prior {self.prior!r}; use one "
                             f"of {', '.join(PRIOR_KINDS)}")

    @property
    def prior_std(self) -> float | None:
        """Prior standard deviation, or ``None`` without a prior."""
        if self.prior_cov is None:
            return None
        return float(self.prior_cov) * abs(float(self.initial))


def _sym_csr(a: sp.spmatrix) -> sp.csr_matrix:
    a = sp.csr_matrix(a, dtype=float)
    a.sum_duplicates()
    a.eliminate_zeros()
    return a


@dataclass
class ParametricModel:
    """Sparse parametric stiffness and mass matrices of one model.

    Parameters
    ----------
    dofs : DofMap
        Labels of the ``n_dof`` rows/columns.
    parameters : sequence of Parameter
        The ``n_p`` parameters, in order.
    stiffness_terms, mass_terms : dict
        ``{key: csr (n_dof, n_dof)}`` with ``key`` a sorted tuple of parameter
        indices; see the module docstring.
    name : str
        A name for reports.
    geometry : object, optional
        The :class:`~bayesupdate.fem.model.Model` this was assembled from (node
        coordinates, elements) for localization and plots, or ``None``.
    element_dofs : dict, optional
        ``{element id: global DOF indices}`` of every element.
    """

    dofs: DofMap
    parameters: tuple[Parameter, ...]
    stiffness_terms: dict[tuple[int, ...], sp.csr_matrix]
    mass_terms: dict[tuple[int, ...], sp.csr_matrix]
    name: str = ""
    geometry: object | None = None
    element_dofs: dict[int, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.parameters = tuple(self.parameters)
        n = self.dofs.n_dof
        names = [q.name for q in self.parameters]
        if len(set(names)) != len(names):
            raise ModelError(f"duplicate parameter names in {names}")
        for which, terms in (("stiffness", self.stiffness_terms), ("mass", self.mass_terms)):
            for key, mat in list(terms.items()):
                if mat.shape != (n, n):
                    raise ModelError(f"{which} term {key} has shape {mat.shape}, expected {(n, n)}")
                if any(j < 0 or j >= len(self.parameters) for j in key):
                    raise ModelError(f"{which} term {key} names a parameter that does not exist")
                terms[key] = _sym_csr(mat)
        self._dense_cache: dict[str, dict] = {}

    # ------------------------------------------------------------------ basics
    @property
    def n_dof(self) -> int:
        """Number of DOFs."""
        return self.dofs.n_dof

    @property
    def n_params(self) -> int:
        """Number of parameters."""
        return len(self.parameters)

    @property
    def names(self) -> list[str]:
        """Parameter names."""
        return [q.name for q in self.parameters]

    @property
    def initial(self) -> np.ndarray:
        """Initial parameter values, shape ``(n_p,)``."""
        return np.array([q.initial for q in self.parameters], dtype=float)

    @property
    def prior(self) -> Prior:
        """The prior on the parameters (kind, space, precision): :class:`~.prior.Prior`.

        Raises
        ------
        ModelError
            For a prior that cannot be set up (a lognormal one on a non-positive
            initial value, a COV that is not positive).
        """
        try:
            return Prior.from_parameters(self.parameters)
        except ValueError as exc:
            raise ModelError(str(exc)) from None

    @property
    def is_affine(self) -> bool:
        """True when K and M are affine in p (every term has at most one parameter)."""
        return all(len(k) <= 1 for t in (self.stiffness_terms, self.mass_terms) for k in t)

    def vector(self, values: Mapping[str, float | None] | None = None) -> np.ndarray:
        """The parameter vector (n_p,) with the named values, the others at their initial values.

        Parameters
        ----------
        values : mapping of str to float, optional
            ``{name: value}`` for some or all parameters (a value ``None``:
            the parameter's initial value).

        Raises
        ------
        ModelError
            ``unknown parameters [...]; the model has [...]`` for a name the
            model does not have (values are not checked: see :meth:`check_p`).
        """
        values = values or {}
        names = self.names
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ModelError(f"unknown parameters {unknown}; the model has {names}")
        p = self.initial
        for j, name in enumerate(names):
            if values.get(name) is not None:
                p[j] = float(values[name])
        return p

    def held(self, fixed: Mapping[str, float | None] | Sequence[str]) -> dict[str, float]:
        """``{name: value}`` of parameters to hold: names at their initial values, or as given.

        Parameters
        ----------
        fixed : sequence of str or mapping of str to float
            Names (held at their initial values) or ``{name: value}`` (a value
            ``None``: the initial value).

        Raises
        ------
        ModelError
            For a name the model does not have (:meth:`vector`).
        """
        values = dict(fixed) if isinstance(fixed, Mapping) else dict.fromkeys(fixed)
        p = self.vector(values)
        return {n: float(p[j]) for j, n in enumerate(self.names) if n in values}

    def check_p(self, p: Sequence[float] | None) -> np.ndarray:
        """Validate a parameter vector (``None`` gives the initial values)."""
        if p is None:
            return self.initial
        p = np.asarray(p, dtype=float)
        if p.shape != (self.n_params,):
            raise ModelError(f"parameter vector has shape {p.shape}, expected ({self.n_params},)")
        if not np.all(np.isfinite(p)):
            raise ModelError("parameter vector contains NaN or inf")
        return p

    # --------------------------------------------------------------- matrices
    @staticmethod
    def coefficient(key: tuple[int, ...], p: np.ndarray) -> float:
        """The coefficient ∏_j p_j (j in ``key``) of the term ``key`` at p."""
        c = 1.0
        for j in key:
            c *= p[j]
        return c

    def _evaluate(self, terms: Mapping, p: np.ndarray, dense: bool):
        if dense:
            cache = self._dense(terms)
            out = np.zeros((self.n_dof, self.n_dof))
            for key, mat in cache.items():
                out += self.coefficient(key, p) * mat
            return out
        out = sp.csr_matrix((self.n_dof, self.n_dof))
        for key, mat in terms.items():
            out = out + self.coefficient(key, p) * mat
        return out.tocsr()

    def _derivative(self, terms: Mapping, p: np.ndarray, j: int, dense: bool):
        src = self._dense(terms) if dense else terms
        out = np.zeros((self.n_dof, self.n_dof)) if dense else sp.csr_matrix((self.n_dof,) * 2)
        for key, mat in src.items():
            if j not in key:
                continue
            rest = list(key)
            rest.remove(j)
            out = out + self.coefficient(tuple(rest), p) * mat
        return out if dense else sp.csr_matrix(out)

    def _dense(self, terms: Mapping) -> dict:
        tag = "K" if terms is self.stiffness_terms else "M"
        if tag not in self._dense_cache:
            self._dense_cache[tag] = {k: v.toarray() for k, v in terms.items()}
        return self._dense_cache[tag]

    def stiffness(self, p=None, dense: bool = False):
        """K(p): csr ``(n_dof, n_dof)``, or an ndarray with ``dense=True``."""
        return self._evaluate(self.stiffness_terms, self.check_p(p), dense)

    def mass(self, p=None, dense: bool = False):
        """M(p): csr ``(n_dof, n_dof)``, or an ndarray with ``dense=True``."""
        return self._evaluate(self.mass_terms, self.check_p(p), dense)

    def stiffness_derivatives(self, p=None, dense: bool = False) -> list:
        """Exact ∂K/∂p_j for every parameter, a list of ``n_p`` matrices."""
        p = self.check_p(p)
        return [self._derivative(self.stiffness_terms, p, j, dense) for j in range(self.n_params)]

    def mass_derivatives(self, p=None, dense: bool = False) -> list:
        """Exact ∂M/∂p_j for every parameter, a list of ``n_p`` matrices."""
        p = self.check_p(p)
        return [self._derivative(self.mass_terms, p, j, dense) for j in range(self.n_params)]

    # ----------------------------------------------------------- constructors
    @classmethod
    def from_matrices(
        cls,
        K: sp.spmatrix | np.ndarray,
        M: sp.spmatrix | np.ndarray,
        parameters: Sequence[Parameter] = (),
        dK: Mapping[str, sp.spmatrix | np.ndarray] | None = None,
        dM: Mapping[str, sp.spmatrix | np.ndarray] | None = None,
        dofs: DofMap | None = None,
        name: str = "",
    ) -> ParametricModel:
        """An affine model from matrices at the initial parameters.

        ``K(p) = K + sum_j (p_j - initial_j) dK_j`` and likewise M (the matrix
        case format).  A parameter with neither dK nor dM is refused.
        """
        dK, dM = dict(dK or {}), dict(dM or {})
        n = K.shape[0]
        dofs = dofs or DofMap.plain(n)
        names = [q.name for q in parameters]
        for d, which in ((dK, "dK"), (dM, "dM")):
            unknown = set(d) - set(names)
            if unknown:
                raise ModelError(f"{which} given for unknown parameters {sorted(unknown)}")
        k_terms: dict[tuple[int, ...], sp.spmatrix] = {(): sp.csr_matrix(K, dtype=float)}
        m_terms: dict[tuple[int, ...], sp.spmatrix] = {(): sp.csr_matrix(M, dtype=float)}
        for j, q in enumerate(parameters):
            if q.name not in dK and q.name not in dM:
                raise ModelError(f"parameter {q.name!r} has neither dK nor dM")
            for d, terms in ((dK, k_terms), (dM, m_terms)):
                if q.name in d:
                    mat = sp.csr_matrix(d[q.name], dtype=float)
                    terms[(j,)] = mat
                    terms[()] = terms[()] - q.initial * mat
        return cls(dofs, tuple(parameters), k_terms, m_terms, name=name)

    def with_parameters(self, parameters: Sequence[Parameter]) -> ParametricModel:
        """A copy with the same matrices and new parameter metadata (same count)."""
        if len(parameters) != self.n_params:
            raise ModelError("with_parameters needs the same number of parameters")
        return ParametricModel(
            self.dofs, tuple(parameters), dict(self.stiffness_terms), dict(self.mass_terms),
            self.name, self.geometry, self.element_dofs,
        )

    def fixed(self, values: Mapping[str, float | None] | Sequence[str]) -> ParametricModel:
        """A model in which the named parameters are frozen (values as in :meth:`held`)."""
        names = self.names
        values = self.held(values)
        keep = [j for j, n in enumerate(names) if n not in values]
        new_index = {j: i for i, j in enumerate(keep)}
        fixed_val = {names.index(n): float(v) for n, v in values.items()}

        def remap(terms):
            out: dict[tuple[int, ...], sp.csr_matrix] = {}
            for key, mat in terms.items():
                c = 1.0
                new_key = []
                for j in key:
                    if j in fixed_val:
                        c *= fixed_val[j]
                    else:
                        new_key.append(new_index[j])
                k2 = tuple(sorted(new_key))
                out[k2] = out[k2] + c * mat if k2 in out else c * mat
            return out

        return ParametricModel(
            self.dofs, tuple(self.parameters[j] for j in keep), remap(self.stiffness_terms),
            remap(self.mass_terms), self.name, self.geometry, self.element_dofs,
        )

    def add_parameter(
        self, parameter: Parameter, dK: sp.spmatrix | None = None, dM: sp.spmatrix | None = None
    ) -> ParametricModel:
        """A copy with one more affine parameter: K += (p_new - initial) dK, M likewise."""
        j = self.n_params
        k_terms, m_terms = dict(self.stiffness_terms), dict(self.mass_terms)
        for d, terms in ((dK, k_terms), (dM, m_terms)):
            if d is None:
                continue
            mat = sp.csr_matrix(d, dtype=float)
            terms[(j,)] = mat
            terms[()] = terms.get((), sp.csr_matrix(mat.shape)) - parameter.initial * mat
        if dK is None and dM is None:
            raise ModelError(f"parameter {parameter.name!r} has neither dK nor dM")
        return ParametricModel(
            self.dofs, self.parameters + (parameter,), k_terms, m_terms, self.name,
            self.geometry, self.element_dofs,
        )
