"""Robustness suite: seeded randomized updating problems, every method, no crash.

Problems (issue "Scale and the peer", item 4): on the planar truss, the shear
building and the ladder frame, the truth is drawn within ±50 % of nominal for
every parameter, the measured-DOF set is drawn at random, and the test data
carry Appendix-level noise (σ_ω² = 0.1140 (rad/s)², E[MAC] = 0.999).  The
ladder measures rotations beside translations, so its problems are posed in
sensor units (rotations × 50 mm, :mod:`bayesupdate.measured.units`), where the isotropic
A2 noise is the physical one.  Every
method is run on every problem; the suite counts crashes (exceptions),
non-finite estimates, converged runs, and the reasons given by the others.

Usage::

    python benchmarks/robustness.py                 # the full suite (a few hundred runs)
    python benchmarks/robustness.py --truss 10 --shear 10 --ladder 2   # quick

Prints a table and writes ``benchmarks/results/robustness.json``.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

SIGMA_OMEGA = float(np.sqrt(0.1140))
EXPECTED_MAC = 0.999

#: (label, update keyword arguments)
METHODS = (
    ("gauss-newton", {"method": "gauss-newton"}),
    ("consistent b=0.95", {"method": "consistent", "beta": 0.95}),
    ("consistent b=1", {"method": "consistent", "beta": 1.0}),
    ("basic", {"method": "basic"}),
    ("eigensensitivity", {}),  # the peer (bayesupdate.estimate.eigensens), same prior and data
)

#: model: (number of test modes, max_iter, methods run)
SETUP = {
    "planar-truss": (5, 300, [m for m, _ in METHODS]),
    "shear-building": (3, 300, [m for m, _ in METHODS]),
    "ladder-frame": (10, 200, ["gauss-newton", "consistent b=0.95", "consistent b=1",
                              "eigensensitivity"]),
}


def problem(model_name: str, seed: int):
    """A seeded random problem: (model, test, truth)."""
    from bayesupdate.fem.examples import example, measured_dofs
    from bayesupdate.measured import simulate

    pm = example(model_name).assemble()
    if model_name == "ladder-frame":
        from bayesupdate.cli.demo import ROTATION_LENGTH
        from bayesupdate.measured.units import scale_rotations

        pm = scale_rotations(pm, ROTATION_LENGTH)
    rng = np.random.default_rng(seed)
    truth = pm.initial * rng.uniform(0.5, 1.5, pm.n_params)
    if model_name == "planar-truss":
        dofs = np.sort(rng.choice(pm.n_dof, 7, replace=False))
    elif model_name == "shear-building":
        dofs = np.sort(rng.choice(pm.n_dof, rng.integers(2, 5), replace=False))
    else:
        sensors = sorted({n for n, _ in measured_dofs(model_name)})
        keep = rng.choice(len(sensors), 8, replace=False)
        pairs = [(sensors[k], lab) for k in sorted(keep)
                 for lab in ("ux", "uy", "uz", "rx", "ry", "rz")]
        dofs = pm.dofs.indices(pairs)
    n_modes = SETUP[model_name][0]
    test = simulate(pm, dofs, n_modes, truth=truth, sigma_omega=SIGMA_OMEGA,
                    expected_mac=EXPECTED_MAC, replicates=1, rng=rng)[0]
    return pm, test, truth


def run_one(args: tuple[str, int, str]) -> dict:
    """Run one method on one problem; never raises (a crash is recorded)."""
    from bayesupdate.estimate.eigensens import update_eigensensitivity
    from bayesupdate.estimate.update import update

    model_name, seed, label = args
    kwargs = dict(METHODS)[label]
    out = {"model": model_name, "seed": seed, "method": label}
    t0 = time.perf_counter()
    try:
        pm, test, truth = problem(model_name, seed)
        if label == "eigensensitivity":
            res = update_eigensensitivity(pm, test, max_iter=SETUP[model_name][1])
        else:
            res = update(pm, test, max_iter=SETUP[model_name][1], keep_evaluation=False,
                         **kwargs)
        finite = bool(np.all(np.isfinite(res.estimate)))
        # the reference: the same objective minimized from the truth (Gauss-Newton for
        # the residual methods); a run that converged to an objective above it (beyond a
        # unit of chi-square) found another stationary point, not the minimum near the truth
        if label == "eigensensitivity":  # its own objective, from the truth
            ref = update_eigensensitivity(pm, test, max_iter=SETUP[model_name][1], start=truth)
        else:
            ref = update(pm, test, method="gauss-newton", start=truth,
                         max_iter=SETUP[model_name][1], keep_evaluation=False)
        converged = bool(res.converged) and finite
        in_basin = converged and bool(ref.converged) and \
            res.objective <= ref.objective + max(1.0, 1e-6 * abs(ref.objective))
        out.update(converged=converged, reason=res.reason,
                   iterations=res.iterations, finite=finite, crash=None,
                   objective=float(res.objective), objective_from_truth=float(ref.objective),
                   truth_basin=in_basin,
                   max_rel_error=float(np.max(np.abs(res.estimate - truth) / truth)))
    except Exception as exc:  # the suite's job is to record crashes, not to stop at one
        out.update(converged=False, reason=f"crash: {type(exc).__name__}: {exc}",
                   iterations=0, finite=False, crash=type(exc).__name__, max_rel_error=None,
                   truth_basin=False)
    out["time_s"] = time.perf_counter() - t0
    return out


def summarize(rows: list[dict]) -> list[dict]:
    """Convergence rate, crashes, NaNs and reasons per model and method."""
    table = []
    keys = sorted({(r["model"], r["method"]) for r in rows})
    for model_name, label in keys:
        sub = [r for r in rows if r["model"] == model_name and r["method"] == label]
        conv = [r for r in sub if r["converged"]]
        reasons = Counter(r["reason"].split(":")[0] + ": " + r["reason"].split(":")[1][:40]
                          if ":" in r["reason"] else r["reason"] for r in sub
                          if not r["converged"])
        table.append({
            "model": model_name, "method": label, "runs": len(sub),
            "converged": len(conv), "rate": len(conv) / len(sub),
            "truth_basin": sum(bool(r.get("truth_basin")) for r in sub),
            "crashes": sum(r["crash"] is not None for r in sub),
            "non_finite": sum(not r["finite"] and r["crash"] is None for r in sub),
            "said_why": all(bool(r["reason"]) for r in sub),
            "median_iterations": float(np.median([r["iterations"] for r in conv]))
            if conv else None,
            "median_time_s": float(np.median([r["time_s"] for r in sub])),
            "failure_reasons": dict(reasons),
        })
    return table


def main(n_truss: int = 100, n_shear: int = 100, n_ladder: int = 30, seed: int = 0,
         workers: int = 2, out: Path | None = None) -> dict:
    """Run the suite; return the per-run rows and the summary table."""
    jobs = []
    for model_name, count in (("planar-truss", n_truss), ("shear-building", n_shear),
                              ("ladder-frame", n_ladder)):
        for k in range(count):
            for label in SETUP[model_name][2]:
                jobs.append((model_name, seed * 100_003 + k, label))
    t0 = time.perf_counter()
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            rows = list(pool.map(run_one, jobs, chunksize=4))
    else:
        rows = [run_one(j) for j in jobs]
    summary = summarize(rows)
    gn = [r for r in rows if r["method"] == "gauss-newton"]
    doc = {"rows": rows, "summary": summary, "wall_time_s": time.perf_counter() - t0,
           "gauss_newton_rate": sum(r["converged"] for r in gn) / max(len(gn), 1)}
    if out is not None:
        from bayesupdate.io.outputs import write_json

        write_json(out, doc)
    return doc


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--truss", type=int, default=100)
    ap.add_argument("--shear", type=int, default=100)
    ap.add_argument("--ladder", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    result = main(a.truss, a.shear, a.ladder, a.seed, a.workers,
                  Path(__file__).resolve().parent / "results" / "robustness.json")
    print(f"{'model':<16}{'method':<20}{'runs':>5}{'conv':>6}{'rate':>7}{'basin':>6}{'crash':>6}"
          f"{'NaN':>5}{'med it':>8}{'med s':>7}  failures")
    for r in result["summary"]:
        print(f"{r['model']:<16}{r['method']:<20}{r['runs']:>5}{r['converged']:>6}"
              f"{r['rate']:>7.1%}{r['truth_basin']:>6}{r['crashes']:>6}{r['non_finite']:>5}"
              f"{(r['median_iterations'] or 0):>8.0f}{r['median_time_s']:>7.2f}  "
              f"{r['failure_reasons']}")
    print(f"gauss-newton converged on {result['gauss_newton_rate']:.1%} of its problems; "
          f"wall time {result['wall_time_s']:.0f} s")
    print("basin: converged runs whose objective is at most that of the same objective "
          "minimized from the truth (+1); the others found another stationary point")
