"""Sensor units (rotations as ℓ θ): same eigenvalues, scaled shapes, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.fem.examples import example
from bayesupdate.measured.units import rotation_scale, scale_rotations
from bayesupdate.modal import solve_modes


def test_scaled_model_has_the_same_eigenvalues_and_scaled_shapes():
    """K ↦ S⁻¹KS⁻¹, M ↦ S⁻¹MS⁻¹ is a congruence: λ unchanged, φ ↦ S φ (units docstring)."""
    pm = example("ladder-frame").assemble()
    ell = 50.0
    scaled = scale_rotations(pm, ell)
    s = rotation_scale(pm.dofs, ell)
    assert set(np.unique(s)) == {1.0, ell}
    p = pm.initial * 1.1
    a = solve_modes(pm.stiffness(p), pm.mass(p), 10)
    b = solve_modes(scaled.stiffness(p), scaled.mass(p), 10)
    np.testing.assert_allclose(b.eigenvalues, a.eigenvalues, rtol=1e-9)
    j = a.n_rigid + 2  # a flexible mode, well separated
    ua, ub = s * a.shapes[:, j], b.shapes[:, j]
    cos = abs(ua @ ub) / (np.linalg.norm(ua) * np.linalg.norm(ub))
    assert cos > 1 - 1e-9
    # every parameter term is scaled: the derivatives obey the same congruence
    d0 = pm.stiffness_derivatives(p, dense=True)[3]
    d1 = scaled.stiffness_derivatives(p, dense=True)[3]
    np.testing.assert_allclose(d1, d0 / np.outer(s, s), rtol=1e-12, atol=1e-12 * abs(d0).max())


def test_rotation_length_must_be_positive():
    pm = example("planar-truss").assemble()
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="rotation length must be a positive number"):
            rotation_scale(pm.dofs, bad)


def test_to_sensor_units_scales_the_model_and_the_measured_shapes_alike():
    """The test shapes at rotations × ℓ, translations unchanged; eigenvalues kept (A2 units)."""
    from bayesupdate.fem.examples import measured_dofs
    from bayesupdate.measured import simulate
    from bayesupdate.measured.units import to_sensor_units

    pm = example("ladder-frame").assemble()
    dofs = pm.dofs.indices(measured_dofs("ladder-frame"))
    test = simulate(pm, dofs, 4, replicates=1, rng=np.random.default_rng(3))[0]
    model, scaled = to_sensor_units(pm, test, 50.0)
    rot = np.array([pm.dofs.free[k][1].startswith("r") for k in test.dofs])
    assert rot.any() and (~rot).any()
    np.testing.assert_array_equal(scaled.shapes[rot], 50.0 * test.shapes[rot])
    np.testing.assert_array_equal(scaled.shapes[~rot], test.shapes[~rot])
    np.testing.assert_array_equal(scaled.frequencies_hz, test.frequencies_hz)
    assert scaled.meta["rotation_length"] == 50.0
    # the model's modes at the sensors, in the same units, match the scaled test shapes
    sol = solve_modes(model.stiffness(), model.mass(), 4)
    a, t = sol.shapes[test.dofs], scaled.shapes
    macs = (np.sum(a * t, axis=0) ** 2) / (np.sum(a * a, axis=0) * np.sum(t * t, axis=0))
    np.testing.assert_allclose(macs, 1.0, atol=1e-9)
    np.testing.assert_allclose(sol.eigenvalues, test.eigenvalues, rtol=1e-9)
