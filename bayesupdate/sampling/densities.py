"""The registry of log-posterior densities (:class:`~bayesupdate.sampling.likelihood.LogPosterior`).

A density is a class built as ``cls(problem, **options)`` from a
:class:`~bayesupdate.kernel.residual.ResidualProblem` that has one hook,
``terms(p) -> dict[str, float]``: the data terms of −2 log π at p (the
posterior adds the prior's and sums them, ``log π = −½ Σ terms``).  The other
members have defaults in :class:`Density`.  A new density is one new file with
its class and one line::

    register_density("my-density", MyDensity)

after which ``LogPosterior(problem, "my-density", **options)`` and ``bayesupdate
sample --likelihood my-density`` (when the module is imported) use it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["Density", "register_density", "density_class", "density_names"]


class Density:
    """Defaults of a registered density; a subclass overrides :meth:`terms`.

    Attributes
    ----------
    laplace_exact : bool
        True when the update's Laplace approximation (Eq. 36) is of this density
        itself, so that the sampler needs no mode and Hessian of its own.
    """

    laplace_exact = False

    def terms(self, p: np.ndarray) -> dict[str, float]:
        """The data terms of −2 log π at p (p checked, inside the support)."""
        raise NotImplementedError

    def describe(self) -> dict[str, str]:
        """The density's options as strings (stored with the samples)."""
        return {}

    @classmethod
    def sample_options(cls, q: str | None, logdet_q: bool) -> dict:
        """The options of ``sample --q Q --logdet-q`` for this density.

        Returns the keyword options of the constructor; raises ValueError when
        the flags do not apply.  Default: the flags do not apply.
        """
        if q is not None or logdet_q:
            raise ValueError("--q and --logdet-q apply to the residual likelihoods, "
                             f"not to --likelihood {cls.name}")
        return {}

    @classmethod
    def start_method(cls, test) -> str | None:
        """The estimator whose Laplace approximation starts the walkers (None: the case's)."""
        return None

    name = ""


_REGISTRY: dict[str, type] = {}


def register_density(name: str, cls: type | None = None) -> Callable | type:
    """Register density class ``cls`` under ``name`` (also usable as a decorator).

    ``cls.name`` is set to ``name``.  A name registered twice is an error.
    """
    def add(c: type) -> type:
        if name in _REGISTRY and _REGISTRY[name] is not c:
            raise ValueError(f"a density named {name!r} is already registered")
        c.name = name
        _REGISTRY[name] = c
        return c

    return add if cls is None else add(cls)


def density_class(name: str) -> type:
    """The class registered as ``name``; ValueError naming the registered ones otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown log-posterior {name!r}; use one of "
                         f"{', '.join(_REGISTRY)}") from None


def density_names() -> tuple[str, ...]:
    """The registered density names, in registration order."""
    return tuple(_REGISTRY)
