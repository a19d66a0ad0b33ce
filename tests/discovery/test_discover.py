"""The missing-effect workflow on the ladder frame, reduced: one trial per hidden kind.

Data: the ladder's 96 sensor DOFs, the 14 lowest flexible modes above half
the nominal first frequency, Appendix noise (σ_ω² = 0.1140 (rad/s)²,
E[MAC] = 0.999; Alvin 1997), I1, I2, J updated, the joint rates held.  Each
hidden effect is one the workflow must name (kind and location) and whose
addition must cut the largest frequency error at least 5x; with nothing
hidden it must report nothing missing.  Fixed seeds: each check is one honest
draw (the rates over 50 trials are measured in studies/hidden_effect.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

import numpy as np
import pytest
from scipy import stats

from bayesupdate.cli.discover import add_subcommands
from bayesupdate.discovery.discover import (
    APPENDIX_EXPECTED_MAC,
    APPENDIX_SIGMA_OMEGA,
    DiscoverOptions,
    discover,
    format_report,
    modal_objective,
    modal_state,
    parse_hide,
)
from bayesupdate.discovery.evidence import ModalData, ModalProblem
from bayesupdate.errors import InputError
from bayesupdate.estimate.eigensens import update_eigensensitivity
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.io.jsonio import write_test_json
from bayesupdate.measured import simulate
from bayesupdate.modal.eigen import solve_modes

N_MODES = 14
FAST = {"n_refine": 2, "max_iter": 10}


@pytest.fixture(scope="module")
def ladder():
    full = example("ladder-frame").assemble()
    model = full.fixed({n: 1.0 for n in full.names if n not in ("I1", "I2", "J")})
    dofs = model.dofs.indices(measured_dofs("ladder-frame"))
    band = 0.5 * solve_modes(model.stiffness(), model.mass(), 1).frequencies_hz[0]
    return model, dofs, band


def _test_data(ladder, rng, hide=None):
    model, dofs, band = ladder
    dk, dm = (None, None) if hide is None else parse_hide(hide, model)[:2]
    sim = simulate(model, dofs, N_MODES + 6, sigma_omega=APPENDIX_SIGMA_OMEGA,
                   expected_mac=APPENDIX_EXPECTED_MAC, rng=rng, extra_stiffness=dk,
                   extra_mass=dm)[0]
    f = sim.meta["frequencies_hz_true"]
    return sim.select([i for i in range(f.size) if f[i] >= band][:N_MODES])


def test_appendix_noise():
    assert APPENDIX_SIGMA_OMEGA**2 == pytest.approx(0.1140)
    assert APPENDIX_EXPECTED_MAC == 0.999


def test_modal_objective_is_the_eigensensitivity_objective(ladder, rng):
    model = ladder[0]
    test = _test_data(ladder, rng, "added_mass:1006:2e-4")
    p = np.array([0.99, 1.01, 1.02])
    res = update_eigensensitivity(model, test, start=p, max_iter=0, keep_evaluation=True)
    fit = ModalProblem(model, ModalData(test)).fit(p)
    prior = res.objective - res.misfit
    # every mode's χ² is the peer's; the robust objective caps each at the cost c_u
    assert np.sum(fit.chi2) + prior == pytest.approx(res.objective, rel=1e-10)
    capped = np.sum(np.minimum(fit.chi2, fit.c_u)) + prior
    assert modal_objective(model, test, p) == pytest.approx(capped, rel=1e-10)
    # at the truth no mode is outside the noise model: the two objectives agree
    clean = _test_data(ladder, np.random.default_rng(5))
    res = update_eigensensitivity(model, clean, start=model.initial, max_iter=0)
    assert modal_objective(model, clean, model.initial) == pytest.approx(res.objective, rel=1e-10)


def test_fit_statistic_has_its_chi2_dof(ladder, rng):
    """With nothing hidden the modal χ² at its maximum is χ²_ν, ν = n_modes N_m − ~n_p."""
    model = ladder[0]
    test = _test_data(ladder, rng)
    st = modal_state(model, test, model.initial)
    assert st.test.dof == pytest.approx(N_MODES * 96 - 3, abs=0.5)
    # one draw: within the central 99.8 % of χ²_ν
    lo, hi = stats.chi2.ppf([0.001, 0.999], st.test.dof)
    assert lo < st.test.statistic < hi
    assert st.test.passed


def test_one_frequency_off_by_several_sigma_is_missing_something(ladder, rng):
    """The frequencies alone are tested too: one mode 8 σ_ω off hides in T, not in T_f.

    T has 14 · 96 ≈ 1340 terms (spread √(2ν) ≈ 52): 64 more leave p_T
    unremarkable; T_f has 14 terms, and 64 more reject.  The level of the pair
    stays α (Bonferroni).
    """
    model = ladder[0]
    test = _test_data(ladder, rng)
    clean = modal_state(model, test, model.initial).test
    assert clean.passed and clean.frequency_dof == pytest.approx(N_MODES - 3, abs=1.0)
    omega = 2 * np.pi * test.frequencies_hz
    omega[5] += 8 * APPENDIX_SIGMA_OMEGA
    shifted = dataclasses.replace(test, frequencies_hz=omega / (2 * np.pi))
    t = modal_state(model, shifted, model.initial).test
    assert t.chi2_pvalue > 0.01  # the whole χ² cannot tell
    assert t.frequency_pvalue < 1e-6 and t.pvalue == pytest.approx(2 * t.frequency_pvalue)
    assert not t.passed


@pytest.mark.parametrize("hide, kind, where, dof", [
    ("joint_spring:e46:rz:0.12", "joint_spring", ("element", 46), "rz"),
    # a modelled joint among hundreds of member-end releases, in a basin narrower than
    # the multiplier grid's step (0.25 -> 0.5): found 0 of 5 such draws before
    pytest.param("joint_spring:e47:ry:0.27", "joint_spring", ("element", 47), "ry",
                 marks=pytest.mark.slow),  # 45 s; e46 above is the default run's joint
    ("added_mass:3004:4e-4", "added_mass", ("node", 3004), None),
    ("support_spring:1001:uz:150", "support_spring", ("node", 1001), "uz"),
])
def test_finds_the_hidden_effect_and_closes_the_gap(ladder, rng, hide, kind, where, dof):
    model = ladder[0]
    test = _test_data(ladder, rng, hide)
    res = discover(model, test, **FAST)
    t0 = res.states[0].test  # something is missing: a bad χ², or modes outside the noise
    assert not t0.passed and (t0.pvalue < 1e-6 or t0.outliers)
    assert res.found, res.stop_reason
    first = res.found[0].candidate
    assert first.kind == kind
    assert getattr(first, where[0]) == where[1]
    assert first.dof == dof
    before, after = res.gaps[0].max_freq_err_pct, res.gaps[-1].max_freq_err_pct
    assert before >= 5.0 * after
    assert res.states[-1].test.passed and len(res.found) == 1
    doc = res.as_dict()
    entry = doc["found"][0]
    assert set(entry) >= {"kind", "node", "element", "dof", "value", "description",
                          "log_evidence_gain"}
    assert entry["kind"] == kind and entry["log_evidence_gain"] > 3.0
    if kind == "added_mass":  # nearly linear in the mass: the secant screen predicts the fit
        best = res.found[0].score
        assert best.secant_value == pytest.approx(best.estimate, rel=0.3)
    assert [g["step"] for g in doc["gap"]] == [0, 1]
    assert set(doc["gap"][0]) >= {"step", "max_freq_err_pct", "mean_mac", "objective",
                                  "chi2_pvalue"}
    json.dumps(doc)
    truth = float(hide.split(":")[-1])
    lo, hi = entry["interval_95"]
    assert lo - 0.05 * truth <= truth <= hi + 0.05 * truth  # estimate near the truth


def test_nothing_hidden_reports_nothing_missing(ladder, rng):
    model = ladder[0]
    res = discover(model, _test_data(ladder, rng), **FAST)
    assert res.nothing_missing and res.states[0].test.passed
    assert "passes at step 0" in res.stop_reason
    assert res.verdict["agrees"] and res.verdict["message"].startswith("nothing missing")
    text = format_report(res)
    assert text.lower().count("nothing missing") == 1
    assert res.as_dict()["found"] == [] and len(res.gaps) == 1
    # every test mode outside the noise model: no "T = 0 with ν = 1, p = 1" as if it passed
    t0 = res.states[0].test
    res.states[0].test = dataclasses.replace(t0, statistic=0.0, dof=1.0, pvalue=1.0,
                                             outliers=tuple(range(N_MODES)))
    text = format_report(res)
    assert "no paired mode to test" in text and "T = 0 with" not in text


def test_refuses_data_without_noise_model(ladder, rng):
    model = ladder[0]
    test = _test_data(ladder, rng).with_noise(None, None)
    with pytest.raises(InputError, match="noise model"):
        discover(model, test)
    with pytest.raises(InputError, match="unknown effect kinds"):
        discover(model, _test_data(ladder, rng), kinds=["gremlin"])
    with pytest.raises(InputError, match="unknown effect kinds"):
        discover(model, _test_data(ladder, rng), DiscoverOptions(kinds=["gremlin"]))
    with pytest.raises(TypeError, match=r"discover\(\) got unexpected keyword arguments "
                                        r"\['n_step'\]"):
        discover(model, _test_data(ladder, rng), n_step=2)


def _cli(argv):
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command", required=True)
    add_subcommands(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def test_command_line_writes_the_report(tmp_path, rng):
    """``discover planar-truss`` on a truss whose diagonal 33 lost half its stiffness."""
    model = example("planar-truss").assemble()
    dofs = model.dofs.indices(measured_dofs("planar-truss"))
    dk, _, _ = parse_hide("stiffness_loss:e33:0.5", model)
    test = simulate(model, dofs, 5, sigma_omega=APPENDIX_SIGMA_OMEGA, expected_mac=0.999,
                    rng=rng, extra_stiffness=dk)[0]
    path = tmp_path / "test.json"
    # no expected_mac in the file: the default, the Appendix's 0.999, applies
    write_test_json(path, test.with_noise(APPENDIX_SIGMA_OMEGA, None))
    out = tmp_path / "out"
    assert _cli(["discover", "planar-truss", "--test", str(path), "--out", str(out),
                 "--quiet"]) == 0
    doc = json.loads((out / "discovery.json").read_text())
    assert doc["noise"] == {"sigma_omega": APPENDIX_SIGMA_OMEGA, "expected_mac": 0.999}
    assert doc["gap"][0]["step"] == 0 and math.isfinite(doc["gap"][0]["max_freq_err_pct"])
    assert doc["found"][0]["parameter"] == "stiffness_loss:e33"
    assert doc["found"][0]["value"] == pytest.approx(0.5, abs=0.03)
    assert doc["gap"][-1]["max_freq_err_pct"] * 5 <= doc["gap"][0]["max_freq_err_pct"]
    assert (out / "report.md").read_text().startswith("# Missing-effect discovery")
    assert (out / "figures" / "residual_map.png").stat().st_size > 0  # figures/, as update's
    assert (out / "figures" / "frequency_errors.png").stat().st_size > 0
    page = (out / "report.html").read_text()  # the same report, self-contained
    assert "<h1>Missing-effect discovery</h1>" in page and "stiffness_loss:e33" in page
    assert page.count('src="data:image/png;base64,') == 2 and "<table>" in page
    for bad, match in ((["--modes", "0-2"], "mode numbers"), (["--expected-mac", "1.5"],
                                                               "expected-mac"),
                       (["--fix", "E9"], "unknown parameter")):
        with pytest.raises(InputError, match=match):
            _cli(["discover", "planar-truss", "--test", str(path), "--out",
                  str(tmp_path / "bad"), "--quiet", *bad])
    assert not (tmp_path / "bad").exists()


def test_flags_a_test_mode_the_model_cannot_produce(rng):
    """A support spring turns a rigid-body mode of the free truss into a 3 Hz test mode."""
    model = example("planar-truss").assemble()
    dofs = model.dofs.indices(measured_dofs("planar-truss"))
    dk, _, _ = parse_hide("support_spring:22:uy:1e5", model)
    test = simulate(model, dofs, 5, sigma_omega=APPENDIX_SIGMA_OMEGA, expected_mac=0.999,
                    rng=rng, extra_stiffness=dk)[0]
    assert test.frequencies_hz[0] < 10.0  # below the truss's first flexible mode, 55.8 Hz
    res = discover(model, test, fixed=["E1", "E2"], max_steps=0)  # no parameter left
    assert res.initial_update is None and res.found == []
    assert 1 in res.suspect_modes and "suspect_modes" in res.as_dict()
    assert not res.states[0].test.passed


def test_repeated_eigenvalues_end_in_one_input_error():
    """Issue 13: a model with a repeated eigenvalue is refused with one line, not a traceback."""
    from bayesupdate.fem.parametric import Parameter, ParametricModel
    from bayesupdate.measured.modes import TestModes

    K = np.diag([1.0e4, 1.0e4, 4.0e4, 9.0e4])  # λ = 1e4 twice: ω = 100 rad/s repeated
    pm = ParametricModel.from_matrices(K, np.eye(4), [Parameter("k", 1.0, 0.05)],
                                       dK={"k": K})
    test = TestModes(np.sqrt([1e4, 1e4 * 1.0001, 4e4]) / (2 * np.pi),
                     np.eye(4)[:, :3], np.arange(4), APPENDIX_SIGMA_OMEGA,
                     APPENDIX_EXPECTED_MAC)
    with pytest.raises(InputError, match="repeated") as err:
        discover(pm, test, **FAST)
    assert "\n" not in str(err.value)


def test_hide_names_a_dof_on_a_matrix_case_and_a_grid_with_geometry(ladder):
    """Issue 13: a matrix case's NODE is a DOF; a model with geometry names GRID and components."""
    from bayesupdate.fem.parametric import ParametricModel

    pm = ParametricModel.from_matrices(np.diag([2.0, 2.0]), np.eye(2))
    assert parse_hide("added_mass:1:0.5", pm)[2] == "a mass of 0.5 at DOF 1"
    text = parse_hide("added_mass:1006:1e-4", ladder[0])[2]
    assert text == "a mass of 0.0001 at GRID 1006 (components 1, 2, 3)"
    assert "GRID 1005 component 3 (uz)" in parse_hide("support_spring:1005:uz:100",
                                                       ladder[0])[2]
