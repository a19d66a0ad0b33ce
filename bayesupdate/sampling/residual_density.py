"""The residual densities ``residual`` and ``residual-marginal`` (formulas: :mod:`.likelihood`).

Registered in :mod:`bayesupdate.sampling.likelihood`.
"""

from __future__ import annotations

import numpy as np

from ..kernel.residual import ResidualProblem
from .densities import Density

__all__ = ["ResidualDensity", "MarginalResidualDensity"]

_Q_CHOICES = ("eq34", "map")


class ResidualDensity(Density):
    """The Gaussian density of the whitened dynamic residuals, φ_o profiled (Eq. 34).

    Parameters
    ----------
    problem : ResidualProblem
    q : {"eq34", "map"}
        Residual variances Q_i recomputed at every p (Eq. 34) or held at ``q_at``.
    logdet_q : bool, optional
        Include Σ log q_i(p).  Default: True with ``q="eq34"``; with ``q="map"``
        the term is constant and must stay off.
    q_at : ndarray, shape (n_p,), optional
        Where Q_i is frozen for ``q="map"`` (normally the estimate p̂).
    """

    #: Σ log det(Ẑ_oᵀẐ_o) is added (φ_o integrated out).
    marginal = False

    def __init__(self, problem: ResidualProblem, *, q: str = "eq34",
                 logdet_q: bool | None = None, q_at: np.ndarray | None = None):
        if q not in _Q_CHOICES:
            raise ValueError(f"unknown q {q!r}; use 'eq34' (recomputed) or 'map' (held at q_at)")
        if logdet_q is None:
            logdet_q = q == "eq34"
        if q == "map" and logdet_q:
            raise ValueError("with q='map' the log-det of Q_i is a constant and is omitted; "
                             "leave logdet_q unset or False")
        self.problem = problem
        self.q = q
        self.logdet_q = bool(logdet_q)
        self.q_at: np.ndarray | None = None
        self.q_fixed: list[np.ndarray] | None = None
        if q == "map":
            if q_at is None:
                raise ValueError("q='map' needs q_at, the parameters (the MAP) where Q_i is held")
            self.q_at = problem.model.check_p(q_at).copy()
            ev = problem.evaluate(self.q_at, jacobian=False)
            self.q_fixed = [m.q.copy() for m in ev.modes]

    @property
    def laplace_exact(self) -> bool:
        """Q_i held at the estimate, φ_o profiled: the density of Eq. 36."""
        return self.q == "map" and not self.marginal

    def terms(self, p: np.ndarray) -> dict[str, float]:
        """``misfit`` (Σ R̂ᵀR̂), ``logdet_q`` (Σ log q_i) and ``logdet_n`` (Σ log det Ẑ_oᵀẐ_o)."""
        ev = self.problem.evaluate(p, jacobian=False, q_fixed=self.q_fixed,
                                   logdet=self.marginal)
        out = {"misfit": ev.misfit}
        out["logdet_q"] = (float(np.sum(np.log(np.concatenate([m.q for m in ev.modes]))))
                           if self.logdet_q else 0.0)
        out["logdet_n"] = (float(sum(m.logdet_N for m in ev.modes))
                           if self.marginal else 0.0)
        return out

    def describe(self) -> dict[str, str]:
        """``q``, ``logdet_q`` and, when held, ``q_at``."""
        out = {"q": self.q, "logdet_q": str(self.logdet_q)}
        if self.q_at is not None:
            out["q_at"] = " ".join(f"{v:.17g}" for v in self.q_at)
        return out

    @classmethod
    def sample_options(cls, q: str | None, logdet_q: bool) -> dict:
        """``q`` (default ``"map"``) and ``logdet_q`` (only with ``eq34``)."""
        q = q or "map"
        if logdet_q and q != "eq34":
            raise ValueError("--logdet-q needs --q eq34: with Q_i held at the estimate "
                             "(--q map) its log-determinant is a constant")
        return {"q": q, "logdet_q": bool(logdet_q)}


class MarginalResidualDensity(ResidualDensity):
    """The residual density with φ_o integrated out under a flat prior."""

    marginal = True
