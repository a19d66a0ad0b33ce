"""Sensor units: rotations expressed as ℓ θ so that mode-shape noise is isotropic.

The A2 model of the Appendix, Q_φm = ((1 − E[MAC]) φ_mᵀφ_m / (N_m − 1)) I, gives
every measured DOF the same noise variance.  That is physical only when all
measured DOFs have one unit.  A test that measures rotations (rad) beside
translations (mm), as the LADDER's 96 sensor DOFs do, gets rotations from pairs
of accelerometers a distance ℓ apart, θ ≈ (u₁ − u₂)/ℓ, so their noise is that
of a translation divided by ℓ.  Writing every rotation as ℓ θ (a length) makes
the isotropic A2 model the right one, and leaves eigenvalues and parameters
unchanged:

    K ↦ S⁻¹ K S⁻¹,   M ↦ S⁻¹ M S⁻¹,   φ ↦ S φ,   S = diag(ℓ at rotations, 1 elsewhere).

Without it, 48 rotational channels of order 1e-3 rad next to translations of
order 1 mm carry relative noise 1000× that of the translations (docs/DESIGN.md §2,
"known pitfall").
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..fem.dofs import DofMap
from ..fem.parametric import ParametricModel
from .modes import TestModes

__all__ = ["rotation_scale", "scale_rotations", "to_sensor_units"]


def rotation_scale(dofs: DofMap, length: float) -> np.ndarray:
    """Per-DOF factor S of the sensor units, shape (n_dof,): ℓ at rotations, 1 elsewhere.

    Parameters
    ----------
    dofs : DofMap
    length : float
        ℓ, in the model's length unit (> 0).
    """
    length = float(length)
    if not np.isfinite(length) or length <= 0:
        raise ValueError(f"the rotation length must be a positive number, got {length!r}")
    return np.array([length if lab.startswith("r") else 1.0 for _, lab in dofs.free])


def scale_rotations(model: ParametricModel, length: float) -> ParametricModel:
    """``model`` with every rotational DOF θ replaced by ℓ θ (every parameter term scaled).

    Parameters
    ----------
    model : ParametricModel
    length : float
        ℓ, in the model's length unit.

    Returns
    -------
    ParametricModel
        Same DOFs, parameters and eigenvalues; eigenvectors S φ.
    """
    inv = sp.diags(1.0 / rotation_scale(model.dofs, length))

    def scaled(terms):
        return {k: sp.csr_matrix(inv @ mat @ inv) for k, mat in terms.items()}

    return ParametricModel(model.dofs, model.parameters, scaled(model.stiffness_terms),
                           scaled(model.mass_terms), model.name, model.geometry,
                           model.element_dofs)


def to_sensor_units(model: ParametricModel, test: TestModes,
                    length: float) -> tuple[ParametricModel, TestModes]:
    """A model and its test data with every rotation θ written as ℓ θ.

    K ↦ S⁻¹ K S⁻¹, M ↦ S⁻¹ M S⁻¹ (every parameter term) and φ_m ↦ S φ_m with
    S = diag(ℓ at rotations, 1 elsewhere): the same eigenvalues and parameters,
    and mode shapes in which the isotropic noise of Eq. A2 is the physical one.

    Parameters
    ----------
    model : ParametricModel
    test : TestModes
        Measured at DOFs of ``model``.
    length : float
        ℓ, in the model's length unit (> 0).

    Returns
    -------
    model : ParametricModel
    test : TestModes
        Shapes ``(n_meas, n_modes)`` times S at the measured DOFs;
        ``meta["rotation_length"]`` records ℓ.
    """
    from dataclasses import replace

    s = rotation_scale(model.dofs, float(length))
    scaled = scale_rotations(model, length)
    new = replace(test, shapes=test.shapes * s[test.dofs][:, None],
                  meta={**test.meta, "rotation_length": float(length)})
    return scaled, new
