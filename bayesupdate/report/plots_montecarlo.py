"""Figures of a Monte Carlo noise experiment (:mod:`bayesupdate.experiments.montecarlo`).

* ``estimates.png`` — per parameter, the histogram of the estimates with the
  normal densities N(p_true, σ̄²) of the paper's Eq. 36 (σ̄ its mean reported
  std), of the Gauss–Newton form and of the calibrated sandwich.
* ``coverage.png`` — coverage of the intervals p̂ ± z σ̂ against the nominal
  level, with the ±2 binomial standard error band of a calibrated form.

matplotlib is imported here only, with the Agg canvas (no display needed).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy import stats

__all__ = ["plot_montecarlo"]

_LABELS = {"laplace": "Eq. 36 (Laplace)", "gauss_newton": "Gauss-Newton",
           "calibrated": "calibrated (sandwich)"}
_STYLES = {"laplace": {"color": "C3", "ls": "--", "lw": 2.0},
           "gauss_newton": {"color": "C1", "ls": "-", "lw": 1.2},
           "calibrated": {"color": "C0", "ls": "-", "lw": 1.8}}


def plot_montecarlo(result, out_dir: str | os.PathLike) -> list[Path]:
    """Write ``estimates.png`` and ``coverage.png`` of ``result`` into ``out_dir``.

    Parameters
    ----------
    result : MonteCarloResult
    out_dir : path-like
        Existing directory.

    Returns
    -------
    list of Path
        The files written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..experiments.montecarlo import FORMS

    out_dir = Path(out_dir)
    names = result.names
    n_p = len(names)
    ok = result.converged
    est = result.estimates[ok]
    written = []

    fig = Figure(figsize=(4.2 * n_p, 3.4) if n_p <= 4 else (16, 3.2 * ((n_p + 3) // 4)))
    FigureCanvasAgg(fig)
    cols = min(n_p, 4)
    rows = (n_p + cols - 1) // cols
    for j, name in enumerate(names):
        ax = fig.add_subplot(rows, cols, j + 1)
        e = est[:, j] if est.size else np.array([])
        p = result.parameters[j]
        if e.size:
            ax.hist(e, bins=max(10, min(50, e.size // 10)), density=True, color="0.8",
                    edgecolor="0.5", label=f"estimates (n={e.size})")
            spread = max(np.ptp(e), 1e-12)
            x = np.linspace(e.min() - 0.3 * spread, e.max() + 0.3 * spread, 300)
            for form in FORMS:
                s = p.forms[form].mean_std
                if np.isfinite(s) and s > 0:
                    ax.plot(x, stats.norm.pdf(x, p.truth, s), label=_LABELS[form],
                            **_STYLES[form])
        ax.axvline(p.truth, color="k", ls=":", lw=1, label="truth")
        ax.set_xlabel(name)
        ax.set_ylabel("density")
        if j == 0:
            ax.legend(fontsize=7)
    fig.suptitle(f"{result.replicates} replicates: estimates and reported densities")
    fig.tight_layout()
    path = out_dir / "estimates.png"
    fig.savefig(path, dpi=110)
    written.append(path)

    levels = np.linspace(0.05, 0.99, 40)
    fig = Figure(figsize=(4.2 * cols, 3.6 * rows))
    FigureCanvasAgg(fig)
    n = max(int(ok.sum()), 1)
    band = 2.0 * np.sqrt(levels * (1 - levels) / n)
    for j, name in enumerate(names):
        ax = fig.add_subplot(rows, cols, j + 1)
        ax.fill_between(levels, levels - band, levels + band, color="0.85",
                        label="±2 binomial s.e.")
        ax.plot([0, 1], [0, 1], "k:", lw=1)
        for form in FORMS:
            curve = result.coverage_curve(form, levels)[:, j] if n else levels * np.nan
            ax.plot(levels, curve, label=_LABELS[form], **_STYLES[form])
        ax.set_xlabel("nominal level")
        ax.set_ylabel("coverage")
        ax.set_title(name)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        if j == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    path = out_dir / "coverage.png"
    fig.savefig(path, dpi=110)
    written.append(path)
    return written
