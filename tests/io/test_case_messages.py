"""Small messages on reading a case (issue 30, item 6): modes out of order, an unknown truth.

* Test frequencies out of ascending order (two modes swapped) are a one-line
  warning naming the modes, not a refusal (a test may list its modes in its own
  order); the estimates do not depend on the order, which the last test checks
  for every estimator.
* A ``truth`` in test.json that names a parameter the case lacks is refused where
  the case is read, so by every command (``simulate`` already refused it).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from bayesupdate.cli import main
from bayesupdate.errors import InputError
from bayesupdate.estimate.update import METHODS, update
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.io.casefile import load_case_any, read_case_file
from bayesupdate.io.jsonio import read_test_json, write_test_json
from bayesupdate.io.matrixcase import write_matrix_case
from bayesupdate.io.uff import read_uff_modes, write_uff_modes
from bayesupdate.measured.synthetic import simulate

TRUTH = {"E1": 0.6, "E2": 1.4}


@pytest.fixture(scope="module")
def truss():
    pm = example("planar-truss").assemble()
    dofs = pm.dofs.indices(measured_dofs("planar-truss"))
    return pm, simulate(pm, dofs, 5, truth=TRUTH, sigma_omega=0.3376, expected_mac=0.999,
                        rng=np.random.default_rng(7))[0]


def _swapped(test, a: int = 2, b: int = 3):
    """The same modes, with test modes a+1 and b+1 listed the other way round."""
    order = list(range(test.n_modes))
    order[a], order[b] = order[b], order[a]
    return test.select(order)


# ------------------------------------------------------------------ frequency order
def test_modes_out_of_order_are_a_warning_naming_them(tmp_path, truss):
    _, test = truss
    path = tmp_path / "test.json"
    write_test_json(path, _swapped(test))
    f = test.frequencies_hz
    with pytest.warns(UserWarning) as seen:
        back = read_test_json(path)
    assert len(seen) == 1
    text = str(seen[0].message)
    assert text.startswith(f"{path}: test modes 4 and 3 ({f[3]:.6g} Hz before {f[2]:.6g} Hz) "
                           "are out of frequency order")
    assert "\n" not in text
    np.testing.assert_array_equal(back.frequencies_hz, _swapped(test).frequencies_hz)
    write_test_json(path, test)
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # ascending: no warning
        read_test_json(path)


def test_uff_modes_out_of_order_are_a_warning_too(tmp_path, truss):
    pm, test = truss
    path = tmp_path / "modes.uff"
    write_uff_modes(path, _swapped(test, 0, 1), pm.dofs)
    with pytest.warns(UserWarning, match=r"test modes 1 and 2 \(.* Hz before .* Hz\) are out "
                                         r"of frequency order"):
        read_uff_modes(path, pm.dofs)
    write_uff_modes(path, test, pm.dofs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # a selection in another order is the caller's choice
        assert read_uff_modes(path, pm.dofs, modes=[4, 2]).labels == ("4", "2")


def test_update_warns_in_one_line_on_stderr(tmp_path, truss, capsys):
    pm, test = truss
    write_matrix_case(tmp_path / "case", pm, _swapped(test))
    with warnings.catch_warnings():
        warnings.simplefilter("always")   # shown by the command's own one-line printer
        assert main(["update", str(tmp_path / "case"), "--out", str(tmp_path / "out"),
                     "--quiet", "--no-report", "--no-compare"]) == 0
    lines = [t for t in capsys.readouterr().err.splitlines() if "frequency order" in t]
    assert len(lines) == 1 and lines[0].startswith("bayesupdate update: warning: ")
    assert "test modes 4 and 3" in lines[0]


@pytest.mark.parametrize("method", METHODS)
def test_no_estimator_relies_on_the_order_of_the_test_modes(truss, method):
    pm, test = truss
    ordered = update(pm, test, method=method)
    swapped = update(pm, _swapped(test), method=method)
    assert swapped.converged == ordered.converged
    assert swapped.iterations == ordered.iterations
    np.testing.assert_allclose(swapped.estimate, ordered.estimate, rtol=1e-7)
    np.testing.assert_allclose(swapped.covariance, ordered.covariance, rtol=1e-5, atol=1e-12)


# ------------------------------------------------------------------ truth names
def _with_truth(path, truth):
    doc = json.loads(path.read_text())
    doc["truth"] = truth
    path.write_text(json.dumps(doc))


def test_a_matrix_case_whose_truth_names_an_unknown_parameter_is_refused(tmp_path, truss):
    pm, test = truss
    root = write_matrix_case(tmp_path / "case", pm, test)
    _with_truth(root / "test.json", {"E1": 0.6, "E7": 1.4})
    with pytest.raises(InputError, match=r"test\.json: truth names unknown parameter\(s\) "
                                         r"\['E7'\]; the model has \['E1', 'E2'\]"):
        load_case_any(root)


@pytest.mark.parametrize("command", ["update", "sample", "simulate", "montecarlo"])
def test_every_command_reading_the_case_refuses_it_in_one_line(tmp_path, truss, capsys,
                                                               command):
    pm, test = truss
    root = write_matrix_case(tmp_path / "case", pm, test)
    _with_truth(root / "test.json", {"E7": 1.4})
    out = tmp_path / "out"
    argv = {"simulate": [command, str(root), "--out", str(out), "--replicates", "1"],
            "montecarlo": [command, str(root), "--out", str(out), "--replicates", "1"]}.get(
        command, [command, str(root), "--out", str(out)])
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err
    assert "truth names unknown parameter(s) ['E7']" in err and "test.json" in err
    assert not out.exists()


def test_a_case_file_checks_its_test_files_truth_against_the_source(tmp_path, truss):
    pm, test = truss
    write_matrix_case(tmp_path / "mx", pm, test)
    write_test_json(tmp_path / "t.json", test)
    _with_truth(tmp_path / "t.json", {"E2": 1.4, "Ebad": 2.0})
    body = 'matrices = "mx"\ntest = "t.json"\n[[parameter]]\nname = "E1"\n'
    (tmp_path / "case.toml").write_text(body)
    with pytest.raises(InputError, match=r"case\.toml: test = 't\.json': truth names unknown "
                                         r"parameter\(s\) \['Ebad'\]"):
        read_case_file(tmp_path / "case.toml")
    # a parameter the case holds (E2, of the matrices) is a legitimate truth
    _with_truth(tmp_path / "t.json", {"E1": 0.6, "E2": 1.4})
    assert read_case_file(tmp_path / "case.toml").truth == {"E1": 0.6, "E2": 1.4}
