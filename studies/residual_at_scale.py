"""Residual estimator consistency when most DOFs are unmeasured (frame tower).

The scale benchmark (benchmarks/bench_peer.py) runs both estimators from the
nominal model.  On the frame tower with 96 sensor DOFs, Gauss–Newton on the
dynamic residual converges near the truth at 10^3 DOFs but not at 10^4, while
eigensensitivity does at every size.  This study separates the two possible
causes, *globalization* (a start too far from the minimum) and *bias* (the
minimum itself far from the truth), by starting every estimator **at the
truth**: a consistent estimator then stays within a few posterior standard
deviations of it.

For each size (storeys of the ``frame-tower`` example) and seed: the truth is
drawn within ±20 % of nominal, 12 modes at the 96 sensor DOFs carry Appendix
noise (E[MAC] = 0.999, σ_ω = 0.2 % of the first circular frequency), and

* Gauss–Newton with W = K⁺ (held) and W = I, started at the truth, with the
  Eq. 34 weights;
* eigensensitivity (the peer), started at the truth;
* the constrained estimator (latent test modes, the default of ``update``),
  started at the truth;

are run to convergence.  The table gives the objective at the truth and at the
estimate, the largest |p̂ − p_true| / σ (σ from the Gauss–Newton form of
Eq. 36) and the largest relative error.

Run ``python studies/residual_at_scale.py`` (about 20 min on one core) to print
the table and write ``studies/results/residual_at_scale.json``;
``--levels 14 42`` for a shorter run.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from bayesupdate.estimate.constrained import update_constrained
from bayesupdate.estimate.eigensens import update_eigensensitivity
from bayesupdate.estimate.update import update
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.io.outputs import write_json
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.measured import simulate
from bayesupdate.modal import solve_modes

N_MODES = 12
EXPECTED_MAC = 0.999
SIGMA_OMEGA_REL = 0.002
TRUTH_RANGE = 0.2
ESTIMATORS = ("gauss-newton W=K+", "gauss-newton W=I", "eigensensitivity", "constrained")


def case(levels: int, seed: int):
    """The tower of ``levels`` storeys, its truth and noisy test modes."""
    pm = example("frame-tower", levels=levels).assemble()
    rng = np.random.default_rng(seed)
    truth = 1.0 + TRUTH_RANGE * rng.uniform(-1.0, 1.0, pm.n_params)
    dofs = pm.dofs.indices(measured_dofs("frame-tower", levels=levels))
    f1 = solve_modes(pm.stiffness(truth), pm.mass(truth), 1).frequencies_hz[0]
    test = simulate(pm, dofs, N_MODES, truth=truth, sigma_omega=SIGMA_OMEGA_REL * 2 * np.pi * f1,
                    expected_mac=EXPECTED_MAC, rng=rng)[0]
    return pm, test, truth


def run(levels: int, seed: int, max_iter: int = 40, tol: float = 1e-6) -> list[dict]:
    """Every estimator on one case, started at the truth."""
    pm, test, truth = case(levels, seed)
    prec = pm.prior.precision_p
    rows = []
    for label in ESTIMATORS:
        t0 = time.perf_counter()
        if label == "eigensensitivity":
            res = update_eigensensitivity(pm, test, start=truth, max_iter=max_iter, tol=tol)
            j_truth = float(update_eigensensitivity(pm, test, start=truth, max_iter=0).objective)
        elif label == "constrained":
            res = update_constrained(pm, test, start=truth, max_iter=max_iter, tol=tol)
            j_truth = float(update_constrained(pm, test, start=truth, max_iter=0).objective)
        else:
            weighting = "flexibility" if "K+" in label else "identity"
            problem = ResidualProblem(pm, test, weighting=weighting)
            dp = truth - pm.initial
            j_truth = float(problem.evaluate(truth, jacobian=False).misfit + dp @ (prec * dp))
            res = update(pm, test, method="gauss-newton", weighting=weighting, start=truth,
                         max_iter=max_iter, tol=tol, problem=problem, keep_evaluation=False)
        z = (res.estimate - truth) / res.std_gn
        rows.append({
            "levels": levels, "n_dof": pm.n_dof, "seed": seed, "estimator": label,
            "converged": bool(res.converged), "iterations": int(res.iterations),
            "objective_at_truth": j_truth, "objective": float(res.objective),
            "max_abs_z": float(np.max(np.abs(z))),
            "max_rel_error": float(np.max(np.abs(res.estimate / truth - 1.0))),
            "time_s": time.perf_counter() - t0,
        })
    return rows


def main(levels=(14, 42, 139), seeds=(0, 1), max_iter: int = 40,
         out: Path | None = None) -> list[dict]:
    """Run the study; print the table; write the JSON to ``out`` when given."""
    rows = []
    print(f"{'DOFs':>6} {'seed':>4}  {'estimator':<20}{'conv':>5}{'it':>4}{'J(truth)':>11}"
          f"{'J(est)':>11}{'max|z|':>10}{'max err':>9}{'s':>7}")
    for lev in levels:
        for seed in seeds:
            for r in run(int(lev), int(seed), max_iter):
                rows.append(r)
                print(f"{r['n_dof']:>6} {r['seed']:>4}  {r['estimator']:<20}"
                      f"{'yes' if r['converged'] else 'no':>5}{r['iterations']:>4}"
                      f"{r['objective_at_truth']:>11.5g}{r['objective']:>11.5g}"
                      f"{r['max_abs_z']:>10.3g}{r['max_rel_error']:>9.1%}{r['time_s']:>7.1f}",
                      flush=True)
    if out is not None:
        write_json(out, rows)
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[14, 42, 139])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--max-iter", type=int, default=40)
    a = ap.parse_args()
    main(a.levels, a.seeds, a.max_iter,
         Path(__file__).resolve().parent / "results" / "residual_at_scale.json")
