"""Error localization (Sec. II.B): Eq. 7 says −R_i = (ΔK − λ_i ΔM) φ_i.

With every DOF measured the expanded shape is the true one, so the residual is
exactly zero at DOFs that no erroneous element touches; with the standard 7
sensors the parameter ranking still names the parameter in error first.
"""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.discovery.localize import localize, rank_parameters
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.measured import simulate


@pytest.fixture(scope="module")
def truss():
    model = example("planar-truss")
    return model, model.assemble()


def test_residual_vanishes_away_from_the_error_when_all_dofs_are_measured(truss):
    model, pm = truss
    dofs = np.arange(pm.n_dof)
    test = simulate(pm, dofs, 5, truth=np.array([0.6, 1.0]), replicates=1,
                    rng=np.random.default_rng(0))[0]
    ev = ResidualProblem(pm, test).evaluate()
    loc = localize(pm, ev)
    bottom_nodes = {n for e in model.elements.values() if e.group == "bottom" for n in e.nodes}
    away = [k for k, n in enumerate(pm.dofs.nodes()) if n not in bottom_nodes]
    assert away, "the truss should have nodes off the bottom chord"
    assert loc.dof[away].max() < 1e-12
    assert sum(loc.node[n] for n in bottom_nodes) == pytest.approx(1.0, abs=1e-12)
    top = {model.elements[e].group for e, _ in loc.top_elements(3)}
    assert "bottom" in top


@pytest.mark.parametrize("truth, first", [([0.6, 1.0], "E1"), ([1.0, 1.4], "E2")])
def test_parameter_ranking_names_the_parameter_in_error(truss, truth, first):
    _, pm = truss
    dofs = pm.dofs.indices(measured_dofs("planar-truss"))
    test = simulate(pm, dofs, 5, truth=np.array(truth), replicates=1,
                    rng=np.random.default_rng(0))[0]
    for weighting in ("identity", "flexibility"):
        ev = ResidualProblem(pm, test, weighting=weighting).evaluate()
        prec = pm.prior.precision_p
        ranking = rank_parameters(ev, prec, pm.initial, pm.names)
        assert ranking[0][0] == first
        assert ranking[0][1] > 2 * ranking[1][1]


def test_indicators_sum_to_one(truss):
    _, pm = truss
    dofs = pm.dofs.indices(measured_dofs("planar-truss"))
    test = simulate(pm, dofs, 3, truth=np.array([0.8, 1.1]), replicates=1,
                    rng=np.random.default_rng(1))[0]
    loc = localize(pm, ResidualProblem(pm, test).evaluate(jacobian=False))
    assert loc.dof.sum() == pytest.approx(1.0)
    assert sum(loc.node.values()) == pytest.approx(1.0)
