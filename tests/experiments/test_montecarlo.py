"""Monte Carlo noise experiments: reproducibility across executors, coverage, CLI.

Statistical checks use the binomial standard error of a coverage at its
nominal level, sqrt(L (1 − L) / N), and a KS test at significance 0.01; the
seeds are fixed, so each check is one honest draw, not a tuned tolerance.
References: Alvin (1997) Eq. 36 and Appendix (σ_ω² = 0.1140 (rad/s)²,
E[MAC] = 0.999).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from bayesupdate.cli.montecarlo import add_subcommands
from bayesupdate.errors import InputError
from bayesupdate.experiments.montecarlo import (
    FORMS,
    MonteCarloOptions,
    replicate_seeds,
    run_montecarlo,
    summarize,
)
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.io.jsonio import read_test_json
from bayesupdate.io.matrixcase import read_matrix_case, write_matrix_case
from bayesupdate.measured import simulate

TRUTH = np.array([0.6, 1.4])
SIGMA_OMEGA = 0.3376  # rad/s: sqrt(0.1140), Appendix
EMAC = 0.999


@pytest.fixture(scope="module")
def truss():
    pm = example("planar-truss").assemble()
    return pm, pm.dofs.indices(measured_dofs("planar-truss"))


def _run(truss, n, seed, **kw):
    """The paper's estimator (these tests are about Eq. 36 and its sandwich) unless told."""
    pm, dofs = truss
    kw.setdefault("update_options", {"method": "gauss-newton"})
    return run_montecarlo(pm, TRUTH, dofs, 5, replicates=n, sigma_omega=SIGMA_OMEGA,
                          expected_mac=EMAC, seed=seed, progress=False, **kw)


def _same(a, b):
    assert len(a.outcomes) == len(b.outcomes)
    for x, y in zip(a.outcomes, b.outcomes):
        assert x.index == y.index and x.converged == y.converged and x.reason == y.reason
        np.testing.assert_array_equal(x.estimate, y.estimate)
        for f in FORMS:
            np.testing.assert_array_equal(x.covariance[f], y.covariance[f])


@pytest.fixture(scope="module")
def serial_run(truss):
    return _run(truss, 12, seed=5, executor="serial")


@pytest.mark.parametrize("workers", [1, 2])
def test_process_pool_gives_identical_numbers(truss, serial_run, workers):
    _same(serial_run, _run(truss, 12, seed=5, executor="process", workers=workers))


def test_chunking_does_not_change_the_numbers(truss, serial_run):
    _same(serial_run, _run(truss, 12, seed=5, executor="process", workers=2,
                           chunks_per_worker=1))


def test_dask_cluster_of_separate_processes_gives_identical_numbers(truss, serial_run):
    """A scheduler and two workers, each its own OS process, give the serial run's numbers."""
    pytest.importorskip("distributed")
    from bayesupdate.experiments.cluster import process_cluster

    with process_cluster(2) as address:
        res = _run(truss, 12, seed=5, executor=address)
    assert res.executor == f"dask({address})" and res.workers == 2
    _same(serial_run, res)


def test_unreachable_dask_scheduler_is_an_input_error(truss, monkeypatch):
    pytest.importorskip("distributed")
    import bayesupdate.experiments.montecarlo as mc

    monkeypatch.setattr(mc, "DASK_CONNECT_TIMEOUT", 1)
    with pytest.raises(InputError, match="cannot connect"):
        _run(truss, 2, seed=0, executor="tcp://127.0.0.1:9")


def test_replicate_data_come_from_spawned_seeds(truss, serial_run):
    """Replicate r is simulate(..., rng=default_rng(SeedSequence(seed).spawn(N)[r]))."""
    pm, dofs = truss
    s = replicate_seeds(5, 12)[3]
    from bayesupdate.estimate.update import update

    test = simulate(pm, dofs, 5, truth=TRUTH, sigma_omega=SIGMA_OMEGA, expected_mac=EMAC,
                    rng=np.random.default_rng(s))[0]
    np.testing.assert_allclose(update(pm, test, method="gauss-newton").estimate,
                               serial_run.outcomes[3].estimate, rtol=1e-12)


def test_an_options_object_gives_the_numbers_of_its_keywords(truss, serial_run):
    pm, dofs = truss
    opts = MonteCarloOptions(replicates=12, sigma_omega=SIGMA_OMEGA, expected_mac=EMAC,
                             update_options={"method": "gauss-newton"}, executor="serial",
                             progress=False)
    _same(serial_run, run_montecarlo(pm, TRUTH, dofs, 5, opts, seed=5))
    with pytest.raises(TypeError, match=r"run_montecarlo\(\) got unexpected keyword "
                                        r"arguments \['replicate'\]"):
        run_montecarlo(pm, TRUTH, dofs, 5, opts, seed=5, replicate=3)
    with pytest.raises(InputError, match="at least 2"):
        run_montecarlo(pm, TRUTH, dofs, 5, opts, seed=5, replicates=1)


