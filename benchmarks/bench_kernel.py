"""Time per Gauss–Newton iteration of the residual kernel versus one eigen-solution.

Issue target (estimator issue): on sparse 3D frame models of 10^4 and 10^5
DOFs with 12 test modes, 96 measured DOFs and 9 parameters, one iteration of
``gauss-newton`` costs at most 2 (W = I) and 4 (flexibility weighting) times
one sparse 12-mode shift-invert eigen-solution of the same model, measured
side by side in this run, with memory proportional to the nonzeros.

An iteration is one kernel evaluation with the Jacobian (the estimator
evaluates the Jacobian at every accepted trial point, so that is the cost of
an accepted step).  The median of ``--repeats`` runs is printed.

Usage::

    python benchmarks/bench_kernel.py --sizes 10000 100000
"""

from __future__ import annotations

import argparse
import json
import resource
import time
import tracemalloc

import numpy as np

from bayesupdate.fem import Model
from bayesupdate.fem.examples import space_frame, space_frame_node
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.measured import TestModes
from bayesupdate.modal.eigen import solve_modes

TUBE = {"E": 2.0e5, "A": 1.16e4, "I1": 1.6e8, "I2": 1.0e8, "J": 2.4e8, "rho": 7.85e-9}
NY, NZ = 3, 5


def build_frame(target_dofs: int) -> tuple[Model, list[tuple[int, str]]]:
    """A long space frame, clamped at the base, with 9 parameter groups and 96 sensors."""
    per_slice = 6 * NY * (NZ - 1)
    nx = max(16, round(target_dofs / per_slice))
    kinds = {"x": "bx", "y": "by", "z": "col"}
    model = space_frame(nx, NY, NZ, TUBE,
                        group=lambda axis, i, j, k: f"{kinds[axis]}{min(2, 3 * i // nx)}")
    for kind, prop in (("bx", "I1"), ("by", "I2"), ("col", "E")):
        for third in range(3):
            model.add_parameter(f"{prop}_{kind}{third}", prop, group=f"{kind}{third}")
    xs = np.linspace(0, nx - 1, 8).round().astype(int)
    sensors = [(space_frame_node(i, j, NZ - 1, nx, NY), lab) for i in xs for j in (0, NY - 1)
               for lab in ("ux", "uy", "uz", "rx", "ry", "rz")]
    return model, sensors


def median_time(fun, repeats: int) -> float:
    """Median wall time of ``fun()`` over ``repeats`` calls, s."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fun()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run(target: int, repeats: int, n_modes: int = 12) -> dict:
    """Benchmark one model size."""
    model, sensors = build_frame(target)
    pm = model.assemble()
    dofs = pm.dofs.indices(sensors)
    rng = np.random.default_rng(1)
    truth = 1.0 + 0.2 * rng.uniform(-1, 1, pm.n_params)
    K, M = pm.stiffness(truth), pm.mass(truth)
    sol = solve_modes(K, M, n_modes)
    test = TestModes(sol.frequencies_hz, sol.shapes[dofs], dofs, sigma_omega=0.3376,
                     expected_mac=0.999)
    K0, M0 = pm.stiffness(), pm.mass()
    t_eig = median_time(lambda: solve_modes(K0, M0, n_modes), repeats)
    out = {"n_dof": pm.n_dof, "nnz_K": int(K0.nnz), "eigen_12_s": t_eig}
    for weighting in ("identity", "flexibility"):
        prob = ResidualProblem(pm, test, weighting=weighting, backend="sparse")
        prob.evaluate(pm.initial)  # builds and caches W
        t_it = median_time(lambda prob=prob: prob.evaluate(pm.initial), repeats)
        tracemalloc.start()
        prob.evaluate(pm.initial)
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        out[weighting] = {"iteration_s": t_it, "ratio_to_eigen": t_it / t_eig,
                          "peak_traced_mb": peak}
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def main(argv=None) -> list[dict]:
    """Run the benchmark and print a table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None, help="write the results to this file")
    args = ap.parse_args(argv)
    rows = [run(n, args.repeats) for n in args.sizes]
    print(f"{'DOFs':>8} {'nnz K':>9} {'eig12 s':>9} {'W=I it s':>9} {'ratio':>6} "
          f"{'W=K+ it s':>10} {'ratio':>6} {'MB(W=I)':>8} {'MB(K+)':>8}")
    for r in rows:
        i, f = r["identity"], r["flexibility"]
        print(f"{r['n_dof']:>8} {r['nnz_K']:>9} {r['eigen_12_s']:>9.3f} {i['iteration_s']:>9.3f} "
              f"{i['ratio_to_eigen']:>6.2f} {f['iteration_s']:>10.3f} {f['ratio_to_eigen']:>6.2f} "
              f"{i['peak_traced_mb']:>8.1f} {f['peak_traced_mb']:>8.1f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return rows


if __name__ == "__main__":
    main()
