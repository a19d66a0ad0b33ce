"""Table 2 and Fig. 1 analog: convergence of the estimators on the planar truss.

Problem (Alvin 1997, Sec. V.A): a free–free planar truss with 44 translational
DOFs, 7 of them measured, the first five flexible modes, and the elastic
moduli of two element groups in error (truth 0.6 and 1.4 times nominal).  The
test data are perfect, so the Bayesian weights are not used (Q_i = I, no
prior): the methods differ only in the curvature (basic, consistent β,
Gauss–Newton) and in the weighting W (identity, K⁺ held, K⁺ updated).

The paper's Table 2 had 180 iterations for the basic SB-EBE, 25 for the
consistent linearization with β = 0.95 and W = I, 8 with W = K⁺ held and 9 with
W = K⁺ updated; β = 1 diverged.  Our truss geometry differs (the paper does not
give it), so compare ratios.

Run ``python studies/truss_convergence.py`` to print the table and write
``studies/results/truss_convergence.png``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from bayesupdate.estimate.update import update
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.measured import simulate

TRUTH = (0.6, 1.4)

#: (label, method, beta, weighting) rows of the Table 2 analog.
ROWS = (
    ("basic SB-EBE", "basic", None, "identity"),
    ("consistent b=0.95, W=I", "consistent", 0.95, "identity"),
    ("consistent b=0.95, W=K+ held", "consistent", 0.95, "flexibility"),
    ("consistent b=0.95, W=K+ updated", "consistent", 0.95, "flexibility-updated"),
    ("consistent b=1, W=I", "consistent", 1.0, "identity"),
    ("gauss-newton, W=I", "gauss-newton", None, "identity"),
    ("gauss-newton, W=K+ held", "gauss-newton", None, "flexibility"),
)


def main(max_iter: int = 2000, tol: float = 1e-8, repeats: int = 3) -> list[dict]:
    """Run every row and return its iterations, wall time and final error.

    Parameters
    ----------
    max_iter : int
        Iteration limit of every run.
    tol : float
        Relative-step convergence threshold (the same for all rows).
    repeats : int
        Timing repeats; the median wall time is reported.

    Returns
    -------
    list of dict
        One dict per row: ``label, method, beta, weighting, converged,
        iterations, time_s, max_rel_error, estimate, history``.
    """
    model = example("planar-truss").assemble()
    dofs = model.dofs.indices(measured_dofs("planar-truss"))
    truth = np.array(TRUTH)
    test = simulate(model, dofs, 5, truth=truth, replicates=1,
                    rng=np.random.default_rng(0))[0]
    rows = []
    for label, method, beta, weighting in ROWS:
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = update(model, test, method=method, beta=beta if beta is not None else 0.95,
                         weighting=weighting, max_iter=max_iter, tol=tol)
            times.append(time.perf_counter() - t0)
        err = float(np.max(np.abs(res.estimate - truth) / truth))
        rows.append({
            "label": label, "method": method, "beta": beta, "weighting": weighting,
            "converged": res.converged, "reason": res.reason, "iterations": res.iterations,
            "time_s": float(np.median(times)), "max_rel_error": err,
            "estimate": res.estimate.tolist(),
            "history": [model.initial.tolist()] + [h.p.tolist() for h in res.history],
        })
    return rows


def format_table(rows: list[dict]) -> str:
    """The Table 2 analog as text."""
    lines = [f"{'Method':<34}{'iterations':>11}{'time, s':>10}{'max rel. error':>16}  note"]
    for r in rows:
        note = "" if r["converged"] else "not converged"
        if r["converged"] and r["max_rel_error"] > 1e-6:
            note = "converged to another stationary point"
        lines.append(f"{r['label']:<34}{r['iterations']:>11d}{r['time_s']:>10.3f}"
                     f"{r['max_rel_error']:>16.2e}  {note}")
    return "\n".join(lines)


def plot(rows: list[dict], path: Path) -> None:
    """Fig. 1 analog: parameter history of every method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
    for r in rows:
        hist = np.array(r["history"])
        for j, ax in enumerate(axes):
            ax.plot(np.arange(hist.shape[0]), hist[:, j], label=r["label"])
    for j, ax in enumerate(axes):
        ax.axhline(TRUTH[j], color="k", lw=0.8, ls="--")
        ax.set_xscale("symlog", linthresh=10)
        ax.set_xlim(left=0)
        ax.set_xlabel("iteration")
        ax.set_ylabel(f"E{j + 1} / nominal")
    axes[1].legend(fontsize=7)
    fig.suptitle("Planar truss: convergence of the parameters (Fig. 1 analog)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    result_rows = main()
    print(format_table(result_rows))
    out = Path(__file__).resolve().parent / "results" / "truss_convergence.png"
    plot(result_rows, out)
    out.with_suffix(".json").write_text(json.dumps(result_rows, indent=1))
    print(f"wrote {out}", file=sys.stderr)
