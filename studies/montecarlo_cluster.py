"""Monte Carlo at 10^4 DOFs on a Dask cluster: coverage, and the same numbers as a local run.

Problem.  Whether the default estimator's intervals are honest has to be
measured on models of the size a modal test is run against, and a Monte Carlo
of a few hundred such updates is a cluster's job.  This study runs it on a Dask
cluster whose scheduler and workers are separate operating-system processes
(:func:`bayesupdate.experiments.cluster.process_cluster`, the way a cluster is
started on several machines), prints the coverage, and runs the first
replicates again on the local process pool with the same seed to show that the
cluster changes no number: replicate r's data come from
``SeedSequence(seed).spawn(N)[r]`` whatever runs it.

Model.  The ``frame-tower`` example at 139 storeys: 10,008 DOFs, Beam3D space
frame, 9 E parameters with prior COV 30 %, 96 translational sensors, the 12
lowest modes.  The truth is fixed (0.85 … 1.15 × nominal, evenly spread over the
9 parameters); every update starts from the nominal model (the prior mean).
Noise: Eq. A1 with σ_ω = 0.2 % of the first true circular frequency (the
Appendix's absolute 0.3376 rad/s is sized for the LADDER's 10–100 Hz modes; this
tower's first mode is 0.026 Hz) and Eq. A2 with E[MAC] = 0.999.

With a truth fixed away from the prior mean, a Bayesian 95 % interval is not
a 95 % confidence interval: the prior pulls every estimate toward nominal by
about (p_true − p₀) σ_post²/σ_prior², here up to 0.15 × (0.14/0.3)² ≈ 0.03,
0.2 σ on the softest-determined parameters; the table's bias/σ shows it.

Cost, measured (2 cores, one BLAS thread).  From the nominal start the default
estimator, and the eigensensitivity peer alike, converge on this tower at 10,008
DOFs to another optimum than the truth's: χ² 31,647 on 1,142 degrees of
freedom with perfect data (E_by0 at 8.3 × its true value, the first two
frequencies 8.6 % low), 33,122 with replicate 0's noise; the test modes 10 and
11, 2.4 % apart, change order between the nominal model and the truth.  The χ²
test rejects that optimum (p = 0), so ``search="auto"`` runs the global search
(16 Sobol starts screened, 3 finished), which finds the truth's basin (J 1,153):
about 310 s a replicate (of which 65–104 s, 20–25 iterations, the fit from
the nominal start).  200 replicates are then about 9 hours on 2 cores, not the
issue's 20 minutes; the full run below was stopped after 12 replicates in 75
minutes (a third job shared the machine).  On the 1,008-DOF tower
(``--quick``) the nominal start lies in the truth's basin: 2–3 s a replicate.

Run ``python studies/montecarlo_cluster.py`` (200 replicates on a 2-worker
cluster, then 20 again on the local pool) to print the table and write
``studies/results/montecarlo_cluster/`` (the JSON, ``estimates.png`` and
``coverage.png``); ``--quick`` for 12 replicates on a 1,008-DOF tower (about
30 s), ``--levels`` for another height.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from bayesupdate.experiments.cluster import process_cluster
from bayesupdate.experiments.montecarlo import run_montecarlo
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.io.outputs import write_json
from bayesupdate.modal import solve_modes

RESULTS = Path(__file__).resolve().parent / "results" / "montecarlo_cluster"

SIGMA_OMEGA_REL = 0.002  # of the first true circular frequency
EXPECTED_MAC = 0.999
N_MODES = 12
SEED = 2026


def setup(levels: int):
    """The tower, its sensors, the truth and the frequency noise σ_ω (rad/s)."""
    pm = example("frame-tower", levels=levels).assemble()
    dofs = pm.dofs.indices(measured_dofs("frame-tower", levels=levels))
    truth = pm.initial * np.linspace(0.85, 1.15, pm.n_params)
    f1 = solve_modes(pm.stiffness(truth), pm.mass(truth), 1).frequencies_hz[0]
    return pm, dofs, truth, SIGMA_OMEGA_REL * 2.0 * np.pi * f1


def format_table(res) -> str:
    """Per parameter: truth, mean estimate, bias/σ, std ratio, 68 % and 95 % coverage."""
    lines = [f"{'parameter':<9} {'truth':>6} {'mean':>7} {'bias/σ':>7} {'emp/rep':>7} "
             f"{'cov68':>6} {'cov95':>6} {'± se':>5}"]
    for p in res.parameters:
        lap = p.forms["laplace"]
        lines.append(f"{p.name:<9} {p.truth:6.3f} {p.mean_estimate:7.4f} "
                     f"{p.bias / lap.mean_std:7.2f} {lap.std_ratio:7.2f} "
                     f"{lap.coverage_68:6.3f} {lap.coverage_95:6.3f} "
                     f"{lap.coverage_95_se:5.3f}")
    z = np.abs(res.z_scores("laplace"))
    z = z[np.isfinite(z)]
    lines.append(f"pooled 95 % coverage {np.mean(z <= 1.959964):.3f} over {z.size} intervals "
                 f"({int(res.converged.sum())} of {res.replicates} replicates converged)")
    return "\n".join(lines)


def identical(a, b) -> tuple[int, float]:
    """(replicates compared, largest |difference| of estimates and covariances) of two runs."""
    n = min(len(a.outcomes), len(b.outcomes))
    worst = 0.0
    for x, y in zip(a.outcomes[:n], b.outcomes[:n]):
        if x.index != y.index or x.converged != y.converged:
            return n, np.inf
        worst = max(worst, float(np.max(np.abs(x.estimate - y.estimate))),
                    float(np.max(np.abs(x.covariance["laplace"] - y.covariance["laplace"]))))
    return n, worst


def main(levels: int = 139, replicates: int = 200, compare: int = 20, workers: int = 2,
         out_dir: Path = RESULTS, plot: bool = True) -> dict:
    """Run the cluster Monte Carlo and the local comparison; print and write the results."""
    pm, dofs, truth, sigma_omega = setup(levels)
    print(f"{pm.name}: {pm.n_dof} DOFs, {len(dofs)} sensors, {N_MODES} modes, "
          f"σ_ω = {sigma_omega:.3g} rad/s, E[MAC] = {EXPECTED_MAC}, seed {SEED}")
    common = dict(seed=SEED, sigma_omega=sigma_omega, expected_mac=EXPECTED_MAC,
                  calibrated=False, workers=workers, progress=False)
    t0 = time.perf_counter()
    with process_cluster(workers) as address:
        started = time.perf_counter() - t0
        cluster = run_montecarlo(pm, truth, dofs, N_MODES, replicates=replicates,
                                 executor=address, **{**common, "progress": True})
    print(f"cluster {cluster.executor}: {replicates} replicates in {cluster.elapsed:.0f} s wall "
          f"(+{started:.1f} s to start the scheduler and {workers} workers)")
    print(format_table(cluster))
    local = run_montecarlo(pm, truth, dofs, N_MODES, replicates=compare, executor="process",
                           **common)
    n, worst = identical(cluster, local)
    same = worst == 0.0
    print(f"local {local.executor}: {compare} replicates in {local.elapsed:.0f} s wall; "
          f"the first {n} replicates are {'identical' if same else 'DIFFERENT'} on the cluster "
          f"(largest |difference| {worst:.3g})")
    doc = {"model": pm.name, "n_dof": int(pm.n_dof), "sensors": len(dofs),
           "cluster": cluster.as_dict(), "cluster_start_s": started,
           "local": {"replicates": compare, "executor": local.executor,
                     "elapsed_s": local.elapsed},
           "identical_replicates": n, "largest_difference": worst, "identical": same}
    path = write_json(out_dir / "montecarlo_cluster.json", doc)
    if plot:
        from bayesupdate.report.plots_montecarlo import plot_montecarlo

        plot_montecarlo(cluster, out_dir)
    print(f"wrote {path.parent}")
    return doc


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, default=139, help="storeys (72 DOFs each)")
    ap.add_argument("--replicates", type=int, default=200)
    ap.add_argument("--compare", type=int, default=20,
                    help="replicates run again on the local process pool")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="12 replicates, 14 storeys")
    ap.add_argument("--no-plot", action="store_true")
    a = ap.parse_args()
    if a.quick:
        main(levels=14, replicates=12, compare=12, workers=a.workers, plot=not a.no_plot)
    else:
        main(a.levels, a.replicates, a.compare, a.workers, plot=not a.no_plot)
