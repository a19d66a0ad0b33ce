"""Smoke test of studies/covariance_models_mcmc.py: the truss, short chains, in this process.

Checked: the four noise models are sampled, the A3 E[MAC] from 5 replicates is
the Eq. A3 value of those replicates (recomputed here), the Laplace values are
the update's, and the table carries the truth and the Monte Carlo errors.
"""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.estimate.update import update
from bayesupdate.measured import simulate
from bayesupdate.measured.covariance import expected_mac
from tests._scripts import load_script


@pytest.fixture(scope="module")
def study():
    return load_script("studies/covariance_models_mcmc.py", "covariance_models_mcmc")


def test_small_truss_run(study, tmp_path):
    doc = study.main(("planar-truss",), min_ess=0, max_rhat=1.5, steps=80, max_steps=80,
                     plot=True, out=tmp_path)
    assert (tmp_path / "covariance_models_mcmc.txt").is_file()
    entry = doc["models"]["planar-truss"]
    assert set(entry["runs"]) == {"A1", "A1+A2", "A1+A3", "modal"}
    assert len(doc["table"]) == 8 and all(r["truth"] in (0.6, 1.4) for r in doc["table"])
    cfg = study.setup("planar-truss")
    tests = simulate(cfg["model"], cfg["dofs"], 5, truth=cfg["truth"],
                     sigma_omega=study.SIGMA_OMEGA, expected_mac=study.EXPECTED_MAC,
                     replicates=5, rng=np.random.default_rng(0))
    a3 = float(np.mean(expected_mac(np.stack([t.shapes for t in tests]))))
    assert entry["a3_expected_mac"] == pytest.approx(a3, rel=1e-12)
    res = update(cfg["model"], tests[0].with_noise(study.SIGMA_OMEGA, a3),
                 method="gauss-newton", weighting="flexibility")
    np.testing.assert_allclose(entry["runs"]["A1+A3"]["laplace_mean"], res.estimate,
                               rtol=1e-10)
    for r in doc["table"]:
        assert r["se_mean"] > 0 and r["se_std"] > 0 and np.isfinite(r["std_vs_modal"])
    assert all(r["std_vs_modal"] == 1.0 for r in doc["table"] if r["noise"] == "modal")
    # the modal row's Laplace values are the default (constrained) estimator's
    con = update(cfg["model"], tests[0].with_noise(study.SIGMA_OMEGA, study.EXPECTED_MAC),
                 method="constrained")
    np.testing.assert_allclose(entry["runs"]["modal"]["laplace_mean"], con.estimate, rtol=1e-10)
    md = (tmp_path / "covariance_models_mcmc.md").read_text()
    assert md.count("| planar-truss") == 0 and md.count("\n| A1 | E") == 2
    # the table rebuilt from the document (runs made apart are combined this way)
    assert study.combine([doc])["table"] == doc["table"]


@pytest.mark.slow  # 40-90 s: two updates run to their iteration limit; the truss run is default
def test_ladder_a1_alone_is_no_noise_model_of_the_data(study):
    """A1 alone on the LADDER: the residual's variance vanishes where W M φ does.

    Those rows get the floor ``q_floor × max(q)``, an arbitrary constant; the
    misfit at the truth is then ~10⁷ per term (about one under a right noise
    model: A1 + A2 gives less than one), the estimator does not converge, and
    where it ends moves with the floor.  The study says so instead of sampling.
    """
    out = study.run_model("ladder", models=("A1",))
    run = out["runs"]["A1"]
    assert run["no_posterior"] and not run["update_converged"]
    assert run["misfit_truth"] / run["n_terms"] > 1e3
    assert run["floor_share_of_misfit"] > 0.5
    est, half = np.array(run["estimate"]), np.array(run["estimate_half_floor"])
    assert np.max(np.abs(est - half) / np.maximum(np.abs(est), 1e-3)) > 0.1
    cfg = study.setup("ladder")
    tests, _ = study.noise_models(cfg, 5, 0)
    a2 = study.ResidualProblem(cfg["model"], tests["A1+A2"], weighting=cfg["weighting"])
    ev = a2.evaluate(cfg["truth"], jacobian=False)
    assert ev.misfit < run["n_terms"]
    doc = {"models": {"ladder": out}, "table": []}
    assert "A1: no posterior, not sampled" in study.format_table(doc)
    assert "no posterior" in study.format_markdown(doc)
