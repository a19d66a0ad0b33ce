"""Monte Carlo benchmark: 1000 replicate updates of the planar truss.

The Appendix noise level (σ_ω² = 0.1140 (rad/s)², σ_ω = 0.3376 rad/s,
E[MAC] = 0.999), 5 flexible modes, the standard 7 measured DOFs, the two moduli
at truth (0.6, 1.4), damped Gauss–Newton with W = K⁺ held.  Every replicate
also gets the calibrated (sandwich) covariance, 2 (N_m + 1) = 16 extra kernel
evaluations.  Prints wall time and replicates per second with 1 and 2 worker
processes (and, with ``--serial``, in-process) with the CPU time spent (the
wall time depends on what else runs on the machine), checks that the numbers
are identical, and, with ``--profile``, where the time of one replicate goes.

Usage::

    python benchmarks/bench_montecarlo.py                 # 1000 replicates, 1 and 2 workers
    python benchmarks/bench_montecarlo.py -n 200 --profile
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import resource
import time

import numpy as np

from bayesupdate.experiments.montecarlo import (
    FORMS,
    _Chunk,
    _run_chunk,
    replicate_seeds,
    run_montecarlo,
)
from bayesupdate.fem.examples import example, measured_dofs

TRUTH = (0.6, 1.4)
SIGMA_OMEGA = float(np.sqrt(0.1140))  # rad/s
EMAC = 0.999
N_MODES = 5


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the worker processes)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def profile_replicates(pm, dofs, n: int = 50, top: int = 18) -> str:
    """cProfile of ``n`` replicates run in this process (the work of one chunk)."""
    seeds = replicate_seeds(0, n)
    chunk = _Chunk(pm, np.array(TRUTH), dofs, N_MODES, SIGMA_OMEGA, EMAC, {}, {},
                   tuple(range(n)), tuple(seeds))
    prof = cProfile.Profile()
    prof.enable()
    _run_chunk(chunk)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("cumulative").print_stats(top)
    return out.getvalue()


def main(argv=None) -> dict:
    """Run the benchmark; return ``{label: seconds}``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", "--replicates", type=int, default=1000)
    ap.add_argument("--workers", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--serial", action="store_true", help="also run in this process")
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args(argv)

    pm = example("planar-truss").assemble()
    dofs = pm.dofs.indices(measured_dofs("planar-truss"))
    runs = [("serial", None)] if args.serial else []
    runs += [("process", w) for w in args.workers]
    times, results = {}, {}
    for executor, workers in runs:
        label = executor if workers is None else f"{workers} worker(s)"
        t0, c0 = time.perf_counter(), _cpu()
        res = run_montecarlo(pm, np.array(TRUTH), dofs, N_MODES, replicates=args.replicates,
                             sigma_omega=SIGMA_OMEGA, expected_mac=EMAC, seed=1997,
                             executor=executor, workers=workers, progress=False)
        dt, cpu = time.perf_counter() - t0, _cpu() - c0
        times[label], results[label] = dt, res
        print(f"{label:>12}: {dt:7.2f} s  {args.replicates / dt:7.1f} replicates/s  "
              f"CPU {cpu:6.1f} s ({1e3 * cpu / args.replicates:.1f} ms/replicate)  "
              f"({res.nonconverged} not converged)")
    first = next(iter(results.values()))
    same = all(np.array_equal(a.estimate, b.estimate)
               and all(np.array_equal(a.covariance[f], b.covariance[f]) for f in FORMS)
               for r in results.values() for a, b in zip(first.outcomes, r.outcomes))
    print(f"identical numbers across executors: {same}")
    for p in first.parameters:
        lap, gn, cal = (p.forms[f] for f in FORMS)
        print(f"  {p.name}: mean {p.mean_estimate:.5f} (truth {p.truth}), emp. std "
              f"{p.empirical_std:.3g}; 95 % coverage Eq. 36 {lap.coverage_95:.3f}, GN "
              f"{gn.coverage_95:.3f}, calibrated {cal.coverage_95:.3f} "
              f"(s.e. {cal.coverage_95_se:.3f})")
    if args.profile:
        print(profile_replicates(pm, dofs))
    return times


if __name__ == "__main__":
    main()
