"""An effect kind registered from outside the package is discovered and hidden like a built-in."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from bayesupdate.discovery.effects import (
    EFFECTS,
    Candidate,
    EffectError,
    EffectKind,
    Locations,
    generate_candidates,
    register_effect,
)
from bayesupdate.discovery.hide import field_id, field_number, hide_syntax, parse_hide
from bayesupdate.errors import InputError
from bayesupdate.fem.parametric import ParametricModel


class GroundSpring(EffectKind):
    """A toy kind: a spring of rate K from one DOF of a matrix model to ground."""

    name = "toy_ground"
    hide_syntax = "toy_ground:DOF:K"

    def _matrix(self, model, dof, k):
        if not 0 <= dof < model.n_dof:
            raise EffectError(f"no DOF {dof}")
        return sp.csr_matrix(([k], ([dof], [dof])), shape=(model.n_dof, model.n_dof))

    def candidates(self, model, locations):
        return [Candidate(kind=self.name, name=f"toy_ground:{n}", description=f"ground at {n}",
                          dK=self._matrix(model, n, 1.0), dM=None, initial=0.0, prior_std=1.0,
                          zero=0.0, node=int(n), nodes=(int(n),), dofs=model.dofs)
                for n in locations.nodes]

    def hide(self, model, fields):
        dof, k = field_id(fields[0], "DOF"), field_number(fields[1], "K")
        return self._matrix(model, dof, k), None, f"a toy ground spring of {k:g} at DOF {dof}"


@pytest.fixture
def toy_kind():
    kind = register_effect(GroundSpring())
    yield kind
    del EFFECTS[kind.name]


def test_a_registered_kind_is_hidden_and_discovered(toy_kind):
    pm = ParametricModel.from_matrices(np.diag([2.0, 2.0]), np.eye(2))
    dk, dm, text = parse_hide("toy_ground:1:3.5", pm)
    assert dm is None and text == "a toy ground spring of 3.5 at DOF 1"
    np.testing.assert_array_equal(dk.toarray(), [[0.0, 0.0], [0.0, 3.5]])
    assert "toy_ground:DOF:K" in hide_syntax()
    with pytest.raises(InputError, match=r"--hide 'toy_ground:7:1': no DOF 7"):
        parse_hide("toy_ground:7:1", pm)
    with pytest.raises(InputError, match="expected 3 fields"):
        parse_hide("toy_ground:1", pm)
    cands = generate_candidates(pm, Locations(nodes=(0,)), kinds=["toy_ground"])
    assert [c.name for c in cands] == ["toy_ground:0"]


def test_a_kind_without_hide_syntax_cannot_be_hidden():
    pm = ParametricModel.from_matrices(np.diag([2.0, 2.0]), np.eye(2))
    kind = register_effect(type("Silent", (EffectKind,), {"name": "toy_silent"})())
    try:
        with pytest.raises(InputError, match="unknown kind 'toy_silent'"):
            parse_hide("toy_silent:0:1", pm)
        assert "toy_silent" not in hide_syntax()
    finally:
        del EFFECTS[kind.name]
