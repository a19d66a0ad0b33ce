"""The update workflow (bayesupdate.workflows.update): one staged run, read by everything."""

from __future__ import annotations

import numpy as np
import pytest

import bayesupdate.estimate.update
from bayesupdate.io.casefile import load_case_any
from bayesupdate.workflows import report_data_of, run_update
from tests.truss_case import export_truss_case


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    case = export_truss_case(tmp_path_factory.mktemp("wf") / "truss",
                             sigma_omega="0.05", expected_mac="0.9995", seed="7")
    return load_case_any(case).with_solver(method="gauss-newton")


def test_the_comparison_reuses_the_run_and_runs_only_the_other_family(spec, monkeypatch):
    calls = []
    update = bayesupdate.estimate.update.update

    def spy(*args, **kwargs):
        calls.append(kwargs.get("method"))
        return update(*args, **kwargs)

    monkeypatch.setattr(bayesupdate.estimate.update, "update", spy)
    seen = []
    run = run_update(spec, on_compare=lambda: seen.append(len(calls)))
    assert calls == ["gauss-newton", "constrained"] and seen == [1]  # one stage, each once
    assert run.comparison is not None and run.comparison.labels == ("constrained",
                                                                     "gauss-newton")
    doc = run.result_document(sensor_units={"x": 1})
    assert list(doc)[-2:] == ["sensor_units", "paper_comparison"]
    assert "paper_comparison" not in run.document  # the run's own document is untouched
    titles = [t for t, _, _ in run.sections(comparison_note="a note")]
    assert titles[0] == "The paper's estimator beside the default"
    assert run.sections(comparison_note="a note")[0][1].endswith("\n\na note")
    assert all(n.startswith("warning: ") for n in run.notices)


def test_without_the_comparison_the_run_is_the_stages(spec):
    run = run_update(spec, compare=False)
    assert run.comparison is None and run.converged
    assert "paper_comparison" not in run.result_document()
    np.testing.assert_allclose(run.estimate, run.results[-1][1].estimate)
    assert run.document["estimate"] == dict(zip(spec.model.names, run.estimate.tolist()))
    data = report_data_of(run)
    n = spec.test.n_modes
    assert data.mac_initial.shape == data.mac_final.shape == (n, n + 4)
    assert np.all(np.diag(data.mac_final[:, :n]) > 0.99)
    assert data.shapes is not None and data.shapes.model.shape[0] == spec.model.n_dof
