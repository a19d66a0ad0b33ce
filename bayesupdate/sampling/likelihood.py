"""Log-posterior densities for sampling the updated parameters (docs/DESIGN.md §4).

Every density of :class:`LogPosterior` is written in the parameters p
themselves, with no Jacobian term.  Positive parameters (``Parameter.positive``)
get log π = −inf at p_j ≤ 0: the Gaussian prior of the paper is truncated to the
physical support, nothing else.

The samplers do not move in p but in the unconstrained coordinates of
:class:`LogTransform`, z_j = log p_j for a positive parameter and z_j = p_j for
the others, and sample the density of z, :class:`Unconstrained`,

    log π_z(z) = log π(p(z)) + Σ_{j positive} z_j,

the second term being log |det ∂p/∂z| (∂p_j/∂z_j = p_j = e^{z_j}): the same
distribution of p, with positivity no longer a boundary and a weakly identified
stiffness (a one-sided ridge in p) a gentler ridge in log p.

All densities share the prior of Eq. 34 (diagonal, from the parameters' prior
COVs; a parameter without a prior gets a flat one),

    log π₀(p) = −½ (p − p₀)ᵀ Q_p⁻¹ (p − p₀),

and are given up to an additive constant.  With J(p) = Σ_i R̂_iᵀR̂_i +
(p − p₀)ᵀQ_p⁻¹(p − p₀), the estimator's objective (Eq. 34):

``residual``
    log π(p) = −½ J(p) − ½ Σ_i Σ_k log q_ik(p),
    the Gaussian density of the whitened dynamic residuals R_i ~ N(0, Q_i) with
    the mode-shape projection φ_o profiled out, as in the paper.  The second
    term (the log-determinant of the diagonal Q_i of Eq. 34) is present only
    with ``logdet_q=True``.  Two choices of Q_i:

    * ``q="eq34"``: Q_i(p) recomputed at every p by the kernel's
      predictor–corrector (Sec. IV).  ``logdet_q`` defaults to True here: the
      term is part of the normalization of N(0, Q_i(p)) and depends on p as
      soon as the data are noisy (it is 0 for perfect data, Q_i = I).
    * ``q="map"``: Q_i held fixed at its value at ``q_at`` (normally the
      estimate p̂, the MAP); the log-determinant is then a constant and is
      omitted.  This is exactly the density whose Laplace approximation is
      Eq. 36: its mode is the estimator's fixed point (whose gradient Σ B̂ᵀR̂
      treats Q_i as fixed) and its Hessian there is Ḡ + Q_p⁻¹ with β = 1.

``residual-marginal``
    The ``residual`` density with the unmeasured shape φ_o integrated out under
    a flat prior instead of profiled:
    ∫ exp(−½‖Ẑ_oφ_o + Ẑ_mφ_m‖²) dφ_o ∝ exp(−½ min) det(Ẑ_oᵀẐ_o)^{−½}, so

        log π(p) = (the ``residual`` value) − ½ Σ_i log det(Ẑ_oᵀẐ_o)(p).

``modal``
    The reference for what the modal data say, without residuals.  At p the
    model is eigen-solved (``n_model_modes`` flexible modes) and each test mode
    i is paired with the model mode j(i) of largest MAC at the measured DOFs
    (:func:`~bayesupdate.modal.pair_modes`, redone at every p; a test mode left
    without partner gives −inf).  With λ_j the model eigenvalue, ψ_j the model
    shape at the measured DOFs and φ̃_i the test shape scaled to unit norm (the
    kernel's scaling), the data model is

        λ_E,i = λ_j(i)(p) + e_i,      e_i ~ N(0, q_λ,i),          (A1)
        φ̃_i  = α_i ψ_j(i)(p) + ε_i,  ε_i ~ N(0, σ_φ,i² I),       (A2)

    q_λ,i = 4σ_ω²ω_E,i² + 2σ_ω⁴ and σ_φ,i² = (1 − E[MAC])/(N_m − 1) (A2 on the
    unit-norm φ̃_i), both from the test data and so constant.  The arbitrary
    modal scale α_i is profiled at its least-squares value α_i = ψᵀφ̃/ψᵀψ, for
    which ‖φ̃ − αψ‖² = 1 − MAC(φ̃_i, ψ_j(i)).  Hence

        log π(p) = log π₀(p) − ½ Σ_i (λ_E,i − λ_j(i)(p))² / q_λ,i
                   − ½ Σ_i (N_m − 1)(1 − MAC_i(p)) / (1 − E[MAC]).

    The frequency term needs ``sigma_omega``; without ``expected_mac`` the shape
    term is dropped (the shapes then only pair the modes).

    The eigen-solution.  A model of at most ``dense_threshold`` DOFs whose mass
    matrix is positive definite at the prior mean is solved densely at every p
    by one LAPACK call for the lowest n_rigid + ``n_model_modes`` pairs
    (``scipy.linalg.eigh`` by index, K(p) and M(p) from the model's dense
    terms), n_rigid counted once by :func:`~bayesupdate.modal.solve_modes` at
    the prior mean; the lowest n_rigid of them must have zero strain energy to
    round-off and the next not (the rigid-body test of ``solve_modes``), else
    that p goes through ``solve_modes``.  The same eigenpairs as
    ``solve_modes`` (which checks symmetry and definiteness and assembles
    sparse matrices first), at about half the cost on the LADDER (288 DOFs;
    ``tests/sampling/test_likelihood.py`` checks the two paths agree).  Larger models,
    and ``dense_threshold=0``, use ``solve_modes``.

A caution on ``logdet_q`` with φ_o profiled.  Σ_k log q_ik runs over all n
residual components, but with n_o components of φ_o fitted only n − n_o = N_m
directions of R_i carry data.  For W = I the two log-determinants combine as

    log det(Ẑ_oᵀẐ_o) = 2 log|det Z_oo| − Σ_k log q_ik + log det(UᵀQ_iU),
    U = [I; −Z_oo⁻¹Z_om],

so ``residual-marginal`` (whose extra −½ log det Ẑ_oᵀẐ_o cancels the Σ log q)
keeps only the N_m-dimensional log det(UᵀQ_iU), whereas ``residual`` with
``logdet_q=True`` weights the p-dependence of Q_i over all n DOFs.  On the
planar truss (7 of 44 DOFs measured, Appendix noise, W = K⁺) this moved the
posterior mean by 0.3 σ from the estimate, against < 0.06 σ for
``logdet_q=False``, ``q="map"`` and ``residual-marginal``.

An evaluation at which the kernel or the eigen-solution fails (a singular
projection, a model that is not positive definite) returns −inf; the failures
are counted in ``LogPosterior.n_failed`` with the last message in
``LogPosterior.last_error`` (per process: counts made in pool workers stay
there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..fem.dofs import ModelError
from ..fem.parametric import ParametricModel
from ..kernel.residual import ResidualProblem
from ..measured.modes import TestModes
from ..modal.eigen import ModalError
from .densities import density_class, density_names, register_density
from .modal_density import ModalDensity
from .residual_density import MarginalResidualDensity, ResidualDensity

__all__ = ["Prior", "LogPosterior", "LogTransform", "Unconstrained", "density_names"]

# the built-in densities (a new one: its own module and one line here)
register_density("residual", ResidualDensity)
register_density("residual-marginal", MarginalResidualDensity)
register_density("modal", ModalDensity)


@dataclass(frozen=True)
class Prior:
    """Diagonal Gaussian prior truncated to the support (Eq. 34, Appendix).

    Attributes
    ----------
    mean : ndarray, shape (n_p,)
        Prior mean p₀.
    precision : ndarray, shape (n_p,)
        Diagonal of Q_p⁻¹ (0 for a parameter without a prior: flat).
    positive : ndarray of bool, shape (n_p,)
        Parameters that must stay strictly positive.
    """

    mean: np.ndarray
    precision: np.ndarray
    positive: np.ndarray

    @classmethod
    def from_model(cls, model: ParametricModel) -> Prior:
        """The prior of ``model``'s parameters (initial values, prior COVs)."""
        precision = model.prior.precision_p
        positive = np.array([q.positive for q in model.parameters], dtype=bool)
        return cls(model.initial, precision, positive)

    def in_support(self, p: np.ndarray) -> bool:
        """True when p is finite and every positive parameter is > 0."""
        return bool(np.isfinite(p).all() and (p[self.positive] > 0.0).all())

    def penalty(self, p: np.ndarray) -> float:
        """(p − p₀)ᵀ Q_p⁻¹ (p − p₀), the prior part of J."""
        dp = p - self.mean
        return float(dp @ (self.precision * dp))


