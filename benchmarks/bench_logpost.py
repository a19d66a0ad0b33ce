"""Log-posterior evaluations per second (one core) and the wall time of a converged run.

Models: the planar truss (44 DOFs, 7 measured, 5 modes, 2 moduli) and the
ladder frame (288 DOFs, 96 measured, 14 modes, 9 parameters) of
``bayesupdate.fem.examples``, with synthetic data at a known truth and the
Appendix noise (σ_ω² = 0.1140 (rad/s)², E[MAC] = 0.999).  Each density of
``bayesupdate.sampling.likelihood`` is timed over points drawn from the Laplace
approximation at the estimate, W = K⁺ held (the estimator's default).

Targets: ≥ 5,000 evaluations/s for the truss, ≥ 200/s for the ladder, checked
on the density that ``bayesupdate sample`` uses by default (``residual`` with
Q_i held at the estimate, ``q=map``; recomputing Q_i(p) with its log det
shifts the posterior, see ``bayesupdate.sampling.likelihood``), and reported for the
Eq. 34 variant (Q_i(p) recomputed at every p) beside it.

Usage::

    python benchmarks/bench_logpost.py               # rates + a converged truss run
    python benchmarks/bench_logpost.py --quick       # shorter timings
    python benchmarks/bench_logpost.py --profile     # cProfile of the kernel, per model
    python benchmarks/bench_logpost.py --ladder-run  # also a converged ladder run (long)
    python benchmarks/bench_logpost.py --backends auto,dense,condensed   # side by side

Each density is timed for every kernel backend of ``--backends`` in the same
run (default ``auto,dense``: the automatic choice, and the normal-equation
dense projection it replaces where it picks the condensed one).

BLAS is restricted to one thread (environment variables set before numpy is
imported); the machine load is printed, since other processes skew the rates.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import cProfile  # noqa: E402
import io  # noqa: E402
import pstats  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from bayesupdate.estimate.update import update  # noqa: E402
from bayesupdate.fem.examples import example, measured_dofs  # noqa: E402
from bayesupdate.kernel.residual import ResidualProblem  # noqa: E402
from bayesupdate.measured import simulate  # noqa: E402
from bayesupdate.sampling.compare import compare, format_comparison_table  # noqa: E402
from bayesupdate.sampling.likelihood import LogPosterior  # noqa: E402
from bayesupdate.sampling.sample import sample  # noqa: E402

SIGMA_OMEGA = float(np.sqrt(0.1140))  # rad/s (Appendix)
EXPECTED_MAC = 0.999
CASES = {
    # name: (truth multipliers, modes, target evaluations/s)
    "planar-truss": (np.array([0.6, 1.4]), 5, 5000.0),
    "ladder-frame": (np.array([1.5, 0.7, 1.2, 0.8, 1.3, 0.9, 1.02, 0.98, 1.01]), 14, 200.0),
}
DENSITIES = (("residual", {}), ("residual", {"q": "map"}), ("residual-marginal", {}),
             ("modal", {}))


def setup(name: str, weighting: str = "flexibility"):
    """Model, noisy test data, estimate and Laplace covariance of one case."""
    truth, n_modes, target = CASES[name]
    pm = example(name).assemble()
    dofs = pm.dofs.indices(measured_dofs(name))
    test = simulate(pm, dofs, n_modes, truth=truth * pm.initial, sigma_omega=SIGMA_OMEGA,
                    expected_mac=EXPECTED_MAC, rng=2024)[0]
    t0 = time.perf_counter()
    est = update(pm, test, method="gauss-newton", weighting=weighting)
    t_update = time.perf_counter() - t0
    cov = est.covariance if np.all(np.isfinite(est.covariance)) else est.covariance_gn
    problem = ResidualProblem(pm, test, weighting=weighting)
    return pm, test, est, cov, problem, t_update, target


def density(problem, est, kind: str, opts: dict) -> LogPosterior:
    """The log posterior of ``kind`` (``q='map'`` frozen at the estimate)."""
    opts = dict(opts)
    if opts.get("q") == "map":
        opts["q_at"] = est.estimate
    return LogPosterior(problem, kind, **opts)


def rate(lp, points: np.ndarray, seconds: float) -> tuple[float, float, int]:
    """Evaluations per wall-clock and per CPU second of ``lp`` over ``points``.

    The CPU-time rate (``time.process_time``) is what one idle core would give;
    the wall-clock rate is what this machine gave under its current load.
    """
    lp(points[0])
    n = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while True:
        lp(points[n % len(points)])
        n += 1
        dt = time.perf_counter() - t0
        if dt >= seconds and n >= 20:
            return n / dt, n / (time.process_time() - c0), n


def laplace_points(est, cov, n: int, seed: int = 0) -> np.ndarray:
    """Draws of N(p̂, Q̂_p) inside the support."""
    rng = np.random.default_rng(seed)
    P = rng.multivariate_normal(est.estimate, cov, size=4 * n)
    return P[np.all(P > 0, axis=1)][:n]


def profile(lp, points: np.ndarray, n: int, top: int = 14) -> str:
    """cProfile (CPU time) of ``n`` evaluations: the functions with the largest own time."""
    prof = cProfile.Profile(timer=time.process_time)
    prof.enable()
    for k in range(n):
        lp(points[k % len(points)])
    prof.disable()
    out = io.StringIO()
    st = pstats.Stats(prof, stream=out)
    st.sort_stats("tottime").print_stats(top)
    return out.getvalue()


def converged_run(name, lp, est, cov, walkers, steps, max_steps, seed=1, backend_path=None):
    """A run to convergence (50 τ); returns the result and its wall time."""
    t0, c0 = time.perf_counter(), time.process_time()
    res = sample(lp, start_mean=est.estimate, start_cov=cov, walkers=walkers, steps=steps,
                 seed=seed, max_steps=max_steps, progress=False, backend_path=backend_path)
    return res, time.perf_counter() - t0, time.process_time() - c0


def main(argv=None) -> dict:
    """Run the benchmark; returns the figures as a dict."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="about 1 s per timing")
    ap.add_argument("--profile", action="store_true", help="cProfile the kernel per model")
    ap.add_argument("--ladder-run", action="store_true", help="also a converged ladder run")
    ap.add_argument("--backends", default="auto,dense",
                    help="comma-separated kernel backends timed side by side (first: the runs)")
    args = ap.parse_args(argv)
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    seconds = 1.0 if args.quick else 3.0
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores "
          "(rates fall with the load)")
    out: dict = {}
    cases = {}
    for name in CASES:
        pm, test, est, cov, _, t_update, target = setup(name)
        print(f"\n== {name}: {pm.n_dof} DOFs, {test.n_meas} measured, {test.n_modes} modes, "
              f"{pm.n_params} parameters; update {t_update:.2f} s ({est.reason})")
        points = laplace_points(est, cov, 64)
        problems = {b: ResidualProblem(pm, test, weighting="flexibility", backend=b)
                    for b in backends}
        problem = problems[backends[0]]
        cases[name] = (pm, test, est, cov, problem)
        out[name] = {}
        for b, prob in problems.items():
            used = ("condensed" if prob.uses_condensed(est.estimate)
                    else "dense" if prob.dense else "sparse")
            print(f"  backend {b!r} (projection: {used}); load average "
                  f"{os.getloadavg()[0]:.2f}")
            for kind, opts in DENSITIES:
                lp = density(prob, est, kind, opts)
                r_wall, r, n = rate(lp, points, seconds)
                label = kind + (" q=map" if opts.get("q") == "map" else "")
                tag = ""
                if kind == "residual" and b == backends[0]:
                    which = "default density" if opts.get("q") == "map" else "Eq. 34 variant"
                    tag = (f"  target {target:.0f}/s ({which}): "
                           f"{'met' if r >= target else 'MISSED'}")
                print(f"    {label:<22} {r:9.0f} evaluations/CPU-s ({1e3 / r:8.3f} ms; wall "
                      f"{r_wall:7.0f}/s, n = {n}){tag}")
                out[name][label if b == backends[0] else f"{label} [{b}]"] = r
        if args.profile:
            for kind, opts in DENSITIES[:2]:
                lp = density(problem, est, kind, opts)
                n_prof = max(20, int(out[name][kind + (" q=map" if opts else "")] * seconds))
                print(f"\n-- cProfile, {name}, {kind} {opts or ''}, {n_prof} evaluations")
                print(profile(lp, points, n_prof))

    name = "planar-truss"
    pm, test, est, cov, problem = cases[name]
    lp = density(problem, est, "residual", {"q": "map"})  # the default density of `sample`
    res, wall, cpu = converged_run(name, lp, est, cov, walkers=16, steps=2000, max_steps=40000)
    evals = res.n_steps * res.n_walkers
    print(f"\n== converged run, {name}, residual density (q=map): {res.n_steps} steps x "
          f"{res.n_walkers} walkers = {evals} evaluations in {wall:.1f} s wall, {cpu:.1f} s "
          f"CPU ({evals / cpu:.0f}/CPU-s); tau = {np.round(res.tau, 1)}; {res.reason}")
    print(format_comparison_table(compare(res, est.estimate, cov),
                                  title=f"Laplace (Eq. 36) vs MCMC, {name}"))
    out["truss_run"] = {"wall_s": wall, "cpu_s": cpu, "steps": res.n_steps,
                        "walkers": res.n_walkers, "tau": res.tau.tolist(),
                        "converged": res.converged}

    name = "ladder-frame"
    pm, test, est, cov, problem = cases[name]
    lp = density(problem, est, "residual", {"q": "map"})  # the default density of `sample`
    walkers = 4 * pm.n_params
    if args.ladder_run:
        res, wall, cpu = converged_run(name, lp, est, cov, walkers=walkers, steps=2000,
                                       max_steps=200000)
        print(f"\n== converged run, {name}: {res.n_steps} steps x {walkers} walkers in "
              f"{wall:.0f} s wall, {cpu:.0f} s CPU; tau = {np.round(res.tau, 1)}; {res.reason}")
        print(format_comparison_table(compare(res, est.estimate, cov),
                                      title=f"Laplace (Eq. 36) vs MCMC, {name}"))
        out["ladder_run"] = {"wall_s": wall, "steps": res.n_steps, "tau": res.tau.tolist()}
    else:
        res, wall, cpu = converged_run(name, lp, est, cov, walkers=walkers, steps=10,
                                       max_steps=None)
        per_step = cpu / res.n_steps
        print(f"\n== {name}: {walkers} walkers, {per_step:.2f} CPU-s per step; a converged "
              f"run of 50 tau steps takes about {per_step:.2f} s x 50 tau (e.g. "
              f"{per_step * 50 * 50 / 3600:.1f} h at tau = 50); --ladder-run runs it")
        out["ladder_step_s"] = per_step
    return out


if __name__ == "__main__":
    main()
