"""Frequencies alone, two exact solutions: both found, both sampled, in their right masses.

A 2-storey shear building (the ``shear-building`` example, built for the correlation
tests, not for this), storey stiffnesses k1, k2 with lognormal priors (median 1.3,
COV 100 %), its two natural frequencies at k = (1, 1), measured at one DOF with
sigma_omega = 1 % of omega_1 and no shape noise model: frequency-only data.  The
frequencies fix trace and determinant of M^-1 K, k1 + 2 k2 = 3 and k1 k2 = 1 (in units
of the nominal storey stiffness), so (1, 1) and (2, 0.5) fit them exactly (issue 28).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bayesupdate.cli import main
from bayesupdate.estimate.update import update
from bayesupdate.fem.examples import example
from bayesupdate.fem.parametric import Parameter
from bayesupdate.io.matrixcase import write_matrix_case
from bayesupdate.measured import TestModes
from bayesupdate.modal import solve_modes
from bayesupdate.sampling.likelihood import LogPosterior
from bayesupdate.sampling.moves import basin_of

SOLUTIONS = np.array([[1.0, 1.0], [2.0, 0.5]])


def _case():
    pm = example("shear-building", n_stories=2).assemble()
    pm = pm.with_parameters([Parameter(n, 1.3, 1.0, prior="lognormal") for n in pm.names])
    sol = solve_modes(pm.stiffness(SOLUTIONS[0]), pm.mass(SOLUTIONS[0]), 2)
    test = TestModes(sol.frequencies_hz, sol.shapes[[1], :], np.array([1]),
                     sigma_omega=0.01 * 2 * np.pi * sol.frequencies_hz[0])
    return pm, test


def test_the_two_exact_solutions_are_both_reported_as_basins():
    pm, test = _case()
    # the closed form: both solutions give the same two eigenvalues
    for k in SOLUTIONS:
        lam = solve_modes(pm.stiffness(k), pm.mass(k), 2).eigenvalues
        np.testing.assert_allclose(lam, test.eigenvalues, rtol=1e-12)
    res = update(pm, test)
    assert test.frequency_only and res.converged
    found = np.array([[b["parameters"]["k1"], b["parameters"]["k2"]] for b in res.basins])
    assert len(found) == 2
    for k in SOLUTIONS:   # each solution is one basin, within its posterior sigma
        near = [np.all(np.abs(f - k) < 3 * np.sqrt(np.diag(b["covariance"])))
                for f, b in zip(found, res.basins)]
        assert sum(near) == 1, (k, found)
    assert sum(b["weight"] for b in res.basins) == pytest.approx(1.0)


def _grid_masses(pm, test, means, covs):
    # the reference: the sampled density on two fine grids, +-7 Laplace sigma about each
    # basin (the density elsewhere is below exp(-24) of its peaks: no third solution of
    # k1 + 2 k2 = 3, k1 k2 = 1), each cell assigned to its nearest basin as in the sampler's
    # summary
    logpost = LogPosterior.build(pm, test, "modal")
    pts, logs, areas = [], [], []
    for m, c in zip(means, covs):
        sd = np.sqrt(np.diag(c))
        g1 = np.linspace(m[0] - 7 * sd[0], m[0] + 7 * sd[0], 61)
        g2 = np.linspace(m[1] - 7 * sd[1], m[1] + 7 * sd[1], 61)
        P = np.array([[a, b] for a in g1 for b in g2])
        pts.append(P)
        logs.append(np.array([logpost(p) for p in P]))
        areas.append(np.full(len(P), (g1[1] - g1[0]) * (g2[1] - g2[0])))
    P, L, A = np.vstack(pts), np.concatenate(logs), np.concatenate(areas)
    w = np.exp(L - L.max()) * A
    which = basin_of(P, means, covs)
    return np.array([w[which == b].sum() for b in range(len(means))]) / w.sum()


def _sampled_and_grid_masses(tmp_path, min_ess):
    pm, test = _case()
    write_matrix_case(tmp_path / "mx", pm, test)
    (tmp_path / "case.toml").write_text(
        f'matrices = "mx"\nsigma_omega = {float(test.sigma_omega)!r}\n'
        + "".join(f'[[parameter]]\nname = "{n}"\ninitial = 1.3\nprior_cov = 1.0\n'
                  f'prior = "lognormal"\n' for n in pm.names))
    out = tmp_path / "s"
    assert main(["sample", str(tmp_path / "case.toml"), "--out", str(out), "--max-steps",
                 "8000", "--min-ess", str(min_ess), "--seed", "2", "--quiet"]) == 0
    comp = json.loads((out / "comparison.json").read_text())
    rows = comp["basins"]["rows"]
    assert len(rows) == 2 and comp["basins"]["note"] == ""
    means = [np.array(r["mean"]) for r in rows]
    res = update(pm, test)
    covs = [np.array(b["covariance"]) for b in res.basins]
    ref = _grid_masses(pm, test, means, covs)
    assert min(ref) > 0.1      # both basins carry real mass (0.57 / 0.43): the test can fail
    return np.array([r["mcmc_mass"] for r in rows]), ref


@pytest.mark.slow
def test_the_sampler_weights_both_basins_as_the_grid_does(tmp_path):
    # within 0.1 of the grid (issue 28); at ESS >= 600 a mass's sampling error is
    # sqrt(w (1 - w) / 600) < 0.021, so 0.1 is about 5 of them
    mcmc, ref = _sampled_and_grid_masses(tmp_path, 600)
    assert np.all(np.abs(mcmc - ref) < 0.1), (mcmc, ref)


def test_the_sampler_finds_and_weights_both_basins_reduced(tmp_path):
    # the default run's shorter chain: ESS >= 150, sampling error < 0.041, bound 5 of them
    mcmc, ref = _sampled_and_grid_masses(tmp_path, 150)
    assert np.all(np.abs(mcmc - ref) < 0.2), (mcmc, ref)
