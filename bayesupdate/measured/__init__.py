"""Test data: the modes container, covariance models, synthetic data, file formats."""

from .covariance import (
    align_replicates,
    expected_mac,
    frequency_covariance,
    mac_expectation,
    shape_variance,
    sigma_omega_from_estimators,
)
from .modes import TestDataError, TestModes
from .synthetic import SimulateOptions, appendix_noise, draw_noisy_modes, simulate

__all__ = [
    "SimulateOptions",
    "TestDataError",
    "TestModes",
    "align_replicates",
    "appendix_noise",
    "draw_noisy_modes",
    "expected_mac",
    "frequency_covariance",
    "mac_expectation",
    "shape_variance",
    "sigma_omega_from_estimators",
    "simulate",
]
