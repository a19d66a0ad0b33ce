"""The ``sample`` command (bayesupdate.cli.sample) on a matrix case of the planar truss.

The case is the planar truss exported with the Appendix noise (σ_ω = 0.3376 rad/s,
E[MAC] = 0.999) at E1 = 0.6, E2 = 1.4; runs are short (a few hundred steps of
8 walkers), so the checks are about the files, the resume and the input
checks, plus one loose statistical check with its reason.
"""

from __future__ import annotations

import argparse
import json
import shutil

import emcee
import numpy as np
import pytest

from bayesupdate.cli import build_parser, main
from bayesupdate.cli.sample import CHAIN, MANIFEST, PRODUCTS, add_subcommands
from bayesupdate.errors import InputError
from bayesupdate.estimate.update import update
from bayesupdate.io.casefile import load_case_any
from tests.truss_case import export_truss_case

PARAM_KEYS = {"name", "laplace_mean", "laplace_std", "mcmc_mean", "mcmc_std", "mcmc_q025",
              "mcmc_q975", "rhat", "ess"}


def run(argv: list[str]) -> int:
    """Parse ``argv`` with a parser holding only ``sample`` and run it in this process."""
    ap = argparse.ArgumentParser(prog="bayesupdate")
    add_subcommands(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(argv)
    return args.func(args)


def sample_args(case, out, steps, *extra, walkers=8, seed=3, likelihood="residual"):
    """The command line of a short run; ``likelihood=None``: the default density."""
    chosen = ["--likelihood", likelihood] if likelihood else []
    return ["sample", str(case), "--out", str(out), "--walkers", str(walkers),
            "--steps", str(steps), "--seed", str(seed), *chosen, "--quiet", *extra]


def chain_of(out) -> np.ndarray:
    return emcee.backends.HDFBackend(str(out / CHAIN), read_only=True).get_chain()


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    path = tmp_path_factory.mktemp("sample_cli") / "truss"
    return export_truss_case(path, sigma_omega="0.3376", expected_mac="0.999")


def test_writes_the_three_products_with_the_laplace_approximation(case, tmp_path, capsys):
    from bayesupdate.sampling.arviz_compat import group, read_netcdf

    out = tmp_path / "out"
    rc = run(sample_args(case, out, 300)[:-1])  # not quiet: the table is printed
    assert rc in (0, 1)  # 1: written but shorter than 50 tau
    captured = capsys.readouterr()
    text = captured.out
    assert "Laplace (Eq. 36) vs MCMC (residual likelihood, q = map" in text
    assert "E1" in text and "E2" in text
    for name in (*PRODUCTS, CHAIN, MANIFEST):
        assert (out / name).exists(), name
    assert (out / "figures" / "pairs.png").is_file()  # one figures/ folder for every command
    doc = json.loads((out / "comparison.json").read_text())
    assert [p["name"] for p in doc["parameters"]] == ["E1", "E2"]
    for p in doc["parameters"]:
        assert PARAM_KEYS <= set(p)
    assert len(doc["tau"]) == 2 and isinstance(doc["converged"], bool)
    assert doc["converged"] == (rc == 0)
    assert (doc["likelihood"], doc["q"], doc["logdet_q"]) == ("residual", "map", False)
    assert doc["laplace_covariance"] == "eq36" and doc["n_steps"] == 300
    assert doc["truth"] == {"E1": 0.6, "E2": 1.4}
    # a known truth outside the MCMC 95 % interval is listed and flagged on stderr
    missed = [p["name"] for p in doc["parameters"]
              if not p["mcmc_q025"] <= doc["truth"][p["name"]] <= p["mcmc_q975"]]
    assert doc["truth_outside_mcmc_95"] == missed
    assert ("miss the truth" in captured.err) == bool(missed)

    # the Laplace approximation is the paper's estimate with the Eq. 36 covariance (a residual
    # density starts from the paper's estimator; the modal one from the default, constrained)
    spec = load_case_any(case)
    res = update(spec.model, spec.test, **{**spec.solver.as_kwargs(), "method": "gauss-newton"})
    lap_mean = [p["laplace_mean"] for p in doc["parameters"]]
    lap_std = [p["laplace_std"] for p in doc["parameters"]]
    np.testing.assert_allclose(lap_mean, res.estimate, rtol=1e-12)
    np.testing.assert_allclose(lap_std, res.std, rtol=1e-12)
    # the sampled density (Q_i held at the MAP) is the one whose Laplace approximation is
    # Eq. 36, nearly Gaussian at the Appendix noise: its mean lies within 0.5 Laplace std
    # (about 3.5 Monte Carlo errors at the ESS ~ 50 of this short run)
    for p in doc["parameters"]:
        assert abs(p["mcmc_mean"] - p["laplace_mean"]) < 0.5 * p["laplace_std"], p

    idata = read_netcdf(out / "posterior.nc")
    np.testing.assert_allclose(group(idata, "laplace")["mean"].values, lap_mean)
    posterior = group(idata, "posterior")
    assert posterior["E1"].shape == (8, doc["n_steps"] - doc["burn_in"])
    assert posterior.attrs["logpost_q"] == "map"


def test_resume_reaches_the_total_and_keeps_the_first_steps(case, tmp_path):
    out = tmp_path / "out"
    run(sample_args(case, out, 40))
    first = chain_of(out)
    assert first.shape == (40, 8, 2)
    run(sample_args(case, out, 90, "--resume"))
    resumed = chain_of(out)
    assert resumed.shape == (90, 8, 2)
    np.testing.assert_array_equal(resumed[:40], first)
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["n_steps"] == 90 and doc["resumed_from"] == 40
    # the continuation is the chain an uninterrupted run with the same seed produces
    whole = tmp_path / "whole"
    run(sample_args(case, whole, 90))
    np.testing.assert_array_equal(chain_of(whole), resumed)


def test_an_existing_chain_is_neither_overwritten_nor_resumed_with_other_settings(case,
                                                                                   tmp_path):
    out = tmp_path / "out"
    run(sample_args(case, out, 20))
    before = chain_of(out)
    with pytest.raises(InputError, match="already holds 20 steps"):
        run(sample_args(case, out, 20))
    with pytest.raises(InputError, match="--walkers"):
        run(sample_args(case, out, 40, "--resume", walkers=10))
    with pytest.raises(InputError, match="--likelihood"):
        run(sample_args(case, out, 40, "--resume", likelihood="residual-marginal"))
    np.testing.assert_array_equal(chain_of(out), before)
    with pytest.raises(InputError, match="no steps to continue"):
        run(sample_args(case, tmp_path / "fresh", 20, "--resume"))


def test_resume_refuses_a_chain_of_another_case(case, tmp_path):
    # issue 30: resuming with another case (same seed and walkers) appended 71 steps of
    # the other posterior to the old chain; the manifest's digest of K, M, prior and test
    # data now refuses it, and the chain is left as it was
    out = tmp_path / "out"
    run(sample_args(case, out, 20))
    before = chain_of(out)
    other = export_truss_case(tmp_path / "other", ("E1=0.7", "E2=1.3"), sigma_omega="0.3376",
                              expected_mac="0.999")
    with pytest.raises(InputError, match="model, prior or test data differ") as info:
        run(sample_args(other, out, 40, "--resume"))
    assert "\n" not in str(info.value)
    np.testing.assert_array_equal(chain_of(out), before)


def test_bad_input_raises_input_error_and_writes_nothing(case, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(InputError, match="not found"):
        run(sample_args(tmp_path / "missing", out, 20))
    with pytest.raises(InputError, match="--steps 0"):
        run(sample_args(case, out, 0))
    with pytest.raises(InputError, match="at least 2 n_p = 4"):
        run(sample_args(case, out, 20, walkers=3))
    with pytest.raises(InputError, match="--logdet-q needs --q eq34"):
        run(sample_args(case, out, 20, "--logdet-q"))
    with pytest.raises(InputError, match="residual likelihoods"):
        run(sample_args(case, out, 20, "--q", "map", likelihood="modal"))
    # the modal likelihood needs the frequency noise, which a case with E[MAC] alone lacks
    # (test data without any noise model get the Appendix's, sigma_omega included)
    clean = tmp_path / "clean"
    export_truss_case(clean, (), expected_mac="0.999")
    with pytest.raises(InputError, match="sigma_omega"):
        run(sample_args(clean, out, 20, likelihood="modal"))
    assert not out.exists()


def test_modal_and_eq34_options_are_recorded(case, tmp_path):
    out = tmp_path / "modal"
    run(sample_args(case, out, 30, likelihood="modal"))
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["likelihood"] == "modal" and doc["q"] is None
    assert doc["logpost"]["kind"] == "modal"
    out = tmp_path / "eq34"
    run(sample_args(case, out, 30, "--q", "eq34", "--logdet-q"))
    doc = json.loads((out / "comparison.json").read_text())
    assert (doc["q"], doc["logdet_q"]) == ("eq34", True)
    assert doc["logpost"]["logdet_q"] == "True"
    assert json.loads((out / MANIFEST).read_text())["q_at"] is None


def test_default_density_is_modal_with_sigma_omega_else_residual(case, tmp_path, capsys):
    """Without --likelihood: the modal posterior when σ_ω is given (issue 16)."""
    out = tmp_path / "auto"
    run(sample_args(case, out, 20, likelihood=None))
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["likelihood"] == "modal" and doc["logpost"]["kind"] == "modal"
    assert json.loads((out / MANIFEST).read_text())["likelihood"] == "modal"
    # the resume finds the same default
    run(sample_args(case, out, 30, "--resume", likelihood=None))
    assert json.loads((out / "comparison.json").read_text())["n_steps"] == 30
    # --q alone asks for a residual density
    out = tmp_path / "q"
    run(sample_args(case, out, 20, "--q", "eq34", likelihood=None))
    assert json.loads((out / "comparison.json").read_text())["likelihood"] == "residual"
    # E[MAC] without sigma_omega: the residual density, with a note saying why
    shutil.copytree(case, tmp_path / "truss")
    toml = tmp_path / "mac_only.toml"
    toml.write_text('matrices = "truss"\nsigma_omega = 0.0\n')
    out = tmp_path / "mac"
    capsys.readouterr()
    run(sample_args(toml, out, 20, likelihood=None)[:-1])
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["likelihood"] == "residual"
    assert "no sigma_omega" in capsys.readouterr().err


def test_workers_give_the_serial_chain(case, tmp_path):
    run(sample_args(case, tmp_path / "serial", 25))
    run(sample_args(case, tmp_path / "pool", 25, "--workers", "2"))
    np.testing.assert_array_equal(chain_of(tmp_path / "pool"), chain_of(tmp_path / "serial"))


def test_toml_case_uses_its_solver_options(case, tmp_path):
    shutil.copytree(case, tmp_path / "truss")
    toml = tmp_path / "truss.toml"
    toml.write_text('matrices = "truss"\n[solver]\nweighting = "identity"\n')
    out = tmp_path / "out"
    run(sample_args(toml, out, 20))
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["weighting"] == "identity"
    spec = load_case_any(toml)
    res = update(spec.model, spec.test, **{**spec.solver.as_kwargs(), "method": "gauss-newton"})
    np.testing.assert_allclose([p["laplace_mean"] for p in doc["parameters"]], res.estimate,
                               rtol=1e-12)


def test_wired_command_line_exits_2_with_one_line(case, tmp_path, capsys):
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    if "sample" not in sub.choices:
        pytest.skip("sample is not yet wired into bayesupdate.cli")
    assert main(sample_args(case, tmp_path / "o", 0)) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--steps 0" in err
    assert not (tmp_path / "o").exists()


def test_a_case_asking_for_perfect_data_is_refused_in_one_line(tmp_path):
    """Perfect data (sigma_omega = 0, no E[MAC]): Q_i = I, an improper density (issue 13).

    Test data that merely give no noise model get the Appendix's (issue 31); a case
    file's ``sigma_omega = 0`` asks for perfect data.
    """
    export_truss_case(tmp_path / "clean", ())
    clean = tmp_path / "perfect.toml"
    clean.write_text('matrices = "clean"\nsigma_omega = 0\n')
    out = tmp_path / "out"
    with pytest.raises(InputError, match="needs a noise model") as err:
        run(sample_args(clean, out, 20))
    assert "\n" not in str(err.value) and "max_steps" not in str(err.value)
    assert not out.exists()


def test_weighting_option_overrides_the_case(case, tmp_path):
    out = tmp_path / "w"
    run(sample_args(case, out, 20, "--weighting", "identity"))
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["weighting"] == "identity" and doc["logpost"]["weighting"] == "identity"
    spec = load_case_any(case)
    res = update(spec.model, spec.test, **{**spec.solver.as_kwargs(), "weighting": "identity",
                                           "method": "gauss-newton"})
    np.testing.assert_allclose([p["laplace_mean"] for p in doc["parameters"]], res.estimate,
                               rtol=1e-12)
    with pytest.raises(InputError, match="--weighting"):
        run(sample_args(case, out, 40, "--resume"))  # the chain was sampled with identity


def _default_run(case, tmp_path, capsys, max_rhat, min_ess):
    out = tmp_path / "auto"
    rc = run(["sample", str(case), "--out", str(out), "--min-ess", str(min_ess), "--max-rhat",
              str(max_rhat)])
    text = capsys.readouterr().out
    doc = json.loads((out / "comparison.json").read_text())
    assert rc == 0 and doc["converged"], doc["reason"]
    assert doc["walkers"] == 12 and doc["sampler"]["moves"] == "laplace"
    assert doc["n_steps"] >= 50 * max(doc["tau"])
    assert all(p["rhat"] <= max_rhat and p["ess"] >= min_ess for p in doc["parameters"])
    assert "ESS per CPU-second" in text and "max_steps" not in text


@pytest.mark.slow
def test_default_run_goes_on_until_the_criteria_are_met(case, tmp_path, capsys):
    """No --steps: extended until 50 tau and the R-hat/ESS targets (reduced targets, ~1 min)."""
    _default_run(case, tmp_path, capsys, 1.05, 200)


@pytest.mark.slow
def test_default_run_meets_the_default_criteria(case, tmp_path, capsys):
    _default_run(case, tmp_path, capsys, 1.01, 1000)


def test_short_run_advises_an_existing_option(case, tmp_path, capsys):
    out = tmp_path / "short"
    assert run(sample_args(case, out, 30)[:-1]) == 1
    text = capsys.readouterr().out
    assert "--resume and --steps" in text and "max_steps" not in text


def test_staged_case_samples_its_last_stage(case, tmp_path, capsys):
    shutil.copytree(case, tmp_path / "truss")
    toml = tmp_path / "staged.toml"
    toml.write_text('matrices = "truss"\n'
                    '[[stage]]\nparameters = ["E1", "E2"]\nmodes = [1, 2, 3]\n'
                    '[[stage]]\nparameters = ["E2"]\nmodes = [1, 2, 3, 4, 5]\n')
    out = tmp_path / "out"
    run(sample_args(toml, out, 20))
    assert "last stage" in capsys.readouterr().err
    doc = json.loads((out / "comparison.json").read_text())
    assert [p["name"] for p in doc["parameters"]] == ["E2"]
    assert set(doc["held"]) == {"E1"}