class LogPosterior:
    """A log-posterior density of the parameters (module docstring for the formulas).

    The prior (:class:`Prior`) and the support are common to every density;
    the data terms come from the density registered as ``kind``
    (:mod:`bayesupdate.sampling.densities`), built as
    ``density_class(kind)(problem, **options)``.

    Parameters
    ----------
    problem : ResidualProblem
        The kernel: model, test modes, weighting W and backend.
    kind : str
        A registered density: ``"residual"``, ``"residual-marginal"``, ``"modal"``
        or one registered with :func:`~bayesupdate.sampling.densities.register_density`.
    prior : Prior, optional
        Default: :meth:`Prior.from_model` of the problem's model.
    **options
        The density's own options.  Residual kinds
        (:class:`~bayesupdate.sampling.residual_density.ResidualDensity`):
        ``q`` ({"eq34", "map"}: Q_i recomputed at every p or held at ``q_at``),
        ``logdet_q`` (include −½ Σ log q_i(p); default True with ``q="eq34"``,
        must stay off with ``q="map"``), ``q_at`` ((n_p,), where Q_i is frozen
        for ``q="map"``, normally p̂).  ``modal``
        (:class:`~bayesupdate.sampling.modal_density.ModalDensity`):
        ``n_model_modes`` (flexible model modes solved for the pairing, default
        the number of test modes + 4), ``min_mac`` (smallest MAC of a pair;
        below it −inf), ``dense_threshold`` (models with at most this many DOFs
        are eigen-solved by one dense LAPACK call; 0 never).

    Attributes
    ----------
    density : Density
        The registered density's instance; its public attributes (``q``,
        ``logdet_q``, ``q_at``, ``n_model_modes``, ...) are also read through
        the posterior.
    n_failed : int
        Evaluations that returned −inf because the kernel or eigen-solution failed.
    last_error : str
        The message of the last such failure.
    """

    def __init__(self, problem: ResidualProblem, kind: str = "residual", *,
                 prior: Prior | None = None, **options):
        cls = density_class(kind)
        self.problem = problem
        self.kind = kind
        self.prior = prior if prior is not None else Prior.from_model(problem.model)
        if self.prior.mean.shape != (problem.n_params,):
            raise ValueError(f"the prior has {self.prior.mean.size} parameters, "
                             f"the model {problem.n_params}")
        self.names = list(problem.model.names)
        self.n_failed = 0
        self.last_error = ""
        self.density = cls(problem, **options)

    def __getattr__(self, name: str):
        """The density's public attributes (``q``, ``n_model_modes``, ...)."""
        if name.startswith("_") or name == "density":
            raise AttributeError(name)
        return getattr(self.density, name)

    # ------------------------------------------------------------ building
    @classmethod
    def build(cls, model: ParametricModel, test: TestModes, kind: str = "residual",
              **options) -> LogPosterior:
        """A log posterior on a new :class:`ResidualProblem` of ``model`` and ``test``.

        ``weighting`` and ``backend`` in ``options`` go to the
        :class:`ResidualProblem` (its defaults where not given), the other
        options to the constructor (``q``, ``logdet_q``, ``q_at``, ...).
        """
        kernel = {key: options.pop(key) for key in ("weighting", "backend") if key in options}
        return cls(ResidualProblem(model, test, **kernel), kind, **options)

    # ---------------------------------------------------------- evaluation
    def __call__(self, p) -> float:
        """Evaluate log π(p) up to a constant; −inf outside the support or on failure."""
        p = np.asarray(p, dtype=float)
        if p.shape != self.prior.mean.shape:
            raise ValueError(f"parameter vector has shape {p.shape}, "
                             f"expected {self.prior.mean.shape}")
        if not self.prior.in_support(p):
            return -np.inf
        try:
            t = self._terms(p)
        except (ModelError, ModalError, np.linalg.LinAlgError) as err:
            self.n_failed += 1
            self.last_error = f"{type(err).__name__}: {err}"
            return -np.inf
        out = -0.5 * sum(t.values())
        return float(out) if np.isfinite(out) else -np.inf

    def batch(self, P) -> np.ndarray:
        """Evaluate log π at every row of ``P``, (n, n_p) → (n,) (emcee ``vectorize=True``)."""
        P = np.atleast_2d(np.asarray(P, dtype=float))
        return np.array([self(p) for p in P], dtype=float)

    def terms(self, p) -> dict[str, float]:
        """The separate terms of log π at p (no support check), for reports and tests.

        Returns
        -------
        dict
            ``prior`` ((p−p₀)ᵀQ_p⁻¹(p−p₀)) and the density's terms.  Residual
            kinds: ``misfit`` (Σ R̂ᵀR̂), ``logdet_q`` (Σ log q_i, 0 when off),
            ``logdet_n`` (Σ log det Ẑ_oᵀẐ_o, 0 unless ``residual-marginal``).
            ``modal``: ``frequency`` (Σ (λ_E − λ)²/q_λ) and ``shape``
            (Σ (N_m−1)(1−MAC)/(1−E[MAC])).  log π = −½ × (their sum).
        """
        return self._terms(self.problem.model.check_p(p))

    def _terms(self, p: np.ndarray) -> dict[str, float]:
        return {"prior": self.prior.penalty(p), **self.density.terms(p)}

    @property
    def positive(self) -> np.ndarray:
        """Parameters that must stay positive, shape (n_p,) of bool (the prior's support)."""
        return self.prior.positive

    def unconstrained(self) -> Unconstrained:
        """The density in the coordinates z of :class:`LogTransform` (log p where positive)."""
        return Unconstrained(self, LogTransform(self.positive))

    # ------------------------------------------------------------- reports
    def describe(self) -> dict[str, str]:
        """The density and its options as strings (stored with the samples)."""
        out = {
            "kind": self.kind,
            "parameterization": "density of p (no Jacobian); samplers add it in log p "
                                "(Unconstrained)",
            "support": "positive parameters > 0",
            "weighting": self.problem.weighting,
        }
        out.update(self.density.describe())
        return out


