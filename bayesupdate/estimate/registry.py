"""The estimators :func:`~bayesupdate.estimate.update.update` runs, by name.

Each entry names an estimator, says in one line what it does, which of the
:class:`~bayesupdate.estimate.options.UpdateOptions` fields it reads besides the
common ones (``max_iter``, ``tol``, ``keep_evaluation``, ``correlate``,
``fit_test``), whether it fits the modal data (the global search and the χ² test of
the latent misfit apply) and where its fit is.  A fit is a function
``fit(setup, options, problem)`` of a :class:`~bayesupdate.estimate.setup.FitSetup`
(the set-up done once), the options, and a prepared residual kernel or None; it
returns an :class:`~bayesupdate.estimate.results.UpdateResult`.  ``update``'s
``method`` values, the CLI's ``--method`` choices and their help are read from
:data:`ESTIMATORS`; a new estimator is one :func:`register` call.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module

__all__ = ["DEFAULT", "ESTIMATORS", "Estimator", "estimator", "help_text", "names", "register"]


@dataclass(frozen=True)
class Estimator:
    """One estimator of :func:`~bayesupdate.estimate.update.update`.

    Attributes
    ----------
    name : str
        The ``method`` value.
    summary : str
        One line for help texts.
    modal : bool
        Whether it fits the modal data (eigenvalues and shapes), not the dynamic residual.
    fields : tuple of str
        The :class:`~bayesupdate.estimate.options.UpdateOptions` fields it reads
        beyond the common ones.
    target : str
        ``"module:function"`` of its fit, imported when first run.
    """

    name: str
    summary: str
    modal: bool
    fields: tuple[str, ...]
    target: str

    def fit(self, setup, options, problem=None):
        """Run the estimator: ``fit(setup, options, problem)`` (module docstring)."""
        module, _, function = self.target.partition(":")
        return getattr(import_module(module), function)(setup, options, problem)


#: name → :class:`Estimator`, in the order help texts list them.
ESTIMATORS: dict[str, Estimator] = {}
#: The estimator :func:`~bayesupdate.estimate.update.update` runs unless told otherwise.
DEFAULT = "constrained"


def register(entry: Estimator) -> Estimator:
    """Add an estimator (its name must be new).

    Parameters
    ----------
    entry : Estimator

    Returns
    -------
    Estimator
    """
    if entry.name in ESTIMATORS:
        raise ValueError(f"estimator {entry.name!r} is registered already")
    ESTIMATORS[entry.name] = entry
    return entry


def names() -> tuple[str, ...]:
    """The registered names, the default first."""
    return tuple(ESTIMATORS)


def estimator(name: str) -> Estimator:
    """The entry of ``name`` (a ValueError naming the choices otherwise)."""
    try:
        return ESTIMATORS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; use one of {', '.join(ESTIMATORS)}"
                         ) from None


def help_text() -> str:
    """``name: summary`` of every estimator, the default marked, for ``--method`` help."""
    return "; ".join(f"{e.name}{' (default)' if e.name == DEFAULT else ''}: {e.summary}"
                     for e in ESTIMATORS.values())


_RESIDUAL = ("beta", "weighting", "backend", "q_freeze", "hybrid")
register(Estimator(
    "constrained", "latent test modes with the dynamic residual held as a constraint; "
    "consistent with few sensors (docs/DESIGN.md §4c)", True, ("sigma_tol", "close_modes",
                                                               "search"),
    "bayesupdate.estimate.constrained:fit_constrained"))
register(Estimator(
    "basic", "the paper's staggered SB-EBE update (Table 1, beta = 0)", False, _RESIDUAL,
    "bayesupdate.estimate.update:fit_residual"))
register(Estimator(
    "consistent", "the paper's consistent linearization (Eqs. 28, 35; beta)", False, _RESIDUAL,
    "bayesupdate.estimate.update:fit_residual"))
register(Estimator(
    "gauss-newton", "variable projection of the dynamic residual, damped Gauss-Newton",
    False, _RESIDUAL, "bayesupdate.estimate.update:fit_residual"))
register(Estimator(
    "eigensensitivity", "the classical peer: paired eigenvalues and scaled shapes from "
    "eigen-solutions (Fox-Kapoor, Nelson)", True, ("n_extra_modes", "close_modes", "search"),
    "bayesupdate.estimate.eigensens:fit_eigensensitivity"))
