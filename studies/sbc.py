"""Simulation-based calibration of the default estimator's Laplace posterior (Talts et al. 2018).

Per replicate: the truth is drawn from the prior (normal or lognormal, ``--prior``), test
data from the truth with Appendix noise (A1, A2), and the default (constrained)
estimator is run from the prior's center.  With a calibrated posterior the rank of the
truth among posterior draws is uniform; for the Laplace (Gaussian in t, the space the
prior is Gaussian in: ln p where lognormal) the rank among L draws tends, as L grows, to
u_j = Φ((t_true,j − t̂_j) / σ̂_t,j), so u is taken directly (the L → ∞ rank, without the
draws' own noise).  The histogram of u over ``--bins`` bins is compared with the uniform
count by a χ² test (each bin's count is binomial, n/bins expected).

The case: the ``planar-truss`` example (44 DOFs, 7 sensors, 5 modes, moduli E1 and E2),
prior COV 20 %, σ_ω = 0.2 % of the first circular frequency, E[MAC] = 0.999.

``--posterior mcmc`` calibrates ``bayesupdate sample`` instead: its emcee chain of the
default (modal) density from the default estimate, 99 draws thinned over a chain of
effective size ≥ 396, the truth's rank among them (:func:`mcmc_ranks`).

Run ``python studies/sbc.py --replicates 400 --prior lognormal`` to print the histogram and
write ``studies/results/sbc_<posterior>_<prior>.json``.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy import stats

from bayesupdate.estimate.update import update
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.io.outputs import write_json
from bayesupdate.measured import simulate
from bayesupdate.modal import solve_modes

RESULTS = Path(__file__).resolve().parent / "results"
COV = 0.2


def truss(prior: str):
    """The planar truss with E1, E2 under a ``prior`` of COV :data:`COV`, and its sensors."""
    pm = example("planar-truss").assemble()
    pm = pm.with_parameters([replace(q, prior_cov=COV, prior=prior) for q in pm.parameters])
    return pm, pm.dofs.indices(measured_dofs("planar-truss"))


def replicates(prior: str, seed: int):
    """Endless SBC draws on the truss: ``(model, t_true, test, fit, rng)``, fit the default's.

    The truth is drawn from the prior (in t), redrawn below 0.2 (a normal prior's far
    tail is not a structure); the test carries A1/A2 noise; draws whose default
    estimate does not converge are skipped.
    """
    pm, dofs = truss(prior)
    p0 = pm.prior
    f1 = solve_modes(pm.stiffness(), pm.mass(), 1).frequencies_hz[0]
    sigma = 0.002 * 2 * np.pi * f1
    rng = np.random.default_rng(seed)
    while True:
        t_true = p0.center + p0.std * rng.standard_normal(pm.n_params)
        truth = p0.to_p(t_true)
        if np.any(truth < 0.2):
            continue
        test = simulate(pm, dofs, 5, truth=truth, sigma_omega=sigma, expected_mac=0.999,
                        rng=rng)[0]
        res = update(pm, test)
        if res.converged:
            yield pm, t_true, test, res, rng


def ranks(n: int, prior: str = "normal", seed: int = 0) -> np.ndarray:
    """u = Φ((t_true − t̂)/σ̂_t) per replicate and parameter, shape (n_converged, n_p)."""
    out = []
    for pm, t_true, _, res, _ in replicates(prior, seed):
        sd = np.sqrt(np.diag(res.covariance_t))
        out.append(stats.norm.cdf((t_true - pm.prior.to_t(res.estimate)) / sd))
        if len(out) == n:
            return np.array(out)


def mcmc_ranks(n: int, prior: str = "normal", seed: int = 0, draws: int = 99,
               walkers: int = 12) -> np.ndarray:
    """SBC of ``bayesupdate sample``'s default density (modal), by its own emcee chain.

    Per replicate the default estimate starts the chain (as ``sample`` does); the
    chain runs until its effective sample size is at least 4 ``draws``, and
    ``draws`` draws evenly spaced over it are kept; the truth's rank among them,
    r ∈ {0, …, draws}, gives u = (r + ½) / (draws + 1).  With ``draws + 1`` a
    multiple of the bins the histogram of u is uniform under calibration (Talts et
    al. 2018, Alg. 1).

    Returns
    -------
    ndarray, shape (n, n_p)
    """
    from bayesupdate.kernel.residual import ResidualProblem
    from bayesupdate.sampling.likelihood import LogPosterior
    from bayesupdate.sampling.sample import sample

    out = []
    for pm, t_true, test, res, rng in replicates(prior, seed):
        lp = LogPosterior(ResidualProblem(pm, test), "modal")
        chain = sample(lp, start_mean=res.estimate, start_cov=res.covariance, walkers=walkers,
                       steps=10 * draws + 60, max_steps=20000, seed=int(rng.integers(2**31)),
                       progress=False, min_ess=4.0 * draws)
        s = chain.samples()  # burn-in dropped, (n_draws, n_p)
        kept = s[::max(1, s.shape[0] // draws)][-draws:]
        rank = np.sum(pm.prior.to_t(kept) < t_true[None, :], axis=0)
        out.append((rank + 0.5) / (draws + 1))
        if len(out) == n:
            return np.array(out)


def uniformity(u: np.ndarray, bins: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Histogram counts (bins, n_p) of u and the χ² p-value of uniformity per parameter."""
    counts = np.array([np.histogram(u[:, j], bins=bins, range=(0.0, 1.0))[0]
                       for j in range(u.shape[1])]).T
    expected = u.shape[0] / bins
    chi2 = np.sum((counts - expected) ** 2 / expected, axis=0)
    return counts, stats.chi2.sf(chi2, bins - 1)


def main() -> None:
    """Print the rank histogram and its uniformity test; write the results file."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicates", type=int, default=400)
    ap.add_argument("--prior", choices=("normal", "lognormal"), default="lognormal")
    ap.add_argument("--bins", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--posterior", choices=("laplace", "mcmc"), default="laplace",
                    help="the default estimator's Laplace, or sample's emcee chain of the "
                         "default (modal) density, 99 thinned draws a replicate")
    args = ap.parse_args()
    if args.posterior == "mcmc":
        u = mcmc_ranks(args.replicates, args.prior, args.seed)
    else:
        u = ranks(args.replicates, args.prior, args.seed)
    counts, p = uniformity(u, args.bins)
    print(f"SBC ({args.posterior}), planar truss, {args.prior} prior COV {COV:.0%}, "
          f"{len(u)} replicates")
    print("bin    " + "  ".join(f"{j:>5s}" for j in ("E1", "E2")))
    for b, row in enumerate(counts):
        cells = "  ".join(f"{c:5d}" for c in row)
        print(f"{b / args.bins:.1f}-{(b + 1) / args.bins:.1f} {cells}")
    print("chi-square p of uniformity: " + ", ".join(f"{v:.3f}" for v in p))
    write_json(RESULTS / f"sbc_{args.posterior}_{args.prior}.json",
               {"posterior": args.posterior, "prior": args.prior, "cov": COV,
                "replicates": len(u), "bins": args.bins,
                "counts": counts.tolist(), "p_uniform": p.tolist(),
                "mean_u": u.mean(axis=0).tolist()})


if __name__ == "__main__":
    main()
