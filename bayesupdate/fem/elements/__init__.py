"""Element library: each element a small documented unit with its reference."""

from .bar import Bar
from .base import Element, Term
from .beam2d import Beam2D
from .beam3d import Beam3D
from .mass import LumpedMass, ScalarMass
from .spring import ScalarSpring, Spring6

__all__ = ["Bar", "Beam2D", "Beam3D", "Element", "LumpedMass", "ScalarMass", "ScalarSpring",
           "Spring6", "Term"]