# ------------------------------------------------------ unconstrained coordinates
class LogTransform:
    """z = log p for the positive parameters, z = p for the others.

    Parameters
    ----------
    positive : array_like of bool, shape (n_p,)
        The parameters that are log-transformed.
    """

    def __init__(self, positive):
        self.positive = np.array(positive, dtype=bool).ravel()

    @property
    def n_params(self) -> int:
        """Number of parameters."""
        return int(self.positive.size)

    @property
    def is_identity(self) -> bool:
        """True when no parameter is transformed."""
        return not bool(self.positive.any())

    def to_z(self, p) -> np.ndarray:
        """z of p (any leading shape, last axis n_p); NaN where a positive p_j ≤ 0."""
        p = np.asarray(p, dtype=float)
        z = p.copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            pos = p[..., self.positive]
            z[..., self.positive] = np.where(pos > 0, np.log(np.where(pos > 0, pos, 1.0)),
                                             np.nan)
        return z

    def to_p(self, z) -> np.ndarray:
        """p of z (any leading shape, last axis n_p)."""
        z = np.asarray(z, dtype=float)
        p = z.copy()
        p[..., self.positive] = np.exp(z[..., self.positive])
        return p

    def log_jacobian(self, z) -> np.ndarray | float:
        """log |det ∂p/∂z| = Σ_{j positive} z_j (any leading shape)."""
        z = np.asarray(z, dtype=float)
        out = np.sum(z[..., self.positive], axis=-1)
        return float(out) if np.ndim(out) == 0 else out

    def gaussian_to_z(self, mean, cov) -> tuple[np.ndarray, np.ndarray]:
        """N(mean, cov) in p carried to z to first order (delta method).

        z̄ = z(mean), Σ_z = D Σ D with D = diag(1/mean_j where positive, 1 else).

        Raises
        ------
        ValueError
            If a positive parameter's mean is not > 0 (outside the support).
        """
        mean = np.asarray(mean, dtype=float).ravel()
        cov = np.asarray(cov, dtype=float)
        zbar = self.to_z(mean)
        if not np.all(np.isfinite(zbar)):
            raise ValueError("the start (Laplace) mean is outside the support: a positive "
                             "parameter is not > 0")
        d = np.where(self.positive, 1.0 / np.where(self.positive, mean, 1.0), 1.0)
        return zbar, cov * d[:, None] * d[None, :]

    def describe(self, names=None) -> str:
        """Which parameters are sampled in log p (text)."""
        if self.is_identity:
            return "p (no transform)"
        names = list(names) if names is not None else [f"p{j}" for j in range(self.n_params)]
        logs = [n for n, pos in zip(names, self.positive) if pos]
        rest = [n for n, pos in zip(names, self.positive) if not pos]
        text = f"log p for {', '.join(logs)}"
        return text + (f"; p for {', '.join(rest)}" if rest else "") + \
            " (log-Jacobian sum log p included)"


