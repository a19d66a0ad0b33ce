"""The prior on a model's parameters: its kind per parameter and the space it is Gaussian in.

Every estimator and sampler reads the prior from here (:attr:`ParametricModel.prior
<bayesupdate.fem.parametric.ParametricModel.prior>`), so that a new kind is added in
one place.  Two kinds (docs/DESIGN.md §4e):

``normal``
    p ~ N(p₀, σ²) with σ = COV·|p₀| (Eq. 34, the paper's prior).  The paper calls it
    "not technically correct" for a positive stiffness: it gives negative values
    weight.
``lognormal``
    ln p ~ N(ln p₀, s²), s² = ln(1 + COV²): median p₀, the same COV, positive by
    construction.  Estimated in u = ln p, where the prior is Gaussian: the
    residual's Jacobian becomes ∂r/∂u = p·∂r/∂p, the prior term (u − u₀)²/s², and
    the Laplace covariance is Gaussian in u; its interval maps back exactly
    (asymmetric in p), and the delta-method σ_p = p·σ_u stands where a single σ is
    wanted.

Coordinates: ``t`` below is the space each parameter's prior is Gaussian in (p for
``normal``, ln p for ``lognormal``).  A parameter without a prior COV has a flat
prior (precision 0) in p.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["PRIOR_KINDS", "Prior", "check_prior"]

#: The prior kinds a parameter may have.
PRIOR_KINDS = ("normal", "lognormal")


def check_prior(name: str, kind: str, initial: float, prior_cov: float | None) -> None:
    """Raise ``ValueError`` (one line) for a prior that cannot be set up.

    Parameters
    ----------
    name : str
        The parameter, for the message.
    kind : str
        One of :data:`PRIOR_KINDS`.
    initial : float
        Prior mean (``normal``) or median (``lognormal``).
    prior_cov : float or None
        Coefficient of variation (fraction); ``None``: no prior.
    """
    if kind not in PRIOR_KINDS:
        raise ValueError(f"parameter {name!r}: unknown prior {kind!r}; use one of "
                         f"{', '.join(PRIOR_KINDS)}")
    if prior_cov is not None and not (np.isfinite(prior_cov) and prior_cov > 0):
        raise ValueError(f"parameter {name!r}: prior COV {prior_cov} must be positive "
                         "(omit it for no prior)")
    if kind == "lognormal":
        if not (np.isfinite(initial) and initial > 0):
            raise ValueError(f"parameter {name!r}: a lognormal prior needs a positive "
                             f"initial value (its median), got {initial}")
        if prior_cov is None:
            raise ValueError(f"parameter {name!r}: a lognormal prior needs prior_cov")


@dataclass(frozen=True, eq=False)
class Prior:
    """Independent priors on the ``n_p`` parameters, each Gaussian in its own space t.

    Attributes
    ----------
    names : tuple of str
    kinds : tuple of str
        ``normal`` or ``lognormal`` per parameter.
    initial : ndarray, shape (n_p,)
        p₀: the prior mean (``normal``) or median (``lognormal``).
    prior_cov : ndarray, shape (n_p,)
        The COVs (NaN where a parameter has no prior).
    """

    names: tuple[str, ...]
    kinds: tuple[str, ...]
    initial: np.ndarray
    prior_cov: np.ndarray

    @classmethod
    def from_parameters(cls, parameters: Sequence) -> Prior:
        """The prior of :class:`~bayesupdate.fem.parametric.Parameter` objects (checked)."""
        for q in parameters:
            check_prior(q.name, q.prior, float(q.initial), q.prior_cov)
        return cls(tuple(q.name for q in parameters), tuple(q.prior for q in parameters),
                   np.array([float(q.initial) for q in parameters]),
                   np.array([np.nan if q.prior_cov is None else float(q.prior_cov)
                             for q in parameters]))

    # ----------------------------------------------------------------- spaces
    @property
    def log(self) -> np.ndarray:
        """Which parameters are estimated in ln p, shape (n_p,) of bool."""
        return np.array([k == "lognormal" for k in self.kinds], dtype=bool)

    @property
    def any_log(self) -> bool:
        """Whether any parameter is lognormal."""
        return bool(self.log.any())

    def to_t(self, p: np.ndarray) -> np.ndarray:
        """t(p): ln p where lognormal, p elsewhere (NaN for p ≤ 0 where lognormal)."""
        p = np.asarray(p, dtype=float)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.log, np.log(np.where(p > 0, p, np.nan)), p)

    def to_p(self, t: np.ndarray) -> np.ndarray:
        """p(t): exp t where lognormal, t elsewhere."""
        t = np.asarray(t, dtype=float)
        with np.errstate(over="ignore"):
            return np.where(self.log, np.exp(np.where(self.log, t, 0.0)), t)

    def dp_dt(self, p: np.ndarray) -> np.ndarray:
        """∂p/∂t per parameter: p where lognormal, 1 elsewhere, shape (n_p,)."""
        return np.where(self.log, np.asarray(p, dtype=float), 1.0)

    def space(self, j: int) -> str:
        """The space parameter ``j``'s Gaussian (prior and Laplace) is in: ``p`` or ``ln p``."""
        return "ln p" if self.log[j] else "p"

    # ------------------------------------------------------------ Gaussian in t
    @property
    def center(self) -> np.ndarray:
        """t₀: p₀, or ln p₀ where lognormal, shape (n_p,)."""
        return self.to_t(self.initial)

    @property
    def std(self) -> np.ndarray:
        """Prior σ in t: COV·|p₀|, or √ln(1 + COV²) where lognormal (inf: no prior)."""
        cov = np.where(np.isnan(self.prior_cov), np.inf, self.prior_cov)
        with np.errstate(invalid="ignore"):
            s_log = np.sqrt(np.log1p(np.where(np.isfinite(cov), cov, 0.0) ** 2))
        std = np.where(self.log, s_log, cov * np.abs(self.initial))
        return np.where(np.isfinite(cov), std, np.inf)

    @property
    def precision(self) -> np.ndarray:
        """Diagonal prior precision in t, 1/σ_t² (0 where there is no prior), shape (n_p,)."""
        std = self.std
        with np.errstate(divide="ignore"):
            return np.where(np.isfinite(std), 1.0 / std**2, 0.0)

    @property
    def std_p(self) -> np.ndarray:
        """Prior σ in p (the delta method at p₀ where lognormal: COV·p₀), shape (n_p,)."""
        return np.where(np.isnan(self.prior_cov), np.inf,
                        np.nan_to_num(self.prior_cov, nan=0.0) * np.abs(self.initial))

    @property
    def precision_p(self) -> np.ndarray:
        """Diagonal prior precision in p, 1/σ_p² of :attr:`std_p` (0: no prior), shape (n_p,).

        The normal that a lognormal parameter's prior looks like at its median
        (the delta method); the estimators working in ln p use :attr:`precision`.
        """
        std = self.std_p
        with np.errstate(divide="ignore"):
            return np.where(np.isfinite(std), 1.0 / std**2, 0.0)

    @property
    def log_or_none(self) -> np.ndarray | None:
        """:attr:`log`, or None when no parameter is lognormal (the optimizer's ``log``)."""
        return self.log if self.any_log else None

    def penalty(self, p: np.ndarray) -> float:
        """(t − t₀)ᵀ Q_t⁻¹ (t − t₀): the prior part of J (Eq. 34 in t); inf off the support."""
        d = self.to_t(p) - self.center
        prec = self.precision
        if np.any(np.isnan(d[prec > 0])):
            return np.inf
        d = np.where(prec > 0, d, 0.0)
        return float(d @ (prec * d))

    def density_penalty(self, p: np.ndarray) -> float:
        """−2 log π(p) up to a constant: :meth:`penalty` plus 2 Σ ln p over lognormal ones.

        The density of p itself (for samplers that move in p): the lognormal's
        Jacobian 1/p enters here, not in :meth:`penalty`, which is Gaussian in t.
        """
        p = np.asarray(p, dtype=float)
        base = self.penalty(p)
        if not self.any_log or not np.isfinite(base):
            return base
        return base + 2.0 * float(np.sum(np.log(p[self.log])))

    # ------------------------------------------------------------- results
    def covariance_in_p(self, p: np.ndarray, cov_t: np.ndarray) -> np.ndarray:
        """The delta-method covariance in p, D cov_t D with D = diag(∂p/∂t), shape (n_p, n_p)."""
        d = self.dp_dt(p)
        return cov_t * np.outer(d, d)

    def interval(self, p: np.ndarray, std_t: np.ndarray, z: float = 1.959963984540054
                 ) -> tuple[np.ndarray, np.ndarray]:
        """The central interval t̂ ± z σ_t mapped back to p (exact, asymmetric where lognormal).

        Parameters
        ----------
        p : ndarray, shape (n_p,)
            The estimate.
        std_t : ndarray, shape (n_p,)
            Its posterior σ in t.
        z : float
            Standard normal quantile (1.96: 95 %).

        Returns
        -------
        low, high : ndarray, shape (n_p,)
        """
        t = self.to_t(p)
        return self.to_p(t - z * std_t), self.to_p(t + z * std_t)

    def starts(self, n: int, *, seed: int = 0, coverage: float = 0.95,
               positive: np.ndarray | None = None) -> np.ndarray:
        """A scrambled Sobol design of ``n`` starts over the prior's central ``coverage``.

        Uniform in t over t₀ ± z σ_t (z the ``coverage`` quantile); parameters
        without a prior stay at p₀, and positive ``normal`` ones are clipped to at
        least 5 % of p₀ (the prior's lower tail crosses zero at COV ≥ 0.5).

        Returns
        -------
        ndarray, shape (n, n_p)
            Starts in p.
        """
        from scipy.stats import norm, qmc

        n_p = len(self.names)
        z = float(norm.ppf(0.5 + coverage / 2.0))
        u = qmc.Sobol(d=max(n_p, 1), scramble=True, seed=seed).random(n)[:, :n_p]
        std = self.std
        half = np.where(np.isfinite(std), z * std, 0.0)
        t = self.center + (2.0 * u - 1.0) * half
        p = self.to_p(t)
        if positive is not None:
            floor = 0.05 * np.abs(self.initial)
            p = np.where(positive & ~self.log, np.maximum(p, floor), p)
        return p
