"""Sampling the posterior.

Log densities, the emcee driver and the Laplace-versus-MCMC comparison.
"""
