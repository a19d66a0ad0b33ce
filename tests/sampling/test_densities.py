"""The density registry: a density registered from outside the package is used like a built-in."""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.cli import build_parser
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.sampling.densities import Density, density_class, density_names, register_density
from bayesupdate.sampling.likelihood import LogPosterior
from tests.sampling.test_likelihood import chain_model, chain_test


@register_density("toy-gaussian")
class ToyGaussian(Density):
    """−2 log π = Σ ((p − c)/s)², an independent Gaussian around c."""

    def __init__(self, problem, *, centre=1.0, scale=0.1):
        self.centre, self.scale = float(centre), float(scale)

    def terms(self, p):
        return {"toy": float(np.sum(((p - self.centre) / self.scale) ** 2))}

    def describe(self):
        return {"centre": str(self.centre)}


def test_registered_density_is_a_log_posterior(rng):
    pm, test = chain_model(), chain_test(rng)
    lp = LogPosterior(ResidualProblem(pm, test, weighting="identity"), "toy-gaussian",
                      centre=1.1)
    p = np.array([1.0, 1.2])
    prior = lp.prior.penalty(p)
    assert lp(p) == pytest.approx(-0.5 * (prior + 2 * (0.1 / 0.1) ** 2), rel=1e-12)
    assert lp.terms(p)["toy"] == pytest.approx(2.0, rel=1e-12)
    assert lp(np.array([-1.0, 1.0])) == -np.inf          # the prior's support still applies
    assert lp.describe()["kind"] == "toy-gaussian" and lp.describe()["centre"] == "1.1"
    assert lp.centre == 1.1                               # the density's attributes
    assert not lp.density.laplace_exact


def test_registry_names_and_refusals():
    assert density_names()[:3] == ("residual", "residual-marginal", "modal")
    assert density_class("toy-gaussian") is ToyGaussian
    with pytest.raises(ValueError, match="unknown log-posterior 'nope'; use one of residual"):
        density_class("nope")
    with pytest.raises(ValueError, match="already registered"):
        register_density("toy-gaussian", type("Other", (Density,), {}))
    with pytest.raises(ValueError, match="--likelihood toy-gaussian"):
        ToyGaussian.sample_options("map", False)
    assert ToyGaussian.sample_options(None, False) == {}
    assert ToyGaussian.start_method(None) is None


def test_the_sample_command_offers_a_registered_density():
    args = build_parser().parse_args(["sample", "case", "--likelihood", "toy-gaussian"])
    assert args.likelihood == "toy-gaussian"
