"""The set-up every estimator shares, done once: free parameters, start, prior, loop settings.

:func:`prepare` removes the fixed parameters, checks the start and keeps the
iteration callback; :class:`FitSetup` then gives each estimator the model's one
:class:`~bayesupdate.fem.prior.Prior` (Gaussian in t = p, or ln p where
lognormal) as the settings of the shared loop
(:class:`~bayesupdate.estimate.optimizer.LoopSettings`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..fem.dofs import ModelError
from ..fem.parametric import ParametricModel
from ..fem.prior import Prior
from ..measured.modes import TestModes
from .optimizer import LoopSettings
from .options import MAX_ITER, TOL, UpdateOptions

__all__ = ["FitSetup", "fix_parameters", "prepare", "prepared"]


@dataclass(frozen=True)
class FitSetup:
    """What an estimator starts from.

    Attributes
    ----------
    model : ParametricModel
        The model on its free parameters (fixed ones removed).
    test : TestModes
    start : ndarray, shape (n_p,)
        The first iterate (default p₀).
    callback : callable, optional
        Called with every :class:`~bayesupdate.estimate.results.IterationRecord`.
    """

    model: ParametricModel
    test: TestModes
    start: np.ndarray
    callback: Callable | None = None

    @property
    def prior(self) -> Prior:
        """The model's prior."""
        return self.model.prior

    @property
    def positive(self) -> np.ndarray:
        """Parameters kept positive, shape (n_p,) of bool."""
        return np.array([q.positive for q in self.model.parameters], dtype=bool)

    def settings(self, max_iter: int = MAX_ITER, tol: float = TOL, **loop) -> LoopSettings:
        """The loop's settings: the prior in t, positivity, the callback, and ``loop``.

        Parameters
        ----------
        max_iter : int
        tol : float
        **loop
            Further :class:`~bayesupdate.estimate.optimizer.LoopSettings` fields
            (``sigma_tol``, ``acceleration``, ``damped``).

        Returns
        -------
        LoopSettings
        """
        prior = self.prior
        return LoopSettings(precision=prior.precision, p0=prior.center,
                            positive=self.positive, max_iter=max_iter, tol=tol,
                            log=prior.log_or_none, callback=self.callback, **loop)


def fix_parameters(model: ParametricModel, fixed, start=None) -> ParametricModel:
    """The model with the ``fixed`` parameters frozen (at their initial or given values).

    Parameters
    ----------
    model : ParametricModel
    fixed : sequence of str or dict
        Names (held at their initial values) or ``{name: value}``.
    start : ndarray, optional
        Must be None: a start vector would be ambiguous with parameters removed.
    """
    if start is not None:
        raise ValueError("give start for the free parameters only, without fixed")
    return model.fixed(fixed)


def prepare(model: ParametricModel, test: TestModes, fixed: Sequence[str] | dict | None = None,
            start: np.ndarray | None = None, callback: Callable | None = None) -> FitSetup:
    """The :class:`FitSetup` of an update: fixed parameters removed, the start checked.

    Parameters
    ----------
    model : ParametricModel
    test : TestModes
    fixed : sequence of str or dict, optional
        Parameters held at their initial (or the given) values.
    start : ndarray, shape (n_p,), optional
        Starting point of the free parameters (default p₀; not with ``fixed``).
    callback : callable, optional

    Returns
    -------
    FitSetup

    Raises
    ------
    TypeError
        A model or test of the wrong kind (one line).
    ModelError
        More parameters without a prior than the test has data (one line).
    """
    _check_inputs(model, test)
    if fixed:
        model = fix_parameters(model, fixed, start)
    _check_identifiable(model, test)
    p = model.initial.copy() if start is None else model.check_p(start).copy()
    return FitSetup(model, test, p, callback)


def _check_inputs(model, test) -> None:
    """Refuse, in one line, a model or test of the wrong kind (an un-assembled Model)."""
    if not isinstance(model, ParametricModel):
        hint = (" (a bayesupdate.Model: pass model.assemble())"
                if callable(getattr(model, "assemble", None)) else "")
        raise TypeError(f"update(model, test): model must be a ParametricModel, got "
                        f"{type(model).__name__}{hint}")
    if not isinstance(test, TestModes):
        raise TypeError(f"update(model, test): test must be a TestModes (read_uff_modes, "
                        f"read_test_json), got {type(test).__name__}")


def _check_identifiable(model: ParametricModel, test: TestModes) -> None:
    """Refuse, in one line, more parameters without a prior than the test has data.

    Their posterior is improper (flat in a direction the data cannot see), and the
    Laplace covariance does not exist.
    """
    flat = [n for n, s in zip(model.names, model.prior.std) if not np.isfinite(s)]
    if len(flat) > test.n_data:
        raise ModelError(
            f"{len(flat)} parameters without a prior ({', '.join(flat)}) but only "
            f"{test.n_data} data ({test.n_modes} modes x {test.n_meas} measured DOFs"
            f"{', frequencies only' if test.frequency_only else ''}): the posterior is "
            f"improper; give prior_cov to at least {len(flat) - test.n_data} of them")


def prepared(model: ParametricModel, test: TestModes, options: UpdateOptions | None,
             method: str, keywords: dict[str, Any]) -> tuple[FitSetup, UpdateOptions]:
    """The set-up and options of one named estimator called directly (``update_constrained``).

    Parameters
    ----------
    model, test, options
        As in :func:`~bayesupdate.estimate.update.update`.
    method : str
        The estimator (it replaces ``options.method``).
    keywords : dict
        ``fixed``, ``start``, ``callback``, and fields of :class:`UpdateOptions`.

    Returns
    -------
    setup : FitSetup
    options : UpdateOptions
    """
    args = {k: keywords.pop(k, None) for k in ("fixed", "start", "callback")}
    opts = (options or UpdateOptions()).with_changes({**keywords, "method": method})
    return prepare(model, test, **args), opts