class Unconstrained:
    """A log density of p as a density of z (:class:`LogTransform`), Jacobian included.

    log π_z(z) = log π(p(z)) + Σ_{j positive} z_j.  Picklable when the density
    is (pool workers get it once).

    Parameters
    ----------
    logpost : callable
        p (n_p,) → log π(p); a ``batch`` method (n, n_p) → (n,) is used by
        :meth:`batch` when present.
    transform : LogTransform
    """

    def __init__(self, logpost, transform: LogTransform):
        self.logpost = logpost
        self.transform = transform
        n_p = transform.n_params
        self.names = list(getattr(logpost, "names", [f"p{j}" for j in range(n_p)]))

    def __call__(self, z) -> float:
        """log π_z(z); −inf where log π is −inf or not finite."""
        z = np.asarray(z, dtype=float)
        if not np.all(np.isfinite(z)):
            return -np.inf
        out = float(self.logpost(self.transform.to_p(z))) + self.transform.log_jacobian(z)
        return out if np.isfinite(out) else -np.inf

    def batch(self, Z) -> np.ndarray:
        """log π_z at every row of ``Z``, (n, n_p) → (n,)."""
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        fn = getattr(self.logpost, "batch", None)
        if fn is None:
            return np.array([self(z) for z in Z], dtype=float)
        ok = np.all(np.isfinite(Z), axis=1)
        out = np.full(Z.shape[0], -np.inf)
        if ok.any():
            vals = np.asarray(fn(self.transform.to_p(Z[ok])), dtype=float)
            vals = vals + self.transform.log_jacobian(Z[ok])
            out[ok] = np.where(np.isfinite(vals), vals, -np.inf)
        return out

    @property
    def n_failed(self) -> int:
        """Failed evaluations of the wrapped density (0 when it does not count them)."""
        return int(getattr(self.logpost, "n_failed", 0))

    @property
    def last_error(self) -> str:
        """The wrapped density's last failure message (empty when none)."""
        return str(getattr(self.logpost, "last_error", ""))

    def describe(self) -> dict[str, str]:
        """The wrapped density's description, with the sampled coordinates."""
        inner = getattr(self.logpost, "describe", None)
        out = dict(inner()) if inner is not None else {}
        out["parameterization"] = self.transform.describe(self.names)
        return out
