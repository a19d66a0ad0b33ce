"""Finite element layer: DOF map, elements, sparse assembly, parameters."""

from .dofs import DOF_LABELS, DofMap, ModelError
from .elements import (
    Bar,
    Beam2D,
    Beam3D,
    Element,
    LumpedMass,
    ScalarMass,
    ScalarSpring,
    Spring6,
    Term,
)
from .model import LinearConstraint, Model, ParameterSpec, RigidLink
from .parametric import Parameter, ParametricModel

__all__ = [
    "DOF_LABELS", "DofMap", "ModelError", "Bar", "Beam2D", "Beam3D", "Element", "LumpedMass",
    "ScalarMass", "ScalarSpring", "Spring6", "Term", "Model", "LinearConstraint",
    "ParameterSpec", "RigidLink", "Parameter", "ParametricModel",
]
