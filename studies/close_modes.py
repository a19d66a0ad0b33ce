"""Close and repeated modes at scale: a symmetric lattice tower, 12 replicates (issue 28).

Towers with a square plan have their bending modes in repeated (or, with a
little asymmetry, near-repeated) x/y pairs.  This study builds such a tower,
one it was not developed on — a 4 × 4-node square plan of Beam3D columns
(equal I about both axes) and floor beams, with X-bracing (Bar) on the four
faces, 31 storeys of 3 m, clamped base: 2,976 DOFs — and measures, by Monte
Carlo over noisy replicate tests, bias and 95 % coverage of the default
estimator with and without the subspace fit of close modes
(``close_modes``, :mod:`bayesupdate.modalfit.clusters`).

Parameters: E of the columns and of the bracing in the lower, middle and
upper thirds (6, prior COV 30 %; the truth of each replicate drawn from the
prior as in ``studies/consistency_at_scale.py``).  Sensors: ux, uy, uz at the
four corners of 8 levels (96).  Test data: the 12 lowest modes with Appendix
noise (σ_ω = 0.2 % of the first circular frequency, E[MAC] = 0.999).  With
``--skew 0`` the plan is exactly square (pairs 0.0 % apart: the model's and
the test's pair shapes are arbitrary bases of each pair's plane); with the
default ``--skew 5e-4`` its y-bays are 0.05 % longer (pairs 0.03–0.05 % apart,
closer than the frequency noise for the lower pairs).  The 12th mode is one
member of a pair, its twin not measured.

Run ``python studies/close_modes.py`` (12 replicates per case; about an hour
on one core) to print the table and write ``studies/results/close_modes.json``;
``--quick`` for three replicates.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from consistency_at_scale import replicate  # noqa: E402

from bayesupdate.estimate.update import update  # noqa: E402
from bayesupdate.fem.elements import Bar, Beam3D  # noqa: E402
from bayesupdate.fem.model import Model  # noqa: E402
from bayesupdate.io.outputs import write_json  # noqa: E402

COLUMN = {"E": 2.0e5, "A": 1.2e4, "I1": 1.2e8, "I2": 1.2e8, "J": 2.4e8, "rho": 7.85e-9}
BEAM = {"E": 2.0e5, "A": 6.0e3, "I1": 0.8e8, "I2": 0.8e8, "J": 1.6e8, "rho": 7.85e-9}
BRACE = {"E": 2.0e5, "A": 2.0e3, "rho": 7.85e-9}
PLAN = 4  # nodes along x and y
BAY = 3000.0  # mm
PRIOR_COV = 0.3
N_MODES = 12


def node(i: int, j: int, k: int) -> int:
    """Node number of plan position (i, j) at level k."""
    return 1 + i + PLAN * (j + PLAN * k)


def lattice_tower(levels: int = 31, skew: float = 5e-4) -> Model:
    """The braced square-plan tower (module docstring); y-bays longer by ``skew`` (relative)."""
    m = Model(name=f"lattice-tower-{levels}")

    def zone(k):
        return min(3 * k // levels, 2)

    for k in range(levels + 1):
        for j in range(PLAN):
            for i in range(PLAN):
                m.add_node(node(i, j, k), i * BAY, j * BAY * (1.0 + skew), k * BAY)
    eid = 0

    def add(element):
        nonlocal eid
        m.add(element)

    for k in range(levels + 1):
        for j in range(PLAN):
            for i in range(PLAN):
                a = node(i, j, k)
                if k < levels:
                    eid += 1
                    add(Beam3D(eid, (a, node(i, j, k + 1)), dict(COLUMN), group=f"col{zone(k)}",
                               v=(1.0, 0.0, 0.0)))
                if k == 0:
                    continue
                for di, dj in ((1, 0), (0, 1)):
                    if i + di < PLAN and j + dj < PLAN:
                        eid += 1
                        add(Beam3D(eid, (a, node(i + di, j + dj, k)), dict(BEAM), group="beam",
                                   v=(0.0, 0.0, 1.0)))
        if k == levels:
            continue
        faces = ([((i, j), (i + 1, j)) for i in range(PLAN - 1) for j in (0, PLAN - 1)]
                 + [((i, j), (i, j + 1)) for j in range(PLAN - 1) for i in (0, PLAN - 1)])
        for (i0, j0), (i1, j1) in faces:
            for a, b in ((node(i0, j0, k), node(i1, j1, k + 1)),
                         (node(i1, j1, k), node(i0, j0, k + 1))):
                eid += 1
                add(Bar(eid, (a, b), dict(BRACE), group=f"brace{zone(k)}"))
    for j in range(PLAN):
        for i in range(PLAN):
            m.fix(node(i, j, 0))
    for z, where in enumerate(("lower", "middle", "upper")):
        m.add_parameter(f"E_col{z}", "E", group=f"col{z}", prior_cov=PRIOR_COV,
                        description=f"E of the {where}-third columns")
        m.add_parameter(f"E_brace{z}", "E", group=f"brace{z}", prior_cov=PRIOR_COV,
                        description=f"E of the {where}-third face bracing")
    return m


def sensors(levels: int = 31) -> list[tuple[int, str]]:
    """ux, uy, uz at the four plan corners of 8 levels (96 DOFs)."""
    ks = np.unique(np.round(np.linspace(levels / 8, levels, 8))).astype(int)
    corners = ((0, 0), (PLAN - 1, 0), (0, PLAN - 1), (PLAN - 1, PLAN - 1))
    return [(node(i, j, int(k)), lab) for k in ks for i, j in corners
            for lab in ("ux", "uy", "uz")]


def run_case(levels: int, skew: float, close_modes: bool, n_rep: int, seed0: int = 0) -> dict:
    """Replicates of one case: z per parameter, coverage, χ² p, convergence, time."""
    pm = lattice_tower(levels, skew).assemble()
    dofs = pm.dofs.indices(sensors(levels))
    rows = []
    for seed in range(seed0, seed0 + n_rep):
        truth, test = replicate(pm, dofs, N_MODES, seed)
        t0 = time.process_time()
        try:
            r = update(pm, test, search="off", close_modes=close_modes)
        except Exception as exc:  # a study records what a user gets, failures included
            rows.append({"seed": seed, "error": str(exc).splitlines()[0]})
            continue
        sd = np.sqrt(np.diag(r.covariance))
        z = (r.estimate - truth) / sd
        g = r.goodness_of_fit
        rows.append({"seed": seed, "z": z.tolist(), "converged": bool(r.converged),
                     "iterations": int(r.iterations), "chi2_p": float(g.p_value),
                     "cpu_s": time.process_time() - t0,
                     "clusters": r.diagnostics.clusters, "reason": r.reason})
        print(f"  seed {seed}: {rows[-1]['cpu_s']:.0f} CPU-s, it {r.iterations}, "
              f"conv {r.converged}, chi2 p {g.p_value:.3g}, max|z| {np.abs(z).max():.2f}",
              flush=True)
    ok = [row for row in rows if "z" in row]
    z = np.array([row["z"] for row in ok]) if ok else np.zeros((0, pm.n_params))
    return {
        "n_dof": pm.n_dof, "skew": skew, "close_modes": close_modes, "replicates": rows,
        "names": pm.names,
        "mean_z": z.mean(axis=0).tolist() if ok else None,
        "mean_z_se": (1.0 / np.sqrt(max(len(ok), 1))),
        "coverage95": float(np.mean(np.abs(z) <= 1.959964)) if ok else None,
        "converged": float(np.mean([row["converged"] for row in ok])) if ok else 0.0,
        "failed": len(rows) - len(ok),
        "median_cpu_s": float(np.median([row["cpu_s"] for row in ok])) if ok else None,
    }


def main(argv: list[str] | None = None) -> None:
    """Run the cases (module docstring) and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="three replicates per case")
    ap.add_argument("--replicates", type=int, default=12)
    ap.add_argument("--levels", type=int, default=31)
    ap.add_argument("--skew", type=float, nargs="+", default=[0.0, 5e-4])
    ap.add_argument("--individual", type=int, default=4,
                    help="replicates with close_modes=False (the old fit), per skew")
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).resolve().parent / "results" / "close_modes.json")
    args = ap.parse_args(argv)
    n = 3 if args.quick else args.replicates
    cases = []
    for skew in args.skew:
        for close in (True, False):
            n_rep = n if close else min(n, args.individual)
            if not n_rep:
                continue
            print(f"skew {skew:g}, close_modes={close}: {n_rep} replicates", flush=True)
            cases.append(run_case(args.levels, skew, close, n_rep))
    print(f"\n{'skew':>7} {'close_modes':>11} {'n':>3} {'failed':>6} {'conv':>5} "
          f"{'cover95':>7} {'max|mean z|':>11} {'CPU-s':>6}")
    for c in cases:
        mz = max(abs(v) for v in c["mean_z"]) if c["mean_z"] else float("nan")
        print(f"{c['skew']:>7g} {c['close_modes']!s:>11} {len(c['replicates']):>3} "
              f"{c['failed']:>6} {c['converged']:>5.2f} "
              f"{(c['coverage95'] if c['coverage95'] is not None else float('nan')):>7.3f} "
              f"{mz:>11.2f} {(c['median_cpu_s'] or float('nan')):>6.0f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, {"study": "close_modes", "cases": cases})
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
