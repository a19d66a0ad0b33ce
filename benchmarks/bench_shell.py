"""Shell benchmark: fill-reducing orderings and the estimators on a double-layer space grid.

Issue 32: on a shell-like 98,754-DOF double-layer grid the default estimator
spent more than 30 CPU-minutes in its first sparse LU (SuperLU with the
``MMD_AT_PLUS_A`` ordering), while the same matrix factors in seconds with
COLAMD.  This script builds such grids at any size and puts side by side, in
one run,

* the sparse LU of K − σM with σ = λ₁/2 (the constrained estimator's start,
  ``LatentProblem.start_fit``, at the nominal parameters) and of one bordered matrix
  [[K − λM, −Mφ], [−φᵀM, 0]] (``modalfit.bordered.ModeSolver``) under each
  ordering tested: factor time (medians of interleaved repeats), nnz(L + U),
  the time of a re-factor in the ordering found (what the estimator does for
  every later factor of the same pattern), one solve, and the peak resident
  memory of the factor;
* the default update (``constrained``) against ``method="eigensensitivity"``
  on perfect data: wall time, CPU time, peak memory, iterations and the largest
  relative error of the estimate.

Orderings: ``default`` (:func:`bayesupdate.modal.factor.splu_symmetric` as
shipped), SuperLU's own ``MMD_AT_PLUS_A``, ``MMD_ATA`` and ``COLAMD`` (symmetric
static pivoting, as ``splu_symmetric`` uses them), and ``METIS``
(:func:`bayesupdate.modal.factor.nested_dissection`: METIS by ``pymetis``
on the graph of the nodes, dense border columns last, passed as a pre-permuted
matrix in NATURAL order).  ``default`` before this script's change was
``MMD_AT_PLUS_A``; now it is ``METIS`` on 2-D-like patterns and ``MMD_AT_PLUS_A``
on banded ones (:func:`bayesupdate.modal.factor.fill_reducing_ordering`).

The model (:func:`double_layer_grid`) is a square-on-square offset
double-layer grid, units N, mm, t, s: a top layer of (nx + 1) × (ny + 1)
nodes at 3 m spacing, a bottom layer of nx × ny nodes under the centres of the
top squares, 2.1 m below; top and bottom chords are Beam3D tubes along x and
y, each bottom node is tied to the four top nodes around it by Bar diagonals,
and each top node carries a roof mass (LumpedMass), the nodes of the third
of the plan at the smallest x in the group ``plant`` (a plant zone).  The top layer is a
shallow barrel vault (rise 1/10 of the span across y), so that membrane and
bending act together as in a shell.  The perimeter top nodes are pinned
(translations fixed).  The plan is about 1.4 : 1 so that the plate-like modes
are not repeated.  About 12 nx ny DOFs: ``--dofs`` sets nx, ny.

Parameters (prior COV 30 %): ``E_top``, ``E_bottom``, ``E_diag`` (moduli of the
top chords, bottom chords and diagonals) and ``m_plant`` (the plant zone's roof
mass; a parameter on all the mass would trade off against the three moduli).  The
truth is drawn within ±20 % of nominal; the data are the 12 lowest modes at 96
sensor DOFs (ux, uy, uz at 32 top nodes on an 8 × 4 grid), without noise (the
estimate should be the truth), with the noise model of
``benchmarks/bench_peer.py`` (E[MAC] = 0.999, σ_ω = 0.2 % of ω₁) for the weights.

``--model tower`` runs the orderings on the frame tower of
``benchmarks/bench_peer.py`` instead (72 DOFs per storey), where the
``MMD_AT_PLUS_A`` ordering was tuned.

Each measurement runs in a forked child (its memory figure is its own; one
that exceeds ``--timeout`` is stopped and reported as such).  One BLAS thread.

Usage::

    python benchmarks/bench_shell.py                              # 10^4 DOFs
    python benchmarks/bench_shell.py --dofs 1e5                   # issue 32's size
    python benchmarks/bench_shell.py --dofs 1e5 --model tower --no-update
    python benchmarks/bench_shell.py --dofs 1e6 --orderings default METIS --repeats 1 --no-update
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing as mp  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402
from _memory import rss_reset, vm  # noqa: E402

from bayesupdate.estimate.update import update  # noqa: E402
from bayesupdate.fem import Bar, Beam3D, LumpedMass, Model, ParametricModel  # noqa: E402
from bayesupdate.fem.examples import frame_tower, measured_dofs  # noqa: E402
from bayesupdate.measured import TestModes  # noqa: E402
from bayesupdate.modal import solve_modes  # noqa: E402
from bayesupdate.modal.factor import splu_symmetric  # noqa: E402
from bayesupdate.modalfit.bordered import bordered  # noqa: E402

BAY = 3000.0  # mm, top-layer grid spacing
DEPTH = 2100.0  # mm, between the layers
RISE = 0.1  # vault rise / span (across y)
ASPECT = 1.4  # plan nx / ny
#: Tube sections (N, mm, t): chords 139.7 x 6.3, diagonals 88.9 x 4.0 (area only).
CHORD = {"E": 2.1e5, "A": 2.64e3, "I1": 5.89e6, "I2": 5.89e6, "J": 1.18e7, "rho": 7.85e-9}
DIAGONAL = {"E": 2.1e5, "A": 1.07e3, "rho": 7.85e-9}
ROOF_MASS = 0.9  # t per top node: 1 kN/m^2 on 9 m^2
N_MODES = 12
SENSOR_GRID = (8, 4)  # top nodes along x, y: 32 x (ux, uy, uz) = 96 sensor DOFs
EXPECTED_MAC = 0.999
SIGMA_OMEGA_REL = 0.002
TRUTH_RANGE = 0.2
PRIOR_COV = 0.3
SCIPY_ORDERINGS = ("MMD_AT_PLUS_A", "MMD_ATA", "COLAMD")
ORDERINGS = ("default", *SCIPY_ORDERINGS, "METIS")


# ------------------------------------------------------------------- model
def grid_bays(target_dofs: float) -> tuple[int, int]:
    """Bays (nx, ny) of a :func:`double_layer_grid` of about ``target_dofs`` DOFs."""
    ny = max(4, round(np.sqrt(target_dofs / (12.0 * ASPECT))))
    return max(SENSOR_GRID[0] + 1, round(ASPECT * ny)), ny


def _top(i: int, j: int, nx: int) -> int:
    return 1 + i + (nx + 1) * j


def _bottom(i: int, j: int, nx: int, ny: int) -> int:
    return 1 + (nx + 1) * (ny + 1) + i + nx * j


def double_layer_grid(nx: int, ny: int) -> Model:
    """A square-on-square offset double-layer grid of ``nx × ny`` top bays, pinned perimeter.

    Parameters
    ----------
    nx, ny : int
        Top-layer bays along x and y (≥ 2); nodes ``1 ..`` of the top layer
        row by row (x fastest), then the bottom layer.

    Returns
    -------
    Model
        Four parameters ``E_top``, ``E_bottom``, ``E_diag``, ``m_plant`` (prior COV 30 %).
    """
    model = Model(name=f"double-layer grid {nx}x{ny}")
    span = ny * BAY

    def height(y: float) -> float:  # barrel vault across y
        return 4.0 * RISE * span * (y / span) * (1.0 - y / span)

    for j in range(ny + 1):
        for i in range(nx + 1):
            model.add_node(_top(i, j, nx), i * BAY, j * BAY, DEPTH + height(j * BAY))
    for j in range(ny):
        for i in range(nx):
            y = (j + 0.5) * BAY
            model.add_node(_bottom(i, j, nx, ny), (i + 0.5) * BAY, y, height(y))
    eid = 0

    def chord(a: int, b: int, group: str) -> None:
        nonlocal eid
        eid += 1
        model.add(Beam3D(eid, (a, b), dict(CHORD), group=group, v=(0.0, 0.0, 1.0)))

    for j in range(ny + 1):
        for i in range(nx + 1):
            if i < nx:
                chord(_top(i, j, nx), _top(i + 1, j, nx), "top")
            if j < ny:
                chord(_top(i, j, nx), _top(i, j + 1, nx), "top")
    for j in range(ny):
        for i in range(nx):
            b = _bottom(i, j, nx, ny)
            if i + 1 < nx:
                chord(b, _bottom(i + 1, j, nx, ny), "bottom")
            if j + 1 < ny:
                chord(b, _bottom(i, j + 1, nx, ny), "bottom")
            for di, dj in ((0, 0), (1, 0), (0, 1), (1, 1)):
                eid += 1
                model.add(Bar(eid, (b, _top(i + di, j + dj, nx)), dict(DIAGONAL), group="diag"))
    for j in range(ny + 1):
        for i in range(nx + 1):
            eid += 1
            zone = "plant" if 3 * i < nx else "roof"
            model.add(LumpedMass(eid, (_top(i, j, nx),), {"m": ROOF_MASS}, group=zone))
            if i in (0, nx) or j in (0, ny):
                model.fix(_top(i, j, nx), ("ux", "uy", "uz"))
    for name, prop, group, what in (("E_top", "E", "top", "top chords"),
                                    ("E_bottom", "E", "bottom", "bottom chords"),
                                    ("E_diag", "E", "diag", "diagonals"),
                                    ("m_plant", "m", "plant", "plant-zone roof mass")):
        model.add_parameter(name, prop, group=group, prior_cov=PRIOR_COV,
                            description=f"{prop} of the {what}")
    return model


def grid_sensors(nx: int, ny: int) -> list[tuple[int, str]]:
    """ux, uy, uz at 32 interior top nodes on an 8 × 4 grid (96 sensor DOFs)."""
    ii = np.unique(np.round(np.linspace(1, nx - 1, SENSOR_GRID[0])).astype(int))
    jj = np.unique(np.round(np.linspace(1, ny - 1, SENSOR_GRID[1])).astype(int))
    return [(_top(int(i), int(j), nx), lab) for j in jj for i in ii for lab in ("ux", "uy", "uz")]


def build(kind: str, target_dofs: float) -> tuple[ParametricModel, list[tuple[int, str]], dict]:
    """The assembled model of ``kind`` (``"grid"`` or ``"tower"``), its sensors and a summary."""
    if kind == "tower":
        levels = max(8, round(target_dofs / 72))
        model, sensors = frame_tower(levels), measured_dofs("frame-tower", levels=levels)
        info = {"model": f"frame tower, {levels} storeys"}
    else:
        nx, ny = grid_bays(target_dofs)
        model, sensors = double_layer_grid(nx, ny), grid_sensors(nx, ny)
        info = {"model": f"double-layer grid {nx} x {ny} bays"}
    pm = model.assemble()
    info.update(n_dof=pm.n_dof, nnz_K=int(pm.stiffness().nnz))
    return pm, sensors, info


def make_test(pm: ParametricModel, sensors, seed: int) -> tuple[TestModes, np.ndarray, dict]:
    """Perfect test modes at a truth within ±20 % of nominal (deterministic in ``seed``)."""
    rng = np.random.default_rng(seed)
    truth = 1.0 + TRUTH_RANGE * rng.uniform(-1.0, 1.0, pm.n_params)
    dofs = pm.dofs.indices(sensors)
    sol = solve_modes(pm.stiffness(truth), pm.mass(truth), N_MODES)
    sigma_omega = SIGMA_OMEGA_REL * 2.0 * np.pi * sol.frequencies_hz[0]
    test = TestModes(sol.frequencies_hz, sol.shapes[dofs], dofs, sigma_omega=sigma_omega,
                     expected_mac=EXPECTED_MAC, meta={"truth": truth.tolist()})
    gaps = np.diff(sol.eigenvalues) / sol.eigenvalues[1:]
    return test, truth, {"f_true_hz": [round(float(f), 4) for f in sol.frequencies_hz],
                         "min_rel_eigen_gap": float(gaps.min())}


# ------------------------------------------------------------ measurements
def _in_child(fn, timeout: float):
    """``fn()`` in a forked child: ``(result, peak RSS growth in MB)`` or an error string."""
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)

    def run():
        try:
            before = vm("VmRSS")
            reset = rss_reset()
            out = fn()
            peak = vm("VmHWM") if reset else resource.getrusage(
                resource.RUSAGE_SELF).ru_maxrss / 1024.0
            child.send((out, peak - before if peak and before else None))
        except Exception as err:  # reported in the table, not swallowed
            child.send(f"{type(err).__name__}: {err}")

    proc = ctx.Process(target=run, daemon=True)
    proc.start()
    if parent.poll(timeout):
        out = parent.recv()
        proc.join()
        return out
    proc.terminate()  # our own child, by its handle
    proc.join()
    return f"stopped after {timeout:.0f} s"


    return None


def factor(A: sp.csc_matrix, ordering: str) -> dict:
    """Time and fill of the symmetric static-pivoting LU of A under ``ordering``."""
    t0 = time.perf_counter()
    if ordering == "default":
        lu = splu_symmetric(A)
    elif ordering == "METIS":
        from bayesupdate.modal.factor import nested_dissection

        lu = splu_symmetric(A, ordering=nested_dissection(A))
    else:
        lu = _SuperLU(A, ordering)
    t_factor = time.perf_counter() - t0
    q = lu.ordering
    t0 = time.perf_counter()
    again = splu_symmetric(A, ordering=q)
    t_refactor = time.perf_counter() - t0
    b = np.linspace(1.0, 2.0, A.shape[0])
    t0 = time.perf_counter()
    x = again.solve(b)
    t_solve = time.perf_counter() - t0
    inner = getattr(lu, "lu", lu)
    return {"factor_s": t_factor, "refactor_s": t_refactor, "solve_s": t_solve,
            "nnz_LU": int(inner.L.nnz + inner.U.nnz),
            "residual": float(np.abs(A @ x - b).max() / np.abs(b).max())}


class _SuperLU:
    """SuperLU's static-pivoting LU in its own ordering ``permc_spec`` (as splu_symmetric's)."""

    def __init__(self, A: sp.csc_matrix, permc_spec: str):
        self.lu = spla.splu(sp.csc_matrix(A), permc_spec=permc_spec, diag_pivot_thresh=0.0,
                            options={"SymmetricMode": True})
        self.ordering = np.argsort(self.lu.perm_c)


def orderings_table(matrices: dict, orderings, repeats: int, timeout: float) -> list[dict]:
    """Medians over ``repeats`` interleaved runs of :func:`factor` per matrix and ordering."""
    rows = {(m, o): [] for m in matrices for o in orderings}
    dead: set = set()
    for _ in range(repeats):
        for name, A in matrices.items():
            for o in orderings:
                if (name, o) in dead:
                    continue
                out = _in_child(lambda A=A, o=o: factor(A, o), timeout)
                if isinstance(out, str):
                    dead.add((name, o))
                    rows[(name, o)].append({"error": out})
                    continue
                rec, rss = out
                rows[(name, o)].append({**rec, "rss_mb": rss})
                print(f"  {name} {o}: {rec['factor_s']:.2f} s", file=sys.stderr, flush=True)
    table = []
    for (name, o), runs in rows.items():
        ok = [r for r in runs if "error" not in r]
        row = {"matrix": name, "ordering": o, "repeats": len(ok)}
        if ok:
            for key in ("factor_s", "refactor_s", "solve_s", "rss_mb"):
                vals = [r[key] for r in ok if r[key] is not None]
                row[key] = float(np.median(vals)) if vals else None
            row["nnz_LU"], row["residual"] = ok[0]["nnz_LU"], max(r["residual"] for r in ok)
        if len(ok) < len(runs):
            row["error"] = next(r["error"] for r in runs if "error" in r)
        table.append(row)
    return table


def run_update(pm: ParametricModel, test: TestModes, truth: np.ndarray, method: str,
               tol: float, max_iter: int) -> dict:
    """One estimator call: wall and CPU time, tracemalloc peak, iterations, error."""
    tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    res = update(pm, test, method=method, tol=tol, max_iter=max_iter)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    _, traced = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    out = {"method": method, "wall_s": wall, "cpu_s": cpu, "traced_mb": traced / 2**20,
           "iterations": int(res.iterations), "converged": bool(res.converged),
           "max_rel_error": float(np.max(np.abs(res.estimate - truth) / truth))}
    d = res.diagnostics
    if hasattr(d, "factorizations"):
        out["factorizations"] = int(d.factorizations)
    return out


# -------------------------------------------------------------------- main
def _fmt(x, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def main(dofs: float = 1e4, kind: str = "grid", orderings=ORDERINGS, repeats: int = 3,
         methods=("constrained", "eigensensitivity"), seed: int = 7, tol: float = 1e-6,
         max_iter: int = 50, timeout: float = 1800.0, out: str | None = None) -> dict:
    """Build the model, print and return the orderings table and the estimator runs."""
    t0 = time.perf_counter()
    pm, sensors, info = build(kind, dofs)
    if methods:  # 12 modes only where they are used (an eigen-solution at 10^6 DOFs is long)
        test, truth, modes = make_test(pm, sensors, seed)
        info.update(modes)
    info["build_s"] = time.perf_counter() - t0
    print(json.dumps(info), flush=True)
    K, M = pm.stiffness(), pm.mass()
    sol = solve_modes(K, M, 1)
    matrices = {"K - sigma M": sp.csc_matrix(K - 0.5 * float(sol.eigenvalues[0]) * M),
                "bordered": bordered(K, M, float(sol.eigenvalues[0]),
                                     np.asarray(M @ sol.shapes[:, 0]))}
    table = orderings_table(matrices, orderings, repeats, timeout) if orderings else []
    print(f"{'matrix':<12s} {'ordering':<14s} {'factor s':>9s} {'refactor s':>10s} "
          f"{'solve s':>8s} {'nnz(L+U)':>10s} {'RSS+ MB':>8s}  residual")
    for r in table:
        print(f"{r['matrix']:<12s} {r['ordering']:<14s} {_fmt(r.get('factor_s'), '9.2f')} "
              f"{_fmt(r.get('refactor_s'), '10.2f')} {_fmt(r.get('solve_s'), '8.3f')} "
              f"{_fmt(r.get('nnz_LU'), '10.3g')} {_fmt(r.get('rss_mb'), '8.0f')}  "
              f"{_fmt(r.get('residual'), '.1e')} {r.get('error', '')}", flush=True)
    runs = []
    for method in methods:
        res = _in_child(lambda m=method: run_update(pm, test, truth, m, tol, max_iter), timeout)
        rec = {"method": method, "error": res} if isinstance(res, str) else {**res[0],
                                                                              "rss_mb": res[1]}
        runs.append(rec)
        if "error" in rec:
            print(f"{method:<17s} ERROR {rec['error']}", flush=True)
        else:
            print(f"{method:<17s} wall {rec['wall_s']:8.1f} s  cpu {rec['cpu_s']:8.1f} s  "
                  f"RSS+ {_fmt(rec['rss_mb'], '7.0f')} MB  traced {rec['traced_mb']:7.0f} MB  "
                  f"it {rec['iterations']:3d} {'conv' if rec['converged'] else 'NOT '}  "
                  f"max rel err {rec['max_rel_error']:.1e}  "
                  f"LUs {rec.get('factorizations', '-')}", flush=True)
    result = {"info": info, "orderings": table, "updates": runs}
    if out:
        with open(out, "w") as fh:
            json.dump(result, fh, indent=1)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dofs", type=float, default=1e4,
                        help="target DOF count (1e3 ... 1e5; 1e6 with --no-update)")
    parser.add_argument("--model", choices=("grid", "tower"), default="grid")
    parser.add_argument("--orderings", nargs="*", default=list(ORDERINGS), choices=ORDERINGS)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--methods", nargs="*", default=["constrained", "eigensensitivity"])
    parser.add_argument("--no-update", action="store_true", help="orderings only")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--tol", type=float, default=1e-6)
    parser.add_argument("--max-iter", type=int, default=50)
    parser.add_argument("--timeout", type=float, default=1800.0,
                        help="seconds allowed to each factorization and estimator call")
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    a = parser.parse_args()
    main(a.dofs, a.model, tuple(a.orderings), a.repeats, () if a.no_update else a.methods,
         a.seed, a.tol, a.max_iter, a.timeout, a.out)
