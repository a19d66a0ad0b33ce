"""Assembly and eigen-solution benchmark on a large 3D frame of Beam3D elements.

A rectangular grid of ``nx × ny × nz`` nodes joined by beams along the three
axes (a multi-storey space frame), clamped at the base (z = 0) so that there are
no rigid-body modes.  Times model building (element validation), sparse
assembly of K(p), M(p), evaluation at p, and the first ``n_modes`` modes by
shift-invert Lanczos (``scipy.sparse.linalg.eigsh``, sigma slightly negative,
with one SuperLU factorization of K − σM timed separately).  No dense n × n
matrix is formed.  The low spectrum of a long frame is clustered (the first 20
modes lie within a few per cent), so Lanczos needs several hundred solves.

Usage::

    python benchmarks/bench_assembly.py            # ~1e5 DOFs
    python benchmarks/bench_assembly.py 20000      # ~2e4 DOFs
"""

from __future__ import annotations

import argparse
import resource
import sys
import time

import numpy as np
import scipy.sparse.linalg as sla

from bayesupdate.fem import Model
from bayesupdate.fem.examples import space_frame

# 300 mm x 300 mm x 10 mm steel box section, N-mm-t-s units
TUBE = {"E": 2.0e5, "A": 1.16e4, "I1": 1.6e8, "I2": 1.6e8, "J": 2.4e8, "rho": 7.85e-9}
NY, NZ = 4, 6  # bays across, node levels (the base level is clamped)


def grid_shape(target_dofs: int) -> tuple[int, int, int]:
    """Grid ``(nx, NY, NZ)`` of a long low frame with about ``target_dofs`` free DOFs.

    A long building (many bays in x, a few across and up) keeps the matrices
    banded, as for the models the toolkit targets; a cube-like 3D grid would
    measure sparse-LU fill instead of assembly.
    """
    per_slice = 6 * NY * (NZ - 1)
    return max(2, round(target_dofs / per_slice)), NY, NZ


def build_frame(nx: int, ny: int, nz: int, bay: float = 3000.0) -> Model:
    """Space frame of ``nx*ny*nz`` nodes, beams along x, y, z, base clamped."""
    names = {"x": "beam-x", "y": "beam-y", "z": "column"}
    model = space_frame(nx, ny, nz, TUBE, group=lambda axis, i, j, k: names[axis], bay=bay)
    model.add_parameter("E_col", "E", group="column")
    model.add_parameter("I_beam", "I1", group="beam-x")
    return model


def peak_rss_mb() -> float:
    """Peak resident set size of this process in MB (Linux ru_maxrss is in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(target_dofs: int = 100_000, n_modes: int = 20) -> dict[str, float]:
    """Run the benchmark and return its timings (s), sizes and peak memory (MB)."""
    nx, ny, nz = grid_shape(target_dofs)
    t0 = time.perf_counter()
    model = build_frame(nx, ny, nz)
    t1 = time.perf_counter()
    pm = model.assemble()
    t2 = time.perf_counter()
    K, M = pm.stiffness(), pm.mass()
    t3 = time.perf_counter()
    sigma = -1.0  # (rad/s)^2: below the first eigenvalue, K - sigma M is positive definite
    lu = sla.splu((K - sigma * M).tocsc())
    t4 = time.perf_counter()
    n_solves = 0

    def solve(x):
        nonlocal n_solves
        n_solves += 1
        return lu.solve(np.asarray(x, dtype=float).ravel())

    op_inv = sla.LinearOperator(K.shape, matvec=solve, dtype=float)
    vals, _ = sla.eigsh(K, k=n_modes, M=M, sigma=sigma, which="LM", OPinv=op_inv)
    t5 = time.perf_counter()
    freqs = np.sqrt(np.sort(vals)) / (2 * np.pi)
    return {
        "n_dof": pm.n_dof, "n_elements": len(model.elements), "nnz_K": K.nnz,
        "build_s": t1 - t0, "assemble_s": t2 - t1,
        "assemble_us_per_element": (t2 - t1) / len(model.elements) * 1e6,
        "evaluate_s": t3 - t2, "splu_s": t4 - t3, "nnz_LU": lu.L.nnz + lu.U.nnz,
        "eigsh_s": t5 - t4, "n_solves": n_solves, "f1_hz": freqs[0], "f_last_hz": freqs[-1],
        "peak_rss_mb": peak_rss_mb(),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dofs", nargs="?", type=int, default=100_000, help="target DOF count")
    parser.add_argument("--modes", type=int, default=20)
    args = parser.parse_args()
    result = main(args.dofs, args.modes)
    for key, value in result.items():
        print(f"{key:>24s}: {value:.4g}" if isinstance(value, float) else f"{key:>24s}: {value}")
    sys.exit(0)
