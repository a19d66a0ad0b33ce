"""Updating on a reduced model (Sec. IV.B).

Guyan reduction is exact for a model with no mass on the omitted DOFs, so an
update on it recovers the truth; Craig–Bampton with every fixed-interface mode
is exact for any model.  Otherwise the reduction error biases the estimate,
and adding fixed-interface modes reduces that bias (the paper's motivation).
"""

from __future__ import annotations

import numpy as np

from bayesupdate.estimate.update import update
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.kernel.reduced import reduce_for_update
from bayesupdate.measured import simulate


def _case():
    pm = example("planar-truss").assemble()
    dofs = pm.dofs.indices(measured_dofs("planar-truss"))
    test = simulate(pm, dofs, 3, truth=np.array([0.7, 1.3]), replicates=1,
                    rng=np.random.default_rng(0))[0]
    return pm, test


def test_craig_bampton_bias_shrinks_with_more_modes():
    pm, test = _case()
    errors = []
    for n_modes in (2, 8, 20):
        red, rtest = reduce_for_update(pm, test, method="craig-bampton", n_modes=n_modes)
        assert red.n_dof == test.n_meas + n_modes
        res = update(red, rtest, method="gauss-newton", weighting="identity")
        assert res.converged, res.reason
        errors.append(np.max(np.abs(res.estimate - [0.7, 1.3])))
    assert errors[2] < errors[1] < errors[0]


def test_craig_bampton_with_all_modes_is_exact():
    pm, test = _case()
    n_all = pm.n_dof - test.n_meas
    red, rtest = reduce_for_update(pm, test, method="craig-bampton", n_modes=n_all, at=None)
    res = update(red, rtest, method="gauss-newton", weighting="identity")
    # T is held at the initial parameters, so exactness needs a basis that spans everything
    np.testing.assert_allclose(res.estimate, [0.7, 1.3], rtol=1e-6)


def test_guyan_keeps_test_dofs_as_measured_coordinates():
    pm, test = _case()
    red, rtest = reduce_for_update(pm, test, method="guyan")
    assert red.n_dof == test.n_meas
    assert sorted(rtest.dofs.tolist()) == list(range(test.n_meas))
    assert [red.dofs.pair(int(k)) for k in rtest.dofs] == [pm.dofs.pair(int(k))
                                                          for k in test.dofs]
