"""Noise coverage study: are the paper's Eq. 36 intervals honest under the Appendix noise.

Problem.  Alvin (1997) reports the linearized posterior covariance
Q̂_p = Ḡ⁻¹ (Eq. 36) of the updated parameters, with the residual weights Q_i of
Eq. 34 built from the Appendix data covariances: frequency noise σ_ω (Eq. A1,
σ_ω² = 0.1140 (rad/s)² in the LADDER test) and isotropic shape noise from
E[MAC] (Eq. A2, E[MAC] = 0.999).  If those intervals are honest, p̂ ± 1.96 σ̂
covers the true parameters in 95 % of repeated tests.  This study measures
that coverage by Monte Carlo: N synthetic tests per noise level drawn around a
known truth with exactly the Appendix noise model, one update each, and the
coverage of three interval forms per parameter:

* ``laplace`` — the paper's Eq. 36 (Newton curvature, β = 1);
* ``gauss_newton`` — (JᵀJ + Q_p⁻¹)⁻¹;
* ``calibrated`` — the sandwich H⁻¹ (∂g/∂y) Σ_y (∂g/∂y)ᵀ H⁻¹ of
  :mod:`bayesupdate.estimate.calibrated`, which propagates Σ_y of A1/A2 through the
  estimator's stationarity condition.

Noise levels multiply the Appendix variances: σ_ω² = f · 0.1140 (rad/s)² and
1 − E[MAC] = f · 0.001 (Eq. A2's variance is proportional to 1 − E[MAC]), for
f = 0.1, 1, 10.

Beside the paper's estimator (Gauss–Newton on the Eq. 34-weighted residual,
W = K⁺), every level is run again with the default ``constrained`` estimator
on the same replicates (same seeds): the last three columns of the table are
its 95 % coverage (its Laplace covariance), its std ratio (empirical /
reported) and its bias / empirical std.

Models.  ``planar-truss``: 44 DOFs, the standard 7 measured DOFs, 5 flexible
modes, the two moduli at truth (0.6, 1.4), no prior.  ``ladder-frame``: the
synthetic LADDER, its 96 standard sensor DOFs, 12 modes (the paper's final
stage), 9 parameters with the Table 3 priors (COV 100 % springs, 3 % tube
properties) of which K_ux and K_uz are fixed at their initial values as in the
paper; the truth is Table 5's updated model (K_uy 0.425, K_θx 0.258,
K_θz 1.4621, I1 0.9415, I2 0.9178, J 1.0091) except K_θy, whose Table 5 value
104 lies 103 prior standard deviations above the prior mean and is kept at its
initial 1.0.  Estimates start at the prior mean (the initial model).
``ladder-frame-translations`` is the same ladder measured at the 48
translational sensor DOFs only: Eq. A2's isotropic noise, sized by the
translations (mm), is 5–7 times the rms of the mass-normalized rotations
(rad) at the 96 standard DOFs, which then carry almost no information.

With ``explain`` (truss only) three more runs at the Appendix level separate
the causes: frequency noise only, shape noise only, and the calibrated form
with Q_i recomputed from the perturbed data and a finite-difference H (instead
of Q_i held and the Newton H), and ``diagnostics`` reports, for the first
replicate of every run, how far Eq. 34's diagonal Q_i is from the covariance
of the residual (:func:`bayesupdate.estimate.calibrated.residual_covariance_check`).

Run ``python studies/noise_coverage.py [--replicates N] [--plot]``; results go
to ``studies/results/noise_coverage.json`` (and figures with ``--plot``).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from bayesupdate.estimate.calibrated import residual_covariance_check, sandwich_parts
from bayesupdate.estimate.update import RESIDUAL_METHODS, update
from bayesupdate.experiments.montecarlo import FORMS, replicate_seeds, run_montecarlo
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.measured import simulate
from bayesupdate.measured.synthetic import (
    APPENDIX_EXPECTED_MAC,
    APPENDIX_SIGMA_OMEGA2,
    appendix_noise,
)

LEVELS = (0.1, 1.0, 10.0)
RESULTS = Path(__file__).resolve().parent / "results"

#: Table 5 final values (relative to initial); K_thy kept at 1.0 (see the docstring).
LADDER_TRUTH = {"K_uy": 0.425, "K_thx": 0.258, "K_thy": 1.0, "K_thz": 1.4621,
                "I1": 0.9415, "I2": 0.9178, "J": 1.0091}


def setup(name: str) -> dict:
    """Model, truth, measured DOFs, modes and calibration options of one study model."""
    if name == "planar-truss":
        pm = example(name).assemble()
        dofs = pm.dofs.indices(measured_dofs(name))
        truth = {"E1": 0.6, "E2": 1.4}
        return {"model": pm, "truth": np.array([truth[n] for n in pm.names]), "dofs": dofs,
                "n_modes": 5, "calibrated_options": {}}
    if name in ("ladder-frame", "ladder-frame-translations"):
        pm = example("ladder-frame").assemble().fixed({"K_ux": 1.0, "K_uz": 1.0})
        pairs = measured_dofs("ladder-frame")
        if name == "ladder-frame-translations":
            pairs = [(node, lab) for node, lab in pairs if lab in ("ux", "uy", "uz")]
        dofs = pm.dofs.indices(pairs)
        # forward differences halve the 2 x 97 kernel evaluations of the sandwich
        # (relative truncation error 3e-5 here, see bayesupdate.estimate.calibrated)
        return {"model": pm, "truth": np.array([LADDER_TRUTH[n] for n in pm.names]),
                "dofs": dofs, "n_modes": 12, "calibrated_options": {"scheme": "forward"}}
    raise ValueError(f"no study set-up for {name!r}")


def _form(s) -> dict:
    return {"n": s.n, "coverage_68": s.coverage_68, "coverage_95": s.coverage_95,
            "coverage_68_se": s.coverage_68_se, "coverage_95_se": s.coverage_95_se,
            "mean_std": s.mean_std, "std_ratio": s.std_ratio, "ks_pvalue": s.ks_pvalue}


def _run_summary(res) -> dict:
    return {
        "replicates": res.replicates, "nonconverged": res.nonconverged,
        "nonconverged_reasons": res.nonconverged_reasons, "elapsed_s": res.elapsed,
        "parameters": {p.name: {"truth": p.truth, "mean_estimate": p.mean_estimate,
                                "bias": p.bias, "bias_se": p.bias_se,
                                "empirical_std": p.empirical_std,
                                **{f: _form(p.forms[f]) for f in FORMS}}
                       for p in res.parameters},
    }


def _diagnose(cfg: dict, sigma: float | None, emac: float | None, seed: int, n: int) -> dict:
    """Residual-covariance check at the first replicate of a run."""
    pm = cfg["model"]
    test = simulate(pm, cfg["dofs"], cfg["n_modes"], truth=cfg["truth"], sigma_omega=sigma,
                    expected_mac=emac, rng=np.random.default_rng(replicate_seeds(seed, n)[0]))[0]
    res = update(pm, test, method="gauss-newton", keep_evaluation=False)
    chk = residual_covariance_check(
        sandwich_parts(pm, test, res.estimate, **cfg["calibrated_options"]), test)
    return {"rank_mean": float(np.mean(chk["rank"])), "n_dof": pm.n_dof,
            "n_meas": int(test.n_meas), "diag_mean": float(np.mean(chk["diag_mean"])),
            "top_eigenvalue_mean": float(np.mean([e[0] for e in chk["top_eigenvalues"]])),
            "laplace_meat_ratio": dict(zip(pm.names, chk["laplace_meat_ratio"])),
            "diag_only_ratio": dict(zip(pm.names, chk["diag_only_ratio"]))}


def main(
    replicates: int | dict = 1000,
    levels: Sequence[float] = LEVELS,
    models: Sequence[str] = ("planar-truss", "ladder-frame"),
    out: str | Path | None = None,
    plot: bool = False,
    *,
    workers: int | None = None,
    seed: int = 1997,
    explain: bool = True,
    diagnostics: bool = True,
    progress: bool = False,
) -> dict:
    """Run the coverage study and return its numbers.

    Parameters
    ----------
    replicates : int or dict
        Replicates per noise level, or ``{model: {level: N}}`` / ``{model: N}``.
    levels : sequence of float
        Multipliers of the Appendix variances.
    models : sequence of str
        ``"planar-truss"``, ``"ladder-frame"``, ``"ladder-frame-translations"``.
    out : path, optional
        Directory for ``noise_coverage.json`` (default ``studies/results``).
    plot : bool
        Also write the figures (one coverage summary per model, and the
        Monte Carlo figures of every run).
    workers : int, optional
        Worker processes (1: in this process).
    seed : int
        Root seed; every run uses it (so the levels share their random streams).
    explain, diagnostics : bool
        The cause-separating runs (truss) and the residual-covariance checks.
    progress : bool
        tqdm progress bars.

    Returns
    -------
    dict
        ``{"levels", "models": {model: {"truth", "n_modes", "runs": {level:
        summary}, "explain": {...}}}, "table": [rows]}``; each row is
        ``(model, level, parameter, coverage_95 of laplace, gauss_newton,
        calibrated, binomial s.e., std_ratio of laplace and of calibrated,
        bias / empirical std, n)``.
    """
    executor = "serial" if workers == 1 else "process"
    out_dir = Path(out) if out is not None else RESULTS
    doc: dict = {"levels": list(levels), "appendix": {"sigma_omega2": APPENDIX_SIGMA_OMEGA2,
                                                      "expected_mac": APPENDIX_EXPECTED_MAC},
                 "seed": seed, "models": {}, "table": []}
    runs = {}

    def n_for(model: str, level: float) -> int:
        if isinstance(replicates, dict):
            r = replicates.get(model, 0)
            return int(r.get(level, 0) if isinstance(r, dict) else r)
        return int(replicates)

    def go(cfg, sigma, emac, n, cal_opts=None, method="gauss-newton"):
        return run_montecarlo(cfg["model"], cfg["truth"], cfg["dofs"], cfg["n_modes"],
                              replicates=n, sigma_omega=sigma, expected_mac=emac, seed=seed,
                              update_options={"method": method},
                              calibrated=method in RESIDUAL_METHODS,
                              calibrated_options=cal_opts or cfg["calibrated_options"],
                              executor=executor, workers=workers, progress=progress)

    for name in models:
        cfg = setup(name)
        entry = {"parameters": cfg["model"].names, "truth": cfg["truth"].tolist(),
                 "n_modes": cfg["n_modes"], "n_meas": len(cfg["dofs"]),
                 "prior_cov": [q.prior_cov for q in cfg["model"].parameters], "runs": {}}
        for level in levels:
            n = n_for(name, level)
            if n < 2:
                continue
            sigma, emac = appendix_noise(level)
            t0 = time.perf_counter()
            res = go(cfg, sigma, emac, n)
            runs[(name, level)] = res
            default = go(cfg, sigma, emac, n, method="constrained")
            summ = _run_summary(res)
            summ["constrained"] = _run_summary(default)
            summ.update(sigma_omega=sigma, expected_mac=emac, wall_s=time.perf_counter() - t0)
            if diagnostics:
                summ["diagnostics"] = _diagnose(cfg, sigma, emac, seed, n)
            entry["runs"][str(level)] = summ
            for p, c in zip(res.parameters, default.parameters):
                lap, gn, cal = (p.forms[f] for f in FORMS)
                con = c.forms["gauss_newton"]
                doc["table"].append([name, level, p.name, lap.coverage_95, gn.coverage_95,
                                     cal.coverage_95, cal.coverage_95_se, lap.std_ratio,
                                     cal.std_ratio, p.bias / p.empirical_std, cal.n,
                                     con.coverage_95, con.std_ratio, c.bias / c.empirical_std])
        if explain and name == "planar-truss" and 1.0 in levels and n_for(name, 1.0) >= 2:
            n = n_for(name, 1.0)
            sigma, emac = appendix_noise(1.0)
            entry["explain"] = {
                "frequency_noise_only": _run_summary(go(cfg, sigma, None, n)),
                "shape_noise_only": _run_summary(go(cfg, None, emac, n)),
                "q_recomputed_fd_curvature": _run_summary(
                    go(cfg, sigma, emac, n, {"hold_q": False, "curvature": "fd"})),
            }
            if diagnostics:
                entry["explain"]["diagnostics_frequency_only"] = _diagnose(cfg, sigma, None,
                                                                           seed, n)
        doc["models"][name] = entry

    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "noise_coverage.json").write_text(json.dumps(doc, indent=1, default=float))
    if plot:
        _plot(doc, runs, out_dir)
    return doc


def format_table(doc: dict) -> str:
    """The coverage table of :func:`main`'s result as text."""
    lines = [f"{'model':<13}{'level':>6} {'param':<7}{'Eq.36':>7}{'GN':>7}{'calib.':>7}"
             f"{'s.e.':>7}{'ratio36':>8}{'ratioC':>8}{'bias/sd':>8}{'n':>6}"
             f"{'constr.':>8}{'ratio':>7}{'bias/sd':>8}"]
    for m, lv, p, lap, gn, cal, se, r36, rc, b, n, cc, cr, cb in doc["table"]:
        def f(x, w=7, d=3):
            return f"{x:{w}.{d}f}" if x is not None and np.isfinite(x) else f"{'nan':>{w}}"
        lines.append(f"{m:<13}{lv:>6g} {p:<7}{f(lap)}{f(gn)}{f(cal)}{f(se)}{f(r36, 8, 2)}"
                     f"{f(rc, 8, 2)}{f(b, 8, 2)}{n:>6d}{f(cc, 8)}{f(cr, 7, 2)}{f(cb, 8, 2)}")
    return "\n".join(lines)


