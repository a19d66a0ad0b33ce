"""`sample` compares its MCMC with the Laplace approximation of the density it samples.

Issue 28: with the default (modal) density, comparison.json's Laplace was another
density's (the Gauss-Newton residual estimate with Eq. 36), and on a linear
three-spring case the MCMC/Laplace std ratio was 24-32.
"""

from __future__ import annotations

import json

import numpy as np
import scipy.sparse as sp

from bayesupdate.cli import main
from bayesupdate.fem.parametric import Parameter, ParametricModel
from bayesupdate.io.matrixcase import write_matrix_case
from bayesupdate.measured import TestModes
from bayesupdate.measured.covariance import frequency_covariance

K = np.array([4.0e4, 9.0e4, 1.6e5])
RATIOS = np.array([1.05, 0.97, 1.02])
COV = 0.05


def _linear_case(path, expected_mac):
    # K = diag(p_j k_j), M = I: eigenvalues p_j k_j, shapes the unit vectors for every p,
    # so the shape term vanishes and, with A1 variances fixed by the data, the posterior is
    # exactly Gaussian: precision 1/(COV p0)^2 + k^2/s2, mean from the normal equations
    params = [Parameter(n, 1.0, COV) for n in ("a", "b", "c")]
    dK = {n: sp.diags(np.where(np.arange(3) == j, K, 0.0)) for j, n in enumerate("abc")}
    model = ParametricModel.from_matrices(sp.diags(K), sp.identity(3), params, dK=dK)
    lam_e = RATIOS * K
    test = TestModes(np.sqrt(lam_e) / (2 * np.pi), np.eye(3), np.arange(3), sigma_omega=2.0,
                     expected_mac=expected_mac)
    write_matrix_case(path, model, test)
    s2 = frequency_covariance(test.omega, 2.0)
    prec = 1 / COV**2 + K**2 / s2
    return (1 / COV**2 + K * lam_e / s2) / prec, 1 / np.sqrt(prec)


def test_the_default_density_is_compared_with_its_own_laplace(tmp_path):
    mean, sd = _linear_case(tmp_path / "case", expected_mac=0.99)
    out = tmp_path / "s"
    rc = main(["sample", str(tmp_path / "case"), "--out", str(out), "--max-steps", "6000",
               "--min-ess", "400", "--max-rhat", "1.02", "--seed", "4", "--quiet"])
    assert rc == 0
    comp = json.loads((out / "comparison.json").read_text())
    dens = comp["densities"]
    assert dens["mcmc"] == "modal" and dens["laplace"] == "modal" and dens["like_with_like"]
    assert dens["estimator_laplace"]["estimator"]          # the estimator's, named beside
    for row, m, s in zip(comp["parameters"], mean, sd):
        # the reported Laplace is the exact Gaussian posterior (to the finite-difference
        # Hessian's accuracy) ...
        assert abs(row["laplace_mean"] - m) < 1e-3 * s, row
        assert abs(row["laplace_std"] / s - 1) < 1e-2, row
        # ... and the chain agrees with it: at ESS >= 400 the std ratio's sampling error is
        # 1/sqrt(2 ESS) = 0.035 and the mean's 0.05 sd, well inside 0.85-1.15 and 1 sd
        assert 0.85 < row["std_ratio"] < 1.15 and abs(row["mean_shift"]) < 1.0, row
