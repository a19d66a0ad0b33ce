"""The element-writer registry: an element class from outside the package is written to a BDF."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from bayesupdate.errors import InputError
from bayesupdate.fem import Bar, Model
from bayesupdate.fem.elements.base import Element, Term
from bayesupdate.io.nastran import read_bdf_deck, write_model_bdf
from bayesupdate.io.nastran.writers import element_writer, register_element_writer


@dataclass
class GroundSpring(Element):
    """A toy element: the same rate k from ux, uy and uz of one node to ground."""

    kind: ClassVar[str] = "toy ground spring"
    required: ClassVar[tuple[str, ...]] = ("k",)
    dofs: tuple[str, ...] = ("ux", "uy", "uz")

    def terms(self, coords):
        return [Term(("k",), self.props["k"] * np.eye(3))], []


class Unwritten(GroundSpring):
    """A subclass without a writer of its own: it is written by its base class's."""


def write_ground_spring(deck, eid, el):
    """CBUSH to ground with K1 = K2 = K3 = k (a PBUSH shared by equal rates)."""
    k = el.props["k"]
    pid = deck.property(("PBUSH", "toy", k), lambda pid: deck.bdf.add_pbush(
        pid, [k, k, k, 0.0, 0.0, 0.0], [], []))
    deck.bdf.add_cbush(eid, pid, [el.nodes[0], None], None, None, cid=0)


def _model(cls):
    model = Model(name="toy")
    model.add_node(1, 0.0, 0.0, 0.0)
    model.add_node(2, 1.0, 0.0, 0.0)
    model.add(Bar(1, (1, 2), {"E": 7.0e4, "A": 3.0, "rho": 2.7e-9}))
    model.add(cls(2, (2,), {"k": 40.0}))
    model.add(cls(3, (1,), {"k": 40.0}))
    return model


def test_a_registered_element_class_is_written_and_read_back(tmp_path):
    with pytest.raises(InputError, match="toy ground spring element 2 has no NASTRAN card"):
        write_model_bdf(_model(GroundSpring), tmp_path / "before.bdf")
    register_element_writer(GroundSpring, write_ground_spring)
    assert element_writer(Unwritten(9, (1,), {"k": 1.0})) is write_ground_spring  # by the MRO
    model = _model(Unwritten)
    d = read_bdf_deck(write_model_bdf(model, tmp_path / "toy.bdf"))
    a, b = d.model.assemble(), model.assemble()
    assert a.dofs.free == b.dofs.free
    np.testing.assert_allclose(a.stiffness(dense=True), b.stiffness(dense=True), rtol=1e-12)
    assert sum("PBUSH" in line for line in (tmp_path / "toy.bdf").read_text().splitlines()) == 1