def _plot(doc: dict, runs: dict, out_dir: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from bayesupdate.report.plots_montecarlo import plot_montecarlo

    for (name, level), res in runs.items():
        sub = out_dir / f"noise_coverage_{name}_x{level:g}"
        sub.mkdir(parents=True, exist_ok=True)
        plot_montecarlo(res, sub)
    for name, entry in doc["models"].items():
        rows = [r for r in doc["table"] if r[0] == name]
        params = entry["parameters"]
        levels = sorted({r[1] for r in rows})
        fig = Figure(figsize=(max(6, 1.3 * len(params) * len(levels)), 3.8))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        x = np.arange(len(params) * len(levels))
        for k, (form, col) in enumerate((("Eq. 36", 3), ("Gauss-Newton", 4),
                                         ("calibrated", 5))):
            vals = [next((r[col] for r in rows if r[1] == lv and r[2] == p), np.nan)
                    for lv in levels for p in params]
            ax.bar(x + (k - 1) * 0.27, [v if v is not None else np.nan for v in vals], 0.27,
                   label=form)
        ax.axhline(0.95, color="k", ls=":", lw=1)
        ax.set_xticks(x, [f"{p}\nx{lv:g}" for lv in levels for p in params], fontsize=7)
        ax.set_ylabel("95 % coverage")
        ax.set_ylim(0, 1.05)
        ax.legend(fontsize=8, loc="lower right", framealpha=0.9)
        ax.set_title(f"{name}: coverage of the 95 % intervals")
        fig.tight_layout()
        fig.savefig(out_dir / f"noise_coverage_{name}.png", dpi=110)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description="Coverage of Eq. 36 under the Appendix noise")
    ap.add_argument("--replicates", type=int, default=1000)
    ap.add_argument("--ladder-replicates", type=int, default=None,
                    help="replicates per level for the ladder (default: --replicates)")
    ap.add_argument("--levels", type=float, nargs="*", default=list(LEVELS))
    ap.add_argument("--models", nargs="*", default=["planar-truss", "ladder-frame"])
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--no-explain", action="store_true")
    ap.add_argument("--plot", action="store_true")
    args = ap.parse_args()
    reps: int | dict = args.replicates
    if args.ladder_replicates is not None:
        reps = {m: (args.ladder_replicates if m == "ladder-frame" else args.replicates)
                for m in args.models}
    result = main(reps, args.levels, args.models, args.out, args.plot, workers=args.workers,
                  explain=not args.no_explain, progress=True)
    print(format_table(result))
