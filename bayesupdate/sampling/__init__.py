"""Sampling the posterior.

Log densities, the emcee driver and the Laplace-versus-MCMC comparison.  The
sampler's settings, :class:`SampleOptions`, are importable from here (the driver,
:func:`bayesupdate.sampling.sample.sample`, loads emcee and is imported from its module).
"""

from .options import SampleOptions

__all__ = ["SampleOptions"]
