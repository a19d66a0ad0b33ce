"""``bayesupdate demo --mcmc``: Laplace against MCMC on the LADDER in the report."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from bayesupdate.cli import demo_mcmc
from bayesupdate.cli.demo import add_subcommands, cmd_demo, run_demo
from bayesupdate.cli.demo_mcmc import LadderMcmc, comparison_markdown, mcmc_section
from bayesupdate.errors import InputError
from bayesupdate.sampling.sample import sample


def _toy(rng) -> LadderMcmc:
    """A sampled 2-D Gaussian dressed as a LadderMcmc (a real SampleResult, seconds)."""
    mean = np.array([1.0, 10.0])
    cov = np.array([[0.01, 0.002], [0.002, 0.04]])
    inv = np.linalg.inv(cov)

    def logpost(p):
        d = p - mean
        return float(-0.5 * d @ inv @ d)

    r = sample(logpost, start_mean=mean, start_cov=cov, walkers=8, steps=600,
               seed=int(rng.integers(2**31)), progress=False, transform="none")
    r.names = ["a", "b"]
    return LadderMcmc(["a", "b"], [1.05, 104.0], {"c": 1.0}, mean, cov, mean + 0.1,
                      cov * 0.25, r, True, 1.0)


def test_section_table_and_figure(tmp_path, rng):
    lm = _toy(rng)
    title, text, figures = mcmc_section(lm, tmp_path)
    assert "Laplace against MCMC" in title
    rows = [line for line in text.splitlines() if line.startswith("| a ") or
            line.startswith("| b ")]
    assert len(rows) == 2
    s = lm.result.samples()
    # the table's MCMC mean and std are the samples' (to the printed digits)
    for row, j in zip(rows, range(2)):
        cells = [c.strip() for c in row.strip("|").split("|")]
        m, err = (float(x) for x in cells[2].split("±"))
        assert abs(m - s[:, j].mean()) <= 0.5 * 10 ** np.floor(np.log10(err) - 1) + 1e-12
        assert float(cells[1]) == lm.truth[j]
        # the paper's distance, in MCMC standard deviations
        assert float(cells[8]) == pytest.approx((lm.paper_mean[j] - s[:, j].mean())
                                                / s[:, j].std(ddof=1), abs=0.051)
    assert "held: c = 1" in text and "converged" in text
    (path, caption), = figures
    assert path.is_file() and path.stat().st_size > 10_000 and "truth" in caption


def test_markdown_says_when_not_converged(rng):
    lm = _toy(rng)
    lm.result.converged = False
    assert "NOT converged" in comparison_markdown(lm)


def test_mcmc_ess_option_needs_mcmc():
    parser = argparse.ArgumentParser()
    add_subcommands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["demo", "--mcmc-min-ess", "100"])
    with pytest.raises(InputError, match="only with --mcmc"):
        cmd_demo(args)
    args = parser.parse_args(["demo", "--mcmc", "--mcmc-min-ess", "-1"])
    with pytest.raises(InputError, match="non-negative"):
        cmd_demo(args)


@pytest.mark.slow
def test_run_demo_with_mcmc_adds_the_section(tmp_path, monkeypatch):
    # a short chain (the converged run takes minutes): the wiring, not the numbers
    monkeypatch.setattr(demo_mcmc, "MAX_STEPS", 60)
    path = run_demo(tmp_path / "demo", quiet=True, mcmc=True, mcmc_min_ess=0)
    page = path.read_text()
    assert "Laplace against MCMC" in page and "Marginal densities" in page
    doc = json.loads((tmp_path / "demo" / "result.json").read_text())
    mc = doc["mcmc"]
    assert [p["name"] for p in mc["parameters"]] == ["K_thx", "K_thy", "K_thz", "I1", "I2", "J"]
    assert mc["n_steps"] == 60 and mc["held"] == {"K_uy": 1.0}
    # the Laplace mean is the constrained estimate, the paper's the demo's own stage 3
    assert mc["paper_eq36"]["mean"][1] == pytest.approx(doc["estimate"]["K_thy"], rel=1e-12)
    assert (tmp_path / "demo" / "figures" / "mcmc_marginals.png").is_file()
