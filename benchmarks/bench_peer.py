"""Peer benchmark: the residual estimator against inverse eigensensitivity on 3-D frames.

One run puts side by side, on sparse 3-D frame models of about 10^3, 10^4 and
10^5 DOFs,

* ``update(..., method="gauss-newton", weighting="identity")`` (force residual),
* ``update(..., method="gauss-newton", weighting="flexibility")`` (W = K⁻¹ held),
* ``update_eigensensitivity(...)`` (the classical modal-data peer method),
* ``update_constrained(...)`` (the default: latent test modes, DESIGN §4c),

and reports iterations to converge, time per iteration, total time, peak
memory, the accuracy of the estimates and the fitted growth exponent of the time
per iteration against the number of DOFs (``np.polyfit`` on log–log).

The model is a clamped space-frame tower of Beam3D elements: a fixed 4 × 3-node
footprint (3 × 2 bays of 3 m), storeys of 3 m, so that the DOF count grows with
the height and the matrices stay banded (72 DOFs per storey).  Columns and the
x- and y-beams have different sections, so that bending in x and y and torsion
are separated.  Nine parameters scale E of the columns, x-beams and y-beams in
the lower, middle and upper thirds (prior COV 30 %).  The truth is drawn
uniformly within ±20 % of nominal.  The data are the 12 lowest modes at 96
sensor DOFs (3 translations at the 4 corners of 8 evenly spaced levels) with
Appendix noise drawn by :func:`bayesupdate.measured.draw_noisy_modes`:
E[MAC] = 0.999 (Eq. A2) and σ_ω = 0.2 % of the first circular frequency (Eq. A1).

Each (size, method) case runs in a fresh process (so that the memory figures
are its own and a case can be stopped at ``--timeout``).  Memory is measured two
ways during the estimator call only: the tracemalloc peak (NumPy arrays and
Python objects; it does *not* see SuperLU's or ARPACK's C allocations) and the
growth of the resident set size, peak minus start (Linux ``VmHWM`` after
resetting it through ``/proc/self/clear_refs``; ``null`` where that is not
possible).

Every process runs with one BLAS thread (``OPENBLAS_NUM_THREADS=1`` unless set):
on this 2-core machine under load, OpenBLAS's threads doubled the CPU time of
the constrained estimator at 10^4 DOFs (19.7 against 11.6 CPU-s, the same
wall time), so CPU seconds with threads measured the spinning, not the method.

All methods stop on the same relative-step tolerance (``--tol``, default 1e-6:
far below the posterior COV of the parameters, 0.1–3 %, so the estimates are
converged for every statistical purpose; the estimators' own default 1e-8 is
reached too but costs extra iterations of rounding-level progress) and the same
``--max-iter`` (50).

Time per iteration is the median of the intervals between successive
iteration callbacks (an accepted step, its rejected trials and the Jacobian at
the new point); the setup and first iteration are in the total only.

Usage::

    python benchmarks/bench_peer.py                          # 1e3, 1e4, 1e5 DOFs
    python benchmarks/bench_peer.py --sizes 1000 3000        # quick
    python benchmarks/bench_peer.py --out benchmarks/results/peer.json
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before NumPy: the spawned workers inherit it

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing as mp  # noqa: E402
import platform  # noqa: E402
import queue  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from _memory import rss_reset, vm  # noqa: E402

from bayesupdate.estimate.constrained import update_constrained  # noqa: E402
from bayesupdate.estimate.eigensens import update_eigensensitivity  # noqa: E402
from bayesupdate.estimate.update import update  # noqa: E402
from bayesupdate.fem import Model  # noqa: E402
from bayesupdate.fem.examples import TOWER_NX, TOWER_NY, frame_tower, measured_dofs  # noqa: E402
from bayesupdate.kernel.residual import ResidualProblem  # noqa: E402
from bayesupdate.measured import TestModes, draw_noisy_modes  # noqa: E402
from bayesupdate.modal import solve_modes  # noqa: E402

N_MODES = 12
SENSOR_LEVELS = 8  # 8 levels x 4 corners x 3 translations = 96 sensor DOFs
EXPECTED_MAC = 0.999
SIGMA_OMEGA_REL = 0.002  # σ_ω as a fraction of the first circular frequency
TRUTH_RANGE = 0.2
PRIOR_COV = 0.3
METHODS = ("gn-identity", "gn-flexibility", "eigensensitivity", "constrained")
DEFAULT_SIZES = (1_000, 10_000, 100_000)
DOFS_PER_LEVEL = 6 * TOWER_NX * TOWER_NY
#: Sources whose digests are recorded with each case (they change under development).
SOURCES = ("kernel/residual.py", "estimate/update.py", "estimate/eigensens.py", "modal/eigen.py",
           "kernel/weighting.py", "estimate/constrained.py", "estimate/optimizer.py")


# ------------------------------------------------------------------- model
def n_levels(target_dofs: int) -> int:
    """Storeys of a tower with about ``target_dofs`` free DOFs (at least the sensor levels)."""
    return max(SENSOR_LEVELS, round(target_dofs / DOFS_PER_LEVEL))


def build_tower(levels: int) -> Model:
    """The ``frame-tower`` example of ``levels`` storeys (9 E parameters, prior COV 30 %)."""
    return frame_tower(levels)


def sensor_dofs(pm, levels: int) -> np.ndarray:
    """96 sensor DOFs: ux, uy, uz at the 4 corners of 8 evenly spaced levels."""
    return pm.dofs.indices(measured_dofs("frame-tower", levels=levels))


def make_case(target_dofs: int, seed: int):
    """Model, noisy test modes and the truth for one size (deterministic in ``seed``)."""
    levels = n_levels(target_dofs)
    model = build_tower(levels)
    pm = model.assemble()
    rng = np.random.default_rng(seed)
    truth = 1.0 + TRUTH_RANGE * rng.uniform(-1.0, 1.0, pm.n_params)
    dofs = sensor_dofs(pm, levels)
    sol = solve_modes(pm.stiffness(truth), pm.mass(truth), N_MODES)
    sigma_omega = SIGMA_OMEGA_REL * 2.0 * np.pi * sol.frequencies_hz[0]
    ((f, shapes),) = draw_noisy_modes(sol.frequencies_hz, sol.shapes[dofs],
                                      sigma_omega=sigma_omega, expected_mac=EXPECTED_MAC, rng=rng)
    gaps = np.diff(sol.eigenvalues) / sol.eigenvalues[1:]
    test = TestModes(f, shapes, dofs, sigma_omega=sigma_omega, expected_mac=EXPECTED_MAC,
                     meta={"truth": truth.tolist()})
    info = {"levels": levels, "n_dof": pm.n_dof, "n_elements": len(model.elements),
            "nnz_K": int(pm.stiffness().nnz), "f_true_hz": sol.frequencies_hz.tolist(),
            "min_rel_eigen_gap": float(gaps.min()), "sigma_omega": float(sigma_omega)}
    return pm, test, truth, info


# ----------------------------------------------------------------- one case
    return None


def run_case(target_dofs: int, method: str, seed: int, max_iter: int, tol: float,
             report=None, profile: str | None = None) -> dict:
    """Build the case, run one estimator, return its figures (in this process).

    ``report`` (optional) is called with ``("started", info)`` when the
    estimator starts and ``("iteration", record)`` after every iteration, so
    that a case stopped at a timeout still tells how far it got.  With
    ``profile`` a cProfile of the estimator call is written to that path.
    """
    t0 = time.perf_counter()
    pm, test, truth, info = make_case(target_dofs, seed)
    build_s = time.perf_counter() - t0
    stamps: list[tuple[float, float]] = []
    counts = {"evaluations": 0, "evaluation_s": 0.0}
    report = report or (lambda *_: None)

    def callback(rec):
        stamps.append((time.perf_counter(), time.process_time()))
        report("iteration", {"iteration": rec.iteration, "objective": rec.objective,
                             "step": rec.step, "wall": stamps[-1][0], "cpu": stamps[-1][1]})

    reset = rss_reset()
    rss_before = vm("VmRSS")
    load_start = os.getloadavg()[0]
    tracemalloc.start()
    prof = None
    if profile:
        import cProfile

        prof = cProfile.Profile()
    start, cpu_start = time.perf_counter(), time.process_time()
    report("started", {"wall": start, "cpu": cpu_start, **info})
    if prof is not None:
        prof.enable()
    if method == "eigensensitivity":
        res = update_eigensensitivity(pm, test, max_iter=max_iter, tol=tol, callback=callback)
    elif method == "constrained":
        res = update_constrained(pm, test, max_iter=max_iter, tol=tol, callback=callback)
    else:
        weighting = method.split("-", 1)[1]
        problem = ResidualProblem(pm, test, weighting=weighting)
        inner = problem.evaluate

        def counted(*args, **kwargs):
            t = time.perf_counter()
            out = inner(*args, **kwargs)
            counts["evaluations"] += 1
            counts["evaluation_s"] += time.perf_counter() - t
            return out

        problem.evaluate = counted
        res = update(pm, test, method="gauss-newton", weighting=weighting, max_iter=max_iter,
                     tol=tol, problem=problem, keep_evaluation=False, callback=callback)
    if prof is not None:
        prof.disable()
        prof.dump_stats(profile)
    total_s, cpu_s = time.perf_counter() - start, time.process_time() - cpu_start
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss_peak = vm("VmHWM") if reset else None
    per_iter, per_iter_cpu = _per_iteration(stamps, total_s, cpu_s, res.iterations)
    rel_err = (res.estimate - truth) / truth
    out = dict(info)
    out.update({
        "target_dofs": target_dofs, "method": method, "build_s": build_s, "max_iter": max_iter,
        "converged": bool(res.converged), "reason": res.reason, "iterations": int(res.iterations),
        "total_s": total_s, "total_cpu_s": cpu_s, "time_per_iteration_s": per_iter,
        "cpu_per_iteration_s": per_iter_cpu,
        "first_iteration_s": (stamps[0][0] - start) if stamps else None,
        "load_average": [load_start, os.getloadavg()[0]],
        "peak_tracemalloc_mb": traced_peak / 2**20, "rss_before_mb": rss_before,
        "peak_rss_mb": rss_peak,
        "peak_rss_increase_mb": (rss_peak - rss_before) if rss_peak and rss_before else None,
        "objective": float(res.objective),
        "truth": truth.tolist(), "estimate": res.estimate.tolist(),
        "std": [float(s) for s in res.std_gn],
        "max_abs_rel_error": float(np.max(np.abs(rel_err))),
        "max_abs_z": float(np.max(np.abs(res.estimate - truth) / res.std_gn)),
        "history": [{"iteration": h.iteration, "objective": h.objective, "step": h.step,
                     "damping": h.damping, "note": h.note} for h in res.history],
        "sources": _file_digest(*SOURCES),
    })
    if method == "eigensensitivity":
        d = res.diagnostics
        out.update({"eigensolutions": d.eigensolutions, "factorizations": d.factorizations,
                    "mode_switches": len(d.mode_switches), "min_mac": float(np.min(d.mac))})
    elif method == "constrained":
        d = res.diagnostics
        out.update({"factorizations": d.factorizations, "newton_steps": d.newton_steps,
                    "start": d.start, "min_mac": float(np.min(d.mac)),
                    "p_value": res.goodness_of_fit.p_value})
    else:
        out.update(counts)
    return out


def _per_iteration(stamps, total_s: float, cpu_s: float, iterations: int) -> tuple[float, float]:
    """Median wall and CPU time between successive iteration callbacks."""
    if len(stamps) >= 2:
        d = np.diff(np.array(stamps), axis=0)
        return float(np.median(d[:, 0])), float(np.median(d[:, 1]))
    n = max(iterations, 1)
    return total_s / n, cpu_s / n


def _child(q, args, profile):
    def report(kind, payload):
        q.put((kind, payload))

    try:
        q.put(("ok", run_case(*args, report=report, profile=profile)))
    except Exception as err:  # reported in the results, not swallowed
        q.put(("error", f"{type(err).__name__}: {err}"))


def run_isolated(target_dofs: int, method: str, seed: int, max_iter: int, tol: float,
                 timeout: float, profile: str | None = None) -> dict:
    """:func:`run_case` in a fresh process; the estimator is stopped after ``timeout`` s.

    A stopped case reports the iterations it completed and their median time.
    """
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    # daemonic: ended with this process also when it is interrupted (see the SIGTERM handler
    # in __main__), where before a killed benchmark left its worker running
    proc = ctx.Process(target=_child, daemon=True,
                       args=(q, (target_dofs, method, seed, max_iter, tol), profile))
    t0 = time.perf_counter()
    proc.start()
    started, iterations = None, []
    deadline = None
    while True:
        wait = None if deadline is None else max(deadline - time.monotonic(), 0.0)
        try:
            kind, payload = q.get(timeout=wait)
        except queue.Empty:
            proc.terminate()  # our own child, by its handle
            proc.join()
            out = {"target_dofs": target_dofs, "method": method,
                   "error": f"timed out: estimator stopped after {timeout:.0f} s",
                   "iterations_done": len(iterations), "wall_s": time.perf_counter() - t0,
                   "sources": _file_digest(*SOURCES)}
            if started is not None:
                out.update({k: v for k, v in started.items() if k not in ("wall", "cpu")})
                stamps = [(started["wall"], started["cpu"])]
                stamps += [(it["wall"], it["cpu"]) for it in iterations]
                if len(stamps) >= 3:  # the first interval includes the setup
                    d = np.diff(np.array(stamps[1:]), axis=0)
                    out["time_per_iteration_s"] = float(np.median(d[:, 0]))
                    out["cpu_per_iteration_s"] = float(np.median(d[:, 1]))
                out["partial_history"] = [{k: it[k] for k in ("iteration", "objective", "step")}
                                          for it in iterations]
                # the iteration under way when stopped took at least this long
                out["time_per_iteration_lower_bound_s"] = time.perf_counter() - stamps[-1][0]
                if iterations:
                    out["first_iteration_s"] = iterations[0]["wall"] - started["wall"]
            return out
        if kind == "started":
            started = payload
            deadline = time.monotonic() + timeout
        elif kind == "iteration":
            iterations.append(payload)
        else:
            break
    proc.join()
    if kind == "error":
        return {"target_dofs": target_dofs, "method": method, "error": payload}
    payload["wall_s"] = time.perf_counter() - t0
    return payload


# -------------------------------------------------------------------- main
def _timed(c: dict) -> bool:
    """A case with a time per iteration (finished, or stopped after two iterations)."""
    return "time_per_iteration_s" in c and "n_dof" in c


def growth_exponents(cases: list[dict], key: str = "time_per_iteration_s") -> dict:
    """Slope of log(time per iteration) against log(n_dof) per method (np.polyfit)."""
    out = {}
    for method in METHODS:
        pts = sorted((c["n_dof"], c[key]) for c in cases if c.get("method") == method
                     and _timed(c) and c.get(key))
        if len(pts) >= 2:
            n, t = np.array(pts, dtype=float).T
            out[method] = float(np.polyfit(np.log(n), np.log(t), 1)[0])
    return out


def plot(results: dict, path: Path) -> None:
    """Time per iteration, total time and peak memory against DOFs (log–log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    for method in METHODS:
        cs = sorted((c for c in results["cases"] if c.get("method") == method and _timed(c)),
                    key=lambda c: c["n_dof"])
        slope = results["growth_exponents"].get(method)
        label = method + (f" (slope {slope:.2f})" if slope is not None else "")
        line, = axes[0].loglog([c["n_dof"] for c in cs],
                               [c["time_per_iteration_s"] for c in cs], "o-", label=label)
        for c in cs:
            if "error" in c:  # stopped at the timeout: open marker
                axes[0].loglog(c["n_dof"], c["time_per_iteration_s"], "o", mfc="white",
                               color=line.get_color())
        for c in results["cases"]:  # stopped before two iterations: a lower bound
            if c.get("method") == method and not _timed(c) and "n_dof" in c \
                    and c.get("time_per_iteration_lower_bound_s"):
                axes[0].loglog(c["n_dof"], c["time_per_iteration_lower_bound_s"], "^",
                               mfc="white", color=line.get_color())
        done = [c for c in cs if "error" not in c]
        if done:
            axes[1].loglog([c["n_dof"] for c in done], [c["total_s"] for c in done], "o-",
                           color=line.get_color(), label=method)
            rss = [c["peak_rss_increase_mb"] for c in done]
            if all(r is not None for r in rss):
                axes[2].loglog([c["n_dof"] for c in done], rss, "o-", color=line.get_color(),
                               label=f"{method} RSS growth")
            axes[2].loglog([c["n_dof"] for c in done], [c["peak_tracemalloc_mb"] for c in done],
                           "x--", color=line.get_color(), label=f"{method} tracemalloc")
    titles = ("time per iteration, s (open: stopped at timeout; ^: lower bound)",
              "total time, s", "memory in the call, MB (RSS growth; x tracemalloc)")
    for ax, title in zip(axes, titles):
        ax.set_xlabel("DOFs")
        ax.set_title(title, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _file_digest(*names: str) -> dict:
    """Short SHA-256 of the estimator sources measured (they change under development)."""
    import hashlib

    import bayesupdate

    root = Path(bayesupdate.__file__).parent
    return {n: hashlib.sha256((root / n).read_bytes()).hexdigest()[:12] for n in names}


def _summary(case: dict) -> str:
    head = f"{case.get('n_dof', case['target_dofs']):>8d} {case['method']:>17s}"
    if "error" in case:
        tail = ""
        if "time_per_iteration_lower_bound_s" in case:
            tail = (f"  after {case['iterations_done']} iterations (the next one > "
                    f"{case['time_per_iteration_lower_bound_s']:.0f} s)")
        if "time_per_iteration_s" in case:
            tail = (f"  after {case['iterations_done']} iterations: "
                    f"{case['time_per_iteration_s']:.3f} s/it")
        return f"{head}  ERROR {case['error']}{tail}"
    return (f"{head}  it {case['iterations']:>3d} {'conv' if case['converged'] else 'NOT '}  "
            f"{case['time_per_iteration_s']:8.3f} s/it ({case['cpu_per_iteration_s']:7.3f} cpu)"
            f"  total {case['total_s']:8.2f} s"
            f"  rss +{case['peak_rss_increase_mb'] or float('nan'):7.1f} MB"
            f"  traced {case['peak_tracemalloc_mb']:8.1f} MB"
            f"  max|err| {100 * case['max_abs_rel_error']:.2f} %"
            f"  load {case['load_average'][1]:.1f}")


def main(sizes=DEFAULT_SIZES, out: str | Path = "benchmarks/results/peer.json",
         methods=METHODS, seed: int = 7, max_iter: int = 50, tol: float = 1e-6,
         timeout: float = 1800.0, figure: bool = True, append: bool = False,
         profile: bool = False) -> dict:
    """Run every (size, method) case, write the JSON (and a PNG beside it), return results.

    With ``append`` the cases of an existing ``out`` are kept (a case of the same
    target size and method is replaced).  With ``profile`` a cProfile of every
    estimator call is written beside ``out`` (``<stem>_<size>_<method>.prof``).
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    old = json.loads(out.read_text())["cases"] if append and out.exists() else []
    cases = []
    for size in sizes:
        for method in methods:
            prof = str(out.parent / f"{out.stem}_{size}_{method}.prof") if profile else None
            case = run_isolated(int(size), method, seed, max_iter, tol, timeout, prof)
            cases.append(case)
            print(_summary(case), flush=True)
    new_keys = {(c["target_dofs"], c["method"]) for c in cases}
    cases = [c for c in old if (c["target_dofs"], c["method"]) not in new_keys] + cases
    cases.sort(key=lambda c: (c["target_dofs"], METHODS.index(c["method"])))
    results = {
        "meta": {
            "python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "load_average_at_end": list(os.getloadavg()),
            "numpy": np.__version__, "seed": seed, "max_iter": max_iter, "tol": tol,
            "timeout_s": timeout, "n_modes": N_MODES, "sensor_dofs": 3 * 4 * SENSOR_LEVELS,
            "expected_mac": EXPECTED_MAC, "sigma_omega_rel": SIGMA_OMEGA_REL,
            "truth_range": TRUTH_RANGE, "prior_cov": PRIOR_COV,
            "sources": _file_digest(*SOURCES),
            "time": time.strftime("%Y-%m-%d %H:%M:%S"),
        },
        "cases": cases,
        "growth_exponents": growth_exponents(cases),
        "growth_exponents_cpu": growth_exponents(cases, "cpu_per_iteration_s"),
    }
    out.write_text(json.dumps(results, indent=1))
    if figure:
        plot(results, out.with_suffix(".png"))
    print("growth exponents (time per iteration ~ n^a):", results["growth_exponents"])
    print("growth exponents (cpu per iteration):", results["growth_exponents_cpu"])
    return results


if __name__ == "__main__":
    import signal
    import sys

    # SIGTERM as an exit, so that multiprocessing ends the daemonic worker
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=float, nargs="+", default=list(DEFAULT_SIZES),
                        help="target DOF counts (e.g. --sizes 1e3 3e3 for a quick run)")
    parser.add_argument("--out", default="benchmarks/results/peer.json")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--max-iter", type=int, default=50)
    parser.add_argument("--tol", type=float, default=1e-6,
                        help="relative-step tolerance, the same for every method")
    parser.add_argument("--timeout", type=float, default=1800.0,
                        help="seconds allowed to each estimator call")
    parser.add_argument("--append", action="store_true",
                        help="keep the other cases of an existing --out file")
    parser.add_argument("--profile", action="store_true",
                        help="write a cProfile of every estimator call beside --out")
    parser.add_argument("--no-figure", action="store_true")
    a = parser.parse_args()
    main([int(s) for s in a.sizes], a.out, a.methods, a.seed, a.max_iter, a.tol, a.timeout,
         not a.no_figure, a.append, a.profile)