def test_other_seed_other_numbers(truss, serial_run):
    other = _run(truss, 12, seed=6, executor="serial")
    assert not np.array_equal(other.estimates, serial_run.estimates)


@pytest.fixture(scope="module")
def mc60(truss):
    return _run(truss, 60, seed=11, executor="serial")


def test_small_run_all_converge_and_bias_is_small(mc60):
    assert mc60.nonconverged == 0, mc60.nonconverged_reasons
    for p in mc60.parameters:
        # |bias| within 3 standard errors of the mean estimate
        assert abs(p.bias) < 3 * p.bias_se, (p.name, p.bias, p.bias_se)


def test_calibrated_coverage_is_nominal(mc60):
    """95 % coverage within 3 binomial s.e. (0.028 for N = 60); KS p > 0.01."""
    for p in mc60.parameters:
        cal = p.forms["calibrated"]
        assert cal.n == 60
        assert abs(cal.coverage_95 - 0.95) < 3 * cal.coverage_95_se, (p.name, cal)
        assert abs(cal.coverage_68 - 0.68) < 3 * cal.coverage_68_se, (p.name, cal)
        assert cal.ks_pvalue > 0.01, (p.name, cal)
        assert abs(cal.std_ratio - 1) < 3 * np.sqrt(1 / (2 * (cal.n - 1))), (p.name, cal)


def test_eq36_intervals_are_too_narrow_on_the_truss(mc60):
    """Eq. 36 under-covers E1 (measured std ratio ~1.75): 95 % coverage ≤ 0.95 − 3 s.e.

    (A KS test has too little power against a scale error at N = 60; see the
    slow test below for it.)
    """
    e1 = mc60.parameters[0].forms["laplace"]
    assert e1.coverage_95 < 0.95 - 3 * e1.coverage_95_se, e1
    for p in mc60.parameters:
        assert p.forms["laplace"].std_ratio > 1.0


@pytest.mark.slow
def test_coverage_large_run(truss):
    """400 replicates on 2 processes: calibrated within 3 s.e. (0.011), Eq. 36 and GN not."""
    res = _run(truss, 400, seed=21, executor="process", workers=2)
    assert res.nonconverged == 0, res.nonconverged_reasons
    for p in res.parameters:
        cal, lap, gn = (p.forms[f] for f in ("calibrated", "laplace", "gauss_newton"))
        assert abs(cal.coverage_95 - 0.95) < 3 * cal.coverage_95_se, (p.name, cal)
        assert abs(cal.coverage_68 - 0.68) < 3 * cal.coverage_68_se, (p.name, cal)
        assert cal.ks_pvalue > 0.01, (p.name, cal)
        for form in (lap, gn):
            assert form.coverage_95 < 0.95 - 3 * form.coverage_95_se, (p.name, form)
            assert form.ks_pvalue < 0.01, (p.name, form)


def test_summary_fields_and_json(mc60, tmp_path):
    doc = mc60.as_dict()
    json.dumps(doc, allow_nan=False)
    assert doc["replicates"] == 60
    row = doc["parameters"][0]
    for key in ("name", "truth", "mean_estimate", "bias", "empirical_std", "mean_laplace_std",
                "std_ratio", "coverage_68", "coverage_95", "coverage_95_calibrated"):
        assert key in row
    assert row["coverage_95"] == mc60.parameters[0].forms["laplace"].coverage_95
    assert len(doc["coverage_curve"]["levels"]) == len(doc["coverage_curve"]["calibrated"])


def test_nonconverged_runs_are_counted_with_reasons(truss):
    res = _run(truss, 4, seed=1, executor="serial",
               update_options={"method": "basic", "max_iter": 2})
    assert res.nonconverged == 4
    assert list(res.nonconverged_reasons.values()) == [4]
    assert "iteration limit" in next(iter(res.nonconverged_reasons))
    assert res.parameters[0].forms["laplace"].n == 0


def test_bad_options_are_refused(truss):
    with pytest.raises(InputError, match="replicates"):
        _run(truss, 1, seed=0, executor="serial")
    with pytest.raises(InputError, match="fixed"):
        _run(truss, 4, seed=0, executor="serial", update_options={"fixed": ["E1"]})
    with pytest.raises(InputError, match="executor"):
        _run(truss, 4, seed=0, executor=3)


def test_summarize_on_handmade_outcomes():
    from bayesupdate.experiments.montecarlo import ReplicateOutcome

    rng = np.random.default_rng(0)
    outs = []
    for i in range(400):
        e = np.array([rng.normal(1.0, 0.1)])
        cov = {f: np.array([[0.01]]) for f in FORMS}
        outs.append(ReplicateOutcome(i, e, cov, True, "converged"))
    s = summarize(["a"], np.array([1.0]), outs)[0]
    lap = s.forms["laplace"]
    assert abs(lap.coverage_95 - 0.95) < 3 * lap.coverage_95_se
    assert abs(lap.std_ratio - 1) < 3 * np.sqrt(1 / (2 * 399))


