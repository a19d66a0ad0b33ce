"""TOML case files: sources, parameter selection, test data, stages (Sec. V.B), errors."""

from __future__ import annotations

import re

import numpy as np
import pytest

import bayesupdate.estimate.update
import bayesupdate.kernel.reduced
from bayesupdate.errors import InputError
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.io.casefile import (
    CaseFileError,
    SolverOptions,
    load_case_any,
    read_case_file,
)
from bayesupdate.io.jsonio import write_test_json
from bayesupdate.io.matrixcase import write_matrix_case
from bayesupdate.io.uff import write_uff_modes
from bayesupdate.measured import TestModes
from bayesupdate.measured.synthetic import simulate
from bayesupdate.workflows.staged import run_stages, staged_estimate

TRUTH = {"E1": 0.6, "E2": 1.4}


@pytest.fixture(scope="module")
def truss():
    pm = example("planar-truss").assemble()
    dofs = pm.dofs.indices(measured_dofs("planar-truss"))
    return pm, simulate(pm, dofs, 5, truth=TRUTH, rng=11)[0]


@pytest.fixture(scope="module")
def ladder():
    return example("ladder-frame").assemble()


def _case(tmp_path, text, name="case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _truss_case(tmp_path, test, body: str = ""):
    """Read a planar-truss case file with ``test`` as its t.json and ``body`` after the source."""
    write_test_json(tmp_path / "t.json", test)
    return read_case_file(_case(tmp_path, 'example = "planar-truss"\ntest = "t.json"\n' + body))


def _ladder_test(pm, rng, n_modes=14):
    dofs = pm.dofs.indices(measured_dofs("ladder-frame"))
    return TestModes(np.sort(rng.uniform(70.0, 700.0, n_modes)),
                     rng.standard_normal((dofs.size, n_modes)), dofs)


# -------------------------------------------------------------------- sources
def test_example_with_its_own_parameters_and_a_uff_test(tmp_path, ladder, rng):
    test = _ladder_test(ladder, rng)
    write_uff_modes(tmp_path / "modes.uff", test, ladder.dofs)
    spec = read_case_file(_case(tmp_path, 'example = "ladder-frame"\ntest = "modes.uff"\n'))
    assert spec.model.names == ["K_ux", "K_uy", "K_uz", "K_thx", "K_thy", "K_thz", "I1", "I2",
                                "J"]
    assert [q.prior_cov for q in spec.model.parameters] == [1.0] * 6 + [0.03] * 3
    np.testing.assert_array_equal(spec.test.dofs, test.dofs)
    assert spec.mode_numbers == tuple(range(1, 15)) and spec.kind == "toml"
    assert spec.solver == SolverOptions()
    (stage,) = spec.stages
    assert stage.name == "all" and stage.parameters == tuple(spec.model.names)
    assert stage.reduction == "none" and stage.modes == spec.mode_numbers


def test_parameter_entries_select_rename_and_define(tmp_path, ladder, rng):
    write_test_json(tmp_path / "t.json", _ladder_test(ladder, rng, 3))
    spec = read_case_file(_case(tmp_path, """
example = "ladder-frame"
test = "t.json"
[[parameter]]
name = "I1"
[[parameter]]
name = "Kr"
parameter = "K_thx"
prior_cov = 0.5
[[parameter]]
name = "Kt"
property = "k_uy"
group = "joint"
"""))
    pm = spec.model
    assert pm.names == ["I1", "Kr", "Kt"]
    assert [q.prior_cov for q in pm.parameters] == [0.03, 0.5, None]
    # Unlisted example parameters are held at their initial values (nominal): same K, M.
    assert abs(pm.stiffness() - ladder.stiffness()).max() == 0
    assert abs(pm.mass() - ladder.mass()).max() == 0
    ref = dict(zip(ladder.names, ladder.stiffness_derivatives()))
    new = dict(zip(pm.names, pm.stiffness_derivatives()))
    for mine, theirs in (("I1", "I1"), ("Kr", "K_thx"), ("Kt", "K_uy")):
        assert abs(new[mine] - ref[theirs]).max() == 0


def test_matrix_case_source_with_a_parameter_subset(tmp_path, truss):
    pm, test = truss
    write_matrix_case(tmp_path / "case", pm, test)
    spec = read_case_file(_case(tmp_path, """
matrices = "case"
[[parameter]]
name = "E_diag"
parameter = "E2"
prior_cov = 0.1
"""))
    assert spec.model.names == ["E_diag"] and spec.model.parameters[0].prior_cov == 0.1
    assert abs(spec.model.stiffness() - pm.stiffness()).max() <= 1e-9 * abs(pm.stiffness()).max()
    np.testing.assert_array_equal(spec.test.frequencies_hz, test.frequencies_hz)
    assert spec.truth == TRUTH  # recorded in the case's test.json


def test_relative_paths_mode_selection_noise_and_truth(tmp_path, truss, monkeypatch):
    pm, test = truss
    (tmp_path / "data").mkdir()
    (tmp_path / "cases").mkdir()
    write_test_json(tmp_path / "data" / "t.json", test)
    path = _case(tmp_path / "cases", """
example = "planar-truss"
test = "../data/t.json"
modes = [4, 1, 2]
sigma_omega = 0.3376
expected_mac = 0.999
[truth]
E1 = 0.61
""")
    monkeypatch.chdir(tmp_path / "data")  # paths are relative to the case file, not the cwd
    spec = read_case_file(path)
    assert spec.mode_numbers == (4, 1, 2)
    np.testing.assert_array_equal(spec.test.frequencies_hz, test.frequencies_hz[[3, 0, 1]])
    assert spec.test.labels == ("4", "1", "2")
    assert (spec.test.sigma_omega, spec.test.expected_mac) == (0.3376, 0.999)
    assert spec.truth == {"E1": 0.61}


def test_solver_table_and_stage_overrides(tmp_path, truss):
    pm, test = truss
    spec = _truss_case(tmp_path, test, """\
[solver]
method = "consistent"
beta = 0.9
max_iter = 50
[[stage]]
parameters = ["E2"]
weighting = "identity"
[[stage]]
name = "both"
parameters = ["E2", "E1"]
modes = [1, 2, 3]
reduction = "craig-bampton"
n_modes = 2
extra_dofs = [[5, "uy"], "ux"]
""")
    assert spec.solver == SolverOptions("consistent", 0.9, "flexibility", 50, 1e-8)
    one, two = spec.stages
    assert one.name == "stage 1" and one.solver == SolverOptions("consistent", 0.9, "identity",
                                                                 50, 1e-8)
    assert two.parameters == ("E1", "E2")  # model order
    assert two.modes == (1, 2, 3) and two.n_modes == 2 and two.solver == spec.solver
    ux = [k for k, (_, lab) in enumerate(pm.dofs.free) if lab == "ux"]
    assert two.extra_dofs == (pm.dofs.index(5, "uy"), *ux)


def test_uff_sign_and_direction_tables(tmp_path, truss):
    pm, test = truss
    write_uff_modes(tmp_path / "t.uff", test, pm.dofs)
    node, label = pm.dofs.pair(int(test.dofs[0]))
    plain = read_case_file(_case(tmp_path, 'example = "planar-truss"\ntest = "t.uff"\n'))
    signed = read_case_file(_case(tmp_path, f"""
example = "planar-truss"
test = "t.uff"
[uff]
sign_map = [[{node}, "{label}", -1]]
direction_map = [["uz", "uz"]]
""", "signed.toml"))
    np.testing.assert_array_equal(signed.test.shapes[0], -plain.test.shapes[0])
    np.testing.assert_array_equal(signed.test.shapes[1:], plain.test.shapes[1:])


def test_load_case_any(tmp_path, truss):
    pm, test = truss
    write_matrix_case(tmp_path / "case", pm, test)
    spec = load_case_any(tmp_path / "case")
    assert spec.kind == "matrix" and spec.model.names == ["E1", "E2"]
    assert spec.truth == TRUTH and spec.stages[0].parameters == ("E1", "E2")
    assert spec.mode_numbers == (1, 2, 3, 4, 5)
    toml = _case(tmp_path, 'matrices = "case"\n')
    assert load_case_any(toml).kind == "toml"
    with pytest.raises(InputError, match=r"nothing\.toml: case file not found"):
        load_case_any(tmp_path / "nothing.toml")
    (tmp_path / "x.txt").write_text("")
    with pytest.raises(InputError, match=r"x\.txt: not a case this version reads"):
        load_case_any(tmp_path / "x.txt")


# --------------------------------------------------------------------- stages
def test_run_stages_holds_starts_and_keeps_the_original_prior(tmp_path, truss, monkeypatch):
    pm, test = truss
    # A noise model (Eq. 34 weights) makes the prior and the data commensurate; with
    # Q_i = I the residual units are arbitrary and a 50 % prior would dominate.
    spec = _truss_case(tmp_path, test, """\
sigma_omega = 0.01
expected_mac = 0.99999
[[parameter]]
name = "E1"
prior_cov = 0.5
[[parameter]]
name = "E2"
prior_cov = 0.5
[[stage]]
parameters = ["E1"]
modes = [1, 2, 3]
reduction = "guyan"
[[stage]]
parameters = ["E2"]
reduction = "craig-bampton"
n_modes = 3
[[stage]]
parameters = ["E1", "E2"]
""")
    calls = []
    real = bayesupdate.estimate.update.update

    def spy(model, t, **kwargs):
        calls.append({"names": model.names, "n_dof": model.n_dof, "start": kwargs["start"],
                      "prior": [(q.initial, q.prior_cov) for q in model.parameters],
                      "K": model.stiffness(kwargs["start"]).toarray(), "n_modes": t.n_modes})
        return real(model, t, **kwargs)

    monkeypatch.setattr(bayesupdate.estimate.update, "update", spy)
    seen = []
    results = run_stages(spec, progress=lambda k, stage, r: seen.append((k, stage.name)))
    assert seen == [(1, "stage 1"), (2, "stage 2"), (3, "stage 3")]
    assert [c["names"] for c in calls] == [["E1"], ["E2"], ["E1", "E2"]]
    # Reductions: 7 sensors (Guyan), 7 + 3 fixed-interface modes, the full 44-DOF model.
    assert [c["n_dof"] for c in calls] == [7, 10, 44] and [c["n_modes"] for c in calls] == [3, 5, 5]
    e1 = results[0][1].estimate[0]
    e2 = results[1][1].estimate[0]
    # Each stage starts from the current estimates; held parameters sit at them.
    assert calls[0]["start"].tolist() == [1.0]
    assert calls[1]["start"].tolist() == [1.0]
    assert calls[2]["start"].tolist() == [e1, e2]
    np.testing.assert_allclose(calls[2]["K"], pm.stiffness([e1, e2]).toarray(), rtol=0,
                               atol=1e-9 * abs(pm.stiffness()).max())
    # ... but every stage keeps the original prior (mean 1.0, COV 0.5).
    assert all(p == (1.0, 0.5) for c in calls for p in c["prior"])
    # On perfect data the last stage (full model, projection) recovers the truth.
    final = staged_estimate(spec, results)
    np.testing.assert_allclose(final, [TRUTH["E1"], TRUTH["E2"]], rtol=1e-5)
    assert all(r.converged for _, r in results)


def test_default_stage_matches_a_plain_update(tmp_path, truss):
    pm, test = truss
    spec = _truss_case(tmp_path, test)
    ((stage, result),) = run_stages(spec)
    plain = bayesupdate.estimate.update.update(pm, test)
    np.testing.assert_allclose(result.estimate, plain.estimate, rtol=1e-12)
    np.testing.assert_allclose(result.estimate, [0.6, 1.4], rtol=1e-6)


def test_ladder_stages_of_section_5b_are_read(tmp_path, ladder, rng):
    write_test_json(tmp_path / "t.json", _ladder_test(ladder, rng))
    # the seven parameters of Table 3 but K_ux, K_uz, each selected by name
    selected = "".join(f'[[parameter]]\nname = "{name}"\n'
                       for name in ("K_uy", "K_thx", "K_thy", "K_thz", "I1", "I2", "J"))
    spec = read_case_file(_case(tmp_path, f"""
example = "ladder-frame"
test = "t.json"
modes = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]
{selected}[[stage]]
name = "joint rotations"
parameters = ["K_thx", "K_thy", "K_thz"]
modes = [1, 2, 3, 4, 5, 6, 7, 8]
reduction = "guyan"
[[stage]]
name = "with sections"
parameters = ["K_thx", "K_thy", "K_thz", "I1", "I2", "J"]
modes = [1, 2, 3, 4, 5, 6, 7, 8, 9]
reduction = "guyan"
[[stage]]
name = "final"
parameters = ["K_uy", "K_thx", "K_thy", "K_thz", "I1", "I2", "J"]
reduction = "guyan"
extra_dofs = ["rx"]
"""))
    assert spec.model.names == ["K_uy", "K_thx", "K_thy", "K_thz", "I1", "I2", "J"]
    assert [s.name for s in spec.stages] == ["joint rotations", "with sections", "final"]
    assert spec.stages[2].modes == tuple(range(1, 13))
    n_rx = sum(lab == "rx" for _, lab in ladder.dofs.free)
    assert len(spec.stages[2].extra_dofs) == n_rx


def test_a_failing_stage_is_named(tmp_path, truss, monkeypatch):
    pm, test = truss
    spec = _truss_case(tmp_path, test, """\
[[stage]]
name = "reduced"
parameters = ["E1"]
reduction = "guyan"
""")

    def singular(*args, **kwargs):
        raise InputError("K_oo is singular")

    monkeypatch.setattr(bayesupdate.kernel.reduced, "reduce_for_update", singular)
    with pytest.raises(CaseFileError, match=r"case\.toml: stage 1 \(reduced\): K_oo is singular"):
        run_stages(spec)


# --------------------------------------------------------------------- errors
@pytest.mark.parametrize("body, message", [
    ('example = "planar-truss"\nexample_options = {n = 1}\ntest = "t.json"\n',
     r"\[example_options\] do not fit example 'planar-truss'"),
    ('example = "planar-truss"\nmatrices = "x"\ntest = "t.json"\n',
     r"give exactly one of 'model', 'example', 'matrices' \(found example, matrices\)"),
    ('test = "t.json"\n', r"give exactly one of .* \(found none\)"),
    ('example = "bridge"\ntest = "t.json"\n', r"example = 'bridge' is not a built-in example"),
    ('example = "planar-truss"\n', r"missing key 'test'"),
    ('example = "planar-truss"\ntest = "t.csv"\n', r"test = 't\.csv': file not found"),
    ('example = "planar-truss"\ntest = "t.json"\n[solver]\nmethod = "newton"\n',
     r"\[solver\] method = 'newton' \(use one of constrained, basic, consistent, "
     r"gauss-newton, eigensensitivity\)"),
    ('example = "planar-truss"\ntest = "t.json"\n[solver]\nbeta = 1.5\n',
     r"\[solver\] beta = 1\.5 must lie in \[0, 1\]"),
    ('example = "planar-truss"\ntest = "t.json"\n[solver]\nmax_iter = 0\n',
     r"\[solver\] max_iter = 0 must be an integer >= 1"),
    ('example = "planar-truss"\ntest = "t.json"\nmodes = [1, 1]\n',
     r"modes: a mode is listed twice"),
    ('example = "planar-truss"\ntest = "t.json"\nmodes = "1-3"\n',
     r"modes must be a non-empty list"),
    ('example = "planar-truss"\ntest = "t.json"\nsigma_omega = -1\n', r"sigma_omega = -1 must be"),
    ('example = "planar-truss"\ntest = "t.json"\nexpected_mac = 1.5\n', r"expected_mac = 1\.5"),
    ('example = "planar-truss"\ntest = "t.json"\n[truth]\nE3 = 1.0\n',
     r"\[truth\] 'E3' is not a parameter of the case"),
    ('example = "planar-truss"\ntest = "t.json"\n[[parameter]]\nname = "E1"\n[[parameter]]\n'
     'name = "E1"\n', r"\[\[parameter\]\] 2: parameter name 'E1' is used twice"),
    ('example = "planar-truss"\ntest = "t.json"\n[[parameter]]\nname = "Ex"\nproperty = "E"\n',
     r"\[\[parameter\]\] 1 \('Ex'\): a new parameter needs 'group' or 'elements'"),
    ('example = "planar-truss"\ntest = "t.json"\n[[parameter]]\nname = "Ex"\ngroup = "top"\n',
     r"\[\[parameter\]\] 1 \('Ex'\): 'group' needs 'property'"),
    ('example = "planar-truss"\ntest = "t.json"\n[[parameter]]\nname = "E1"\nprior_cov = 0\n',
     r"\[\[parameter\]\] 1 \('E1'\) prior_cov = 0 must be positive"),
    ('example = "planar-truss"\ntest = "t.json"\n[[parameter]]\nname = "E1"\ncard = "PBAR"\n',
     r"unknown \[\[parameter\]\] 1 key 'card'"),
    ('example = "planar-truss"\ntest = "t.json"\n[[stage]]\nmodes = [1]\n',
     r"\[\[stage\]\] 1: missing key 'parameters'"),
    ('example = "planar-truss"\ntest = "t.json"\nmodes = [1, 2]\n[[stage]]\n'
     'parameters = ["E1"]\nmodes = [3]\n',
     r"\[\[stage\]\] 1 modes: mode 3 is not among the selected test modes \[1, 2\]"),
    ('example = "planar-truss"\ntest = "t.json"\n[[stage]]\nparameters = ["E1"]\n'
     'reduction = "craig-bampton"\n', r"reduction 'craig-bampton' needs n_modes"),
    ('example = "planar-truss"\ntest = "t.json"\n[[stage]]\nparameters = ["E1"]\n'
     'reduction = "static"\n', r"reduction = 'static' \(use one of none, guyan, craig-bampton\)"),
    ('example = "planar-truss"\ntest = "t.json"\n[[stage]]\nparameters = ["E1"]\n'
     'extra_dofs = ["rx"]\n', r"extra_dofs needs a reduction"),
    ('example = "planar-truss"\ntest = "t.json"\n[[stage]]\nparameters = ["E1"]\n'
     'reduction = "guyan"\nextra_dofs = ["rx"]\n', r"extra_dofs: the model has no rx DOF"),
    ('example = "planar-truss"\ntest = "t.json"\n[[stage]]\nparameters = ["E1"]\n'
     'tolerance = 1e-6\n', r"unknown \[\[stage\]\] 1 key 'tolerance'"),
    ('example = "planar-truss"\ntest = "t.json"\n[uff]\nsign_map = [[1, "ux", -1]]\n',
     r"\[uff\] applies to UFF test files"),
    ('model = "frame.op2"\ntest = "t.json"\n', r"model = 'frame\.op2': expected a NASTRAN bulk"),
    ('model = "frame.bdf"\ntest = "t.json"\n', r"model = 'frame\.bdf': file not found"),
    ('matrices = "nowhere"\n', r"matrices = 'nowhere': no such directory"),
])
def test_errors_name_the_case_file_and_the_value(tmp_path, truss, body, message):
    write_test_json(tmp_path / "t.json", truss[1])
    path = _case(tmp_path, body)
    with pytest.raises(CaseFileError) as info:
        read_case_file(path)
    text = str(info.value)
    assert "\n" not in text and text.startswith(f"{path}: ")
    assert re.search(message, text), text


def test_bulk_data_parameters_are_passed_to_the_nastran_reader(tmp_path, rng):
    nastran = pytest.importorskip("bayesupdate.io.nastran")
    bdf = nastran.ladder_bdf_path()
    specs = [{"name": "Kr", "card": "PBUSH", "id": 2, "field": "K4", "prior_cov": 1.0},
             {"name": "I1", "card": "PBEAM", "id": 1, "field": "I1", "prior_cov": 0.03}]
    ref = nastran.read_bdf_model(bdf, parameters=specs).assemble()
    write_uff_modes(tmp_path / "modes.uff", _ladder_test(ref, rng, 4), ref.dofs)
    spec = read_case_file(_case(tmp_path, f"""
model = "{bdf}"
test = "modes.uff"
[[parameter]]
name = "Kr"
card = "PBUSH"
id = 2
field = "K4"
prior_cov = 1.0
[[parameter]]
name = "I1"
card = "PBEAM"
id = 1
field = "I1"
prior_cov = 0.03
"""))
    assert spec.model.names == ["Kr", "I1"]
    assert [q.prior_cov for q in spec.model.parameters] == [1.0, 0.03]
    assert abs(spec.model.stiffness() - ref.stiffness()).max() == 0
    assert spec.test.n_modes == 4 and spec.test.n_meas == 96


def test_command_line_overrides_reach_every_stage(tmp_path, truss):
    spec = _truss_case(tmp_path, truss[1], """\
[solver]
max_iter = 40
[[stage]]
parameters = ["E1"]
method = "basic"
[[stage]]
parameters = ["E2"]
""")
    new = spec.with_solver(weighting="identity", method=None, tol=None)
    assert new.solver == SolverOptions(max_iter=40, weighting="identity")
    # a stage without a method takes the default estimator (constrained, issue 16)
    assert [s.solver.method for s in new.stages] == ["basic", "constrained"]
    assert {s.solver.weighting for s in new.stages} == {"identity"}
    assert spec.solver.weighting == "flexibility"  # the original is unchanged
    with pytest.raises(TypeError, match="unknown solver options"):
        spec.with_solver(damping=1.0)


def test_mode_selection_keeps_per_mode_uff_metadata_aligned(tmp_path, truss):
    pm, test = truss
    write_uff_modes(tmp_path / "t.uff", test, pm.dofs)
    spec = read_case_file(_case(tmp_path, 'example = "planar-truss"\ntest = "t.uff"\n'
                                          'modes = [3, 1]\n'))
    assert spec.test.labels == ("3", "1") and spec.mode_numbers == (3, 1)
    assert spec.test.meta["uff_sets"] == [3, 1] and spec.test.meta["mode_numbers"] == [3, 1]
    assert len(spec.test.meta["complexity"]) == 2
