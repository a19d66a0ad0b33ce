"""Stretch move against the Laplace-informed scheme on the full LADDER posterior, side by side.

The case is the shipped ``bayesupdate/data/ladder.toml`` as ``bayesupdate sample``
poses it: its three stages are run, and the density sampled is that of the last
stage on the full model (K_θx, K_θy, K_θz, I1, I2, J on modes 1–12, K_uy held,
the Appendix noise), ``residual`` with Q_i held at the estimate (the command's
default) or, with ``--likelihood modal``, the eigen-solution likelihood.

Schemes (:func:`bayesupdate.sampling.sample.sample`):

``before``
    emcee's stretch move in p, 4 n_p walkers, started from the Laplace
    approximation (the sampler before issue 15), run for ``--before-steps``
    steps (it does not reach 50 τ in any affordable time: its τ is then a lower
    bound);
``stretch-log``
    the stretch move in log p (``--variants``);
``gauss-log``
    the Laplace GaussianMove alone in log p (``--variants``);
``after``
    the default scheme (GaussianMove (2.38²/d) Σ_z, DEMove, snooker move, in
    log p), max(2 n_p, 12) walkers, run until converged: ≥ 50 τ, every split
    R̂ ≤ 1.01, every bulk ESS ≥ 1000.

Printed per scheme: walkers, steps, CPU seconds (``time.process_time``, this
process, one BLAS thread), acceptance, τ per parameter (the larger of the
estimates in the sampled coordinates and in p), min bulk ESS, min ESS per
CPU-second, max R̂, and whether the criteria are met.

Usage::

    python benchmarks/bench_sampler.py                      # before vs after, residual
    python benchmarks/bench_sampler.py --likelihood modal   # the modal density
    python benchmarks/bench_sampler.py --variants           # also stretch-log, gauss-log
    python benchmarks/bench_sampler.py --before-steps 400   # a shorter stretch run
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bayesupdate.cli.sample import _start_method, final_stage  # noqa: E402
from bayesupdate.io.casefile import load_case_any  # noqa: E402
from bayesupdate.kernel.residual import ResidualProblem  # noqa: E402
from bayesupdate.sampling.laplace import laplace_approximation  # noqa: E402
from bayesupdate.sampling.likelihood import LogPosterior  # noqa: E402
from bayesupdate.sampling.sample import laplace_moves, sample  # noqa: E402

CASE = Path(__file__).resolve().parents[1] / "bayesupdate" / "data" / "ladder.toml"


def setup(case=CASE, likelihood: str = "residual"):
    """The density ``bayesupdate sample CASE`` samples, with its Laplace approximation.

    As the command: the modal density starts from the constrained estimate
    (the same objective, DESIGN §4c), a residual density from the case's own
    (the paper's) estimate, whose Laplace approximation is Eq. 36.
    """
    spec = load_case_any(case)
    spec = spec.with_solver(method=_start_method(spec, likelihood))
    t0 = time.process_time()  # the staged updates, then the last stage's
    model, test, note, held, run_update = final_stage(spec)
    problem = ResidualProblem(model, test, weighting=spec.stages[-1].solver.weighting)
    res = run_update(problem)
    t_update = time.process_time() - t0
    mean, cov, form, _ = laplace_approximation(res)
    opts = {"q": "map", "q_at": mean} if likelihood != "modal" else {}
    return LogPosterior(problem, likelihood, **opts), mean, cov, note, t_update


def run_scheme(name, logpost, mean, cov, *, seed=1, before_steps=1500, refine=False):
    """One scheme of the module docstring; returns its SampleResult."""
    n_p = mean.size
    common = dict(start_mean=mean, start_cov=cov, seed=seed, progress=False,
                  refine_start=refine)
    if name == "before":
        return sample(logpost, walkers=4 * n_p, steps=before_steps, moves="stretch",
                      transform="none", **common)
    if name == "stretch-log":
        return sample(logpost, walkers=4 * n_p, steps=before_steps, moves="stretch", **common)
    walkers = max(2 * n_p, 12)
    if name == "gauss-log":
        from bayesupdate.sampling.likelihood import LogTransform

        zbar, cov_z = LogTransform(logpost.positive).gaussian_to_z(mean, cov)
        return sample(logpost, walkers=walkers, steps=before_steps,
                      moves=laplace_moves(cov_z, (1.0, 0.0, 0.0)), **common)
    if name == "after":
        return sample(logpost, walkers=walkers, steps=1000, max_steps=100000, max_rhat=1.01,
                      min_ess=1000, **common)
    raise ValueError(name)


def table(rows) -> str:
    """The side-by-side table of (name, SampleResult) rows."""
    head = (f"{'scheme':<12}{'walkers':>8}{'steps':>7}{'CPU-s':>8}{'accept':>7}"
            f"{'max tau':>8}{'min ESS':>8}{'ESS/CPU-s':>10}{'max Rhat':>9}  criteria met")
    lines = [head, "-" * len(head)]
    for name, r in rows:
        lines.append(f"{name:<12}{r.n_walkers:>8}{r.n_steps:>7}{r.cpu_time:>8.0f}"
                     f"{np.mean(r.acceptance_fraction):>7.3f}{np.max(r.tau):>8.1f}"
                     f"{np.min(r.ess):>8.0f}{np.min(r.ess_per_cpu_second):>10.2f}"
                     f"{np.max(r.rhat):>9.4f}  {'yes' if r.converged else 'no'}")
    names = rows[0][1].names
    lines.append("")
    lines.append(f"{'tau (steps)':<12}" + "".join(f"{n:>9}" for n in names))
    for name, r in rows:
        lines.append(f"{name:<12}" + "".join(f"{t:>9.1f}" for t in r.tau))
    lines.append(f"{'ESS/CPU-s':<12}" + "".join(f"{n:>9}" for n in names))
    for name, r in rows:
        lines.append(f"{name:<12}" + "".join(f"{e:>9.2f}" for e in r.ess_per_cpu_second))
    return "\n".join(lines)


def main(argv=None) -> dict:
    """Run the comparison; returns ``{scheme: SampleResult}``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--likelihood", choices=("residual", "modal"), default="residual")
    ap.add_argument("--before-steps", type=int, default=1500)
    ap.add_argument("--variants", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--schemes", default=None,
                    help="comma-separated subset of before,stretch-log,gauss-log,after")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (CPU times "
          "are per process; a loaded machine still slows them)")
    logpost, mean, cov, note, t_update = setup(likelihood=args.likelihood)
    print(f"LADDER, {args.likelihood} density: {note}; update {t_update:.1f} CPU-s")
    refine = args.likelihood == "modal"
    names = ["before"] + (["stretch-log", "gauss-log"] if args.variants else []) + ["after"]
    if args.schemes:
        names = [n.strip() for n in args.schemes.split(",") if n.strip()]
    rows = []
    for name in names:
        failed = logpost.n_failed
        r = run_scheme(name, logpost, mean, cov, seed=args.seed,
                       before_steps=args.before_steps, refine=refine)
        print(f"  {name}: {r.reason} ({r.cpu_time:.0f} CPU-s; start: {r.scheme['start']}; "
              f"{logpost.n_failed - failed} failed evaluations)", flush=True)
        rows.append((name, r))
    print()
    print(table(rows))
    print()
    print(moments(rows, mean, cov))
    return dict(rows)


def moments(rows, mean, cov) -> str:
    """Posterior mean and std of each scheme (± Monte Carlo error, σ/√ESS) beside the Laplace."""
    names = rows[0][1].names
    sd = np.sqrt(np.diag(cov))
    lines = [f"{'':<12}" + "".join(f"{n:>22}" for n in names),
             f"{'Laplace':<12}" + "".join(f"{m:>12.5g} ±{s:<9.3g}" for m, s in zip(mean, sd))]
    for name, r in rows:
        s = r.samples()
        m, st = s.mean(axis=0), s.std(axis=0, ddof=1)
        lines.append(f"{name:<12}" + "".join(f"{a:>12.5g} ±{b:<9.3g}" for a, b in zip(m, st)))
        lines.append(f"{'  (MC err)':<12}" + "".join(
            f"{e:>12.2g} ±{f:<9.2g}" for e, f in zip(st / np.sqrt(r.ess),
                                                     st / np.sqrt(2 * r.ess))))
    return "\n".join(lines)


if __name__ == "__main__":
    main()