# ------------------------------------------------------------------- CLI
def _parser():
    parser = argparse.ArgumentParser(prog="bayesupdate")
    add_subcommands(parser.add_subparsers(dest="command", required=True))
    return parser


@pytest.fixture(scope="module")
def case_dir(tmp_path_factory, truss):
    from bayesupdate.cli import main

    path = tmp_path_factory.mktemp("cases") / "truss"
    assert main(["export-case", "planar-truss", str(path), "--truth", "E1=0.6", "E2=1.4",
                 "--sigma-omega", str(SIGMA_OMEGA), "--expected-mac", str(EMAC),
                 "--quiet"]) == 0
    return path


def test_cli_simulate_writes_replicates(case_dir, tmp_path):
    out = tmp_path / "sims"
    args = _parser().parse_args(["simulate", str(case_dir), "--replicates", "3",
                                 "--sigma-omega", "0.3", "--expected-mac", "0.998",
                                 "--seed", "4", "--truth", "E1=0.7", "--second-estimator",
                                 "--out", str(out), "--quiet"])
    assert args.func(args) == 0
    files = sorted(p.name for p in out.iterdir())
    assert files == ["test_000.json", "test_001.json", "test_002.json"]
    case = read_matrix_case(case_dir)
    t1 = read_test_json(out / "test_001.json")
    np.testing.assert_array_equal(t1.dofs, case.test.dofs)
    assert t1.n_modes == case.test.n_modes
    # one rule with montecarlo: the truth export-case recorded, --truth overriding E1
    assert t1.meta["truth"] == {"E1": 0.7, "E2": 1.4}
    assert t1.sigma_omega == 0.3 and t1.expected_mac == 0.998
    assert "frequencies_hz_estimator2" in t1.meta
    ref = simulate(case.model, case.test.dofs, case.test.n_modes, truth={"E1": 0.7, "E2": 1.4},
                   sigma_omega=0.3, expected_mac=0.998, second_estimator=True,
                   rng=np.random.default_rng(replicate_seeds(4, 3)[1]))[0]
    np.testing.assert_array_equal(t1.frequencies_hz, ref.frequencies_hz)
    np.testing.assert_array_equal(t1.shapes, ref.shapes)


def test_cli_montecarlo_round_trip(case_dir, tmp_path):
    out = tmp_path / "mc"
    args = _parser().parse_args(["montecarlo", str(case_dir), "--replicates", "8",
                                 "--seed", "2", "--out", str(out), "--workers", "1",
                                 "--quiet"])
    assert args.func(args) == 0
    doc = json.loads((out / "coverage.json").read_text())
    assert doc["replicates"] == 8
    assert [p["name"] for p in doc["parameters"]] == ["E1", "E2"]
    assert doc["parameters"][0]["truth"] == 0.6
    assert doc["settings"]["sigma_omega"] == SIGMA_OMEGA  # taken from the case
    for name in ("estimates.png", "coverage.png"):
        assert (out / name).stat().st_size > 1000
    # the same numbers as the library call with the case's data
    case = read_matrix_case(case_dir)
    res = run_montecarlo(case.model, TRUTH, case.test.dofs, 5, replicates=8,
                         sigma_omega=SIGMA_OMEGA, expected_mac=EMAC, seed=2,
                         executor="serial", progress=False,
                         update_options={"method": "constrained", "weighting": "flexibility"})
    assert doc["parameters"][1]["mean_estimate"] == res.parameters[1].mean_estimate


def test_cli_montecarlo_needs_a_truth(truss, tmp_path):
    pm, dofs = truss
    test = simulate(pm, dofs, 5, truth=TRUTH, sigma_omega=SIGMA_OMEGA, expected_mac=EMAC,
                    rng=np.random.default_rng(0))[0]
    test.meta.pop("truth")
    case = write_matrix_case(tmp_path / "notruth", pm, test)
    args = _parser().parse_args(["montecarlo", str(case), "--replicates", "4",
                                 "--out", str(tmp_path / "o"), "--workers", "1", "--quiet"])
    with pytest.raises(InputError, match="--truth"):
        args.func(args)
    assert not (tmp_path / "o").exists()


def test_cli_bad_input_is_an_input_error(case_dir, tmp_path):
    for argv, match in (
        (["simulate", str(case_dir), "--replicates", "2", "--truth", "E9=1",
          "--out", str(tmp_path / "a")], "unknown parameters"),
        (["simulate", str(case_dir), "--replicates", "2", "--expected-mac", "1.5",
          "--out", str(tmp_path / "a")], "expected-mac"),
        (["montecarlo", str(case_dir), "--replicates", "1", "--workers", "1",
          "--out", str(tmp_path / "b")], "replicates"),
        (["montecarlo", str(tmp_path / "missing"), "--replicates", "3",
          "--out", str(tmp_path / "b")], "not found"),
    ):
        args = _parser().parse_args(argv + ["--quiet"])
        with pytest.raises(InputError, match=match):
            args.func(args)
