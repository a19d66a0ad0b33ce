"""Laplace (Eq. 36) against MCMC: where the linearized intervals stop being trustworthy.

Problem.  Alvin (1997) reports the posterior of the updated parameters as the
Gaussian N(p̂, Q̂_p), Q̂_p = Ḡ⁻¹ at convergence (Eq. 36): a Laplace
approximation of the residual posterior of Eq. 34, itself a stand-in for what
the modal data say.  Two things can go wrong as the test noise grows: the
linearization (the residual posterior is not Gaussian: curvature of the
projected residual, the positivity bound, a prior-dominated direction), and the
residual likelihood itself (its Eq. 34 weights and the profiled φ_o are not the
modal data's own error model).  This study separates the two by sampling, on
one synthetic test per noise level,

* the ``residual`` log posterior with Q_i held at the MAP (``q="map"``), the
  exact density whose Laplace approximation Eq. 36 is: Laplace versus MCMC of
  the SAME density measures the linearization;
* the ``modal`` log posterior (eigen-solution, Eqs. A1/A2 error model on ω² and
  φ_m), the reference for what the data really say: Eq. 36 versus MCMC of it
  measures the residual likelihood as well.

A third comparison, ``constrained``, puts the same modal chain beside the
Laplace approximation of the default estimator (``method="constrained"``,
latent test modes, DESIGN §4c), which approximates the modal density itself:
its std ratio measures only that density's departure from a Gaussian.

Per parameter: the std ratio σ_MCMC/σ_Laplace (> 1: Eq. 36 too narrow) with its
Monte Carlo standard error, the mean shift in Laplace σ, and the divergences of
the 1-D Gaussian moment-matched to the samples from the Laplace marginal, KL
(nats) and W₂ (units of p) (:mod:`bayesupdate.sampling.compare`); per run also the joint
KL.  R̂, ESS and the 50 τ convergence flag of every chain are kept.

Noise.  Factor f multiplies the Appendix variances: σ_ω² = f · 0.1140 (rad/s)²
(Eq. A1) and 1 − E[MAC] = f · 0.001 (Eq. A2's variance is proportional to it),
f = 0.1, 1, 10, 100.  The same random draws are used at every level (the same
seed; :func:`bayesupdate.measured.simulate` scales standard normals), so the
curves against f are not scrambled by a new realization at each level.

Models.  ``planar-truss``: 44 DOFs, the standard 7 measured DOFs, 5 modes, the
moduli E1, E2 at truth (0.6, 1.4), no prior (flat, positive).
``ladder-frame``: the synthetic LADDER (288 DOFs, 96 sensor DOFs), REDUCED
to keep sampling affordable (one evaluation of the full problem takes 20–30 ms
on one core, on this 2-core machine shared with other jobs): 8 modes (the
paper's first stage, modes 1–8) and only the three rotational joint springs
K_θx, K_θy, K_θz free, with their Table 3 prior (COV 100 %); the translational
springs K_ux, K_uy, K_uz are held at 1 and the tube properties I1, I2, J at
their truth (so the data contain no effect the model lacks).  Truth: Table 5's
updated values K_θx 0.258, K_θz 1.4621, I1 0.9415, I2 0.9178, J 1.0091, with
K_θy at its initial 1.0 (Table 5's 104 lies 103 prior σ away).  The ladder's
chains are short (8 walkers × 400 steps) and may be below the 50 τ
convergence length: read their ratios with the reported Monte Carlo errors.
Estimates use damped Gauss–Newton with W = K⁺ held (the package default).

Run ``python studies/laplace_vs_mcmc.py [--models ...] [--factors ...]
[--steps N] [--plot]``; with ``--plot`` (``plot=True``) the table, the JSON and
the figure go to ``studies/results/laplace_vs_mcmc.*``.  Run as a script, BLAS
is limited to one thread (set before numpy is imported): on a shared machine
the ladder's small dense products are ten times slower with threads competing.
"""

from __future__ import annotations

import os

if __name__ == "__main__":  # one BLAS thread: small dense products, shared cores
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bayesupdate.estimate.update import update  # noqa: E402
from bayesupdate.fem.examples import example, measured_dofs  # noqa: E402
from bayesupdate.kernel.residual import ResidualProblem  # noqa: E402
from bayesupdate.measured import simulate  # noqa: E402
from bayesupdate.measured.synthetic import (  # noqa: E402
    APPENDIX_EXPECTED_MAC,
    APPENDIX_SIGMA_OMEGA2,
    appendix_noise,
)
from bayesupdate.report.text import Column, text_table  # noqa: E402
from bayesupdate.sampling.compare import compare, gaussian_kl  # noqa: E402
from bayesupdate.sampling.laplace import laplace_approximation  # noqa: E402
from bayesupdate.sampling.likelihood import LogPosterior  # noqa: E402
from bayesupdate.sampling.sample import sample  # noqa: E402

NOISE_FACTORS = (0.1, 1.0, 10.0, 100.0)
LIKELIHOODS = ("residual", "modal")
RESULTS = Path(__file__).resolve().parent / "results"

#: Table 5 final values (relative to initial); K_thy kept at 1.0 (module docstring).
LADDER_TRUTH = {"K_thx": 0.258, "K_thy": 1.0, "K_thz": 1.4621}
#: Ladder parameters held: translational springs at 1, tube properties at their truth.
LADDER_HELD = {"K_ux": 1.0, "K_uy": 1.0, "K_uz": 1.0, "I1": 0.9415, "I2": 0.9178,
               "J": 1.0091}
#: Sampler sizes per model: (walkers, steps).
DEFAULT_SIZES = {"planar-truss": (16, 1500), "ladder-frame": (8, 400)}


def setup(name: str) -> dict:
    """Model, truth, measured DOFs and number of modes of one study model."""
    if name == "planar-truss":
        pm = example(name).assemble()
        truth = {"E1": 0.6, "E2": 1.4}
        n_modes = 5
    elif name == "ladder-frame":
        pm = example(name).assemble().fixed(LADDER_HELD)
        truth = LADDER_TRUTH
        n_modes = 8
    else:
        raise ValueError(f"no study set-up for {name!r} (planar-truss, ladder-frame)")
    return {"model": pm, "truth": np.array([truth[n] for n in pm.names]),
            "dofs": pm.dofs.indices(measured_dofs(name)), "n_modes": n_modes}


def _size(value, name: str, index: int) -> int:
    if value is None:
        return DEFAULT_SIZES[name][index]
    if isinstance(value, dict):
        return int(value.get(name, DEFAULT_SIZES[name][index]))
    return int(value)


def _fl(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def run_level(cfg: dict, factor: float, *, walkers: int, steps: int, seed: int,
              likelihoods: Sequence[str] = LIKELIHOODS, progress: bool = False) -> dict:
    """One noise level of one model: the update, then MCMC of each likelihood.

    Returns
    -------
    dict
        ``sigma_omega``, ``expected_mac``, the update (``estimate``,
        ``converged``, ``laplace_covariance`` form), and per likelihood the
        comparison (:meth:`bayesupdate.sampling.compare.Comparison.as_dict`) with the
        chain's ``n_steps``, ``burn_in``, ``reason``, ``acceptance``, ``wall_s``.
    """
    pm = cfg["model"]
    sigma, emac = appendix_noise(factor)
    test = simulate(pm, cfg["dofs"], cfg["n_modes"], truth=cfg["truth"], sigma_omega=sigma,
                    expected_mac=emac, rng=np.random.default_rng(seed))[0]
    problem = ResidualProblem(pm, test, weighting="flexibility")
    t0 = time.perf_counter()
    res = update(pm, test, method="gauss-newton", problem=problem, weighting="flexibility")
    mean, cov, form, _ = laplace_approximation(res)
    out = {"factor": float(factor), "sigma_omega": sigma, "expected_mac": emac,
           "update": {"estimate": res.estimate.tolist(), "converged": bool(res.converged),
                      "reason": res.reason, "wall_s": time.perf_counter() - t0},
           "laplace_covariance": form, "laplace_std": np.sqrt(np.diag(cov)).tolist(),
           "likelihoods": {}}
    # the default estimator (latent test modes, DESIGN §4c): its Laplace approximation
    # is of the modal density itself, so it is judged against the modal chain below
    t0 = time.perf_counter()
    res_c = update(pm, test, method="constrained")
    mean_c, cov_c, form_c, _ = laplace_approximation(res_c)
    out["constrained"] = {"estimate": res_c.estimate.tolist(), "converged": bool(res_c.converged),
                          "reason": res_c.reason, "wall_s": time.perf_counter() - t0,
                          "laplace_covariance": form_c,
                          "laplace_std": np.sqrt(np.diag(cov_c)).tolist()}
    moments = {}
    for kind in likelihoods:
        opts = {"q": "map", "q_at": res.estimate} if kind != "modal" else {}
        logpost = LogPosterior(problem, kind, **opts)
        t0 = time.perf_counter()
        # the modal density starts from its own mode and Hessian (bayesupdate.sampling.sample)
        result = sample(logpost, start_mean=mean, start_cov=cov, walkers=walkers, steps=steps,
                        seed=seed + 1, progress=progress, refine_start=kind == "modal")
        cmp = compare(result, mean, cov)
        doc = cmp.as_dict()
        for pc, row in zip(cmp.parameters, doc["parameters"]):
            # s.e. of the std ratio from the s.e. of the MCMC std (the Laplace std is exact)
            row["std_ratio_se"] = _fl(pc.se_std / pc.laplace_std)
        doc.update(n_steps=int(result.n_steps), burn_in=int(result.burn_in),
                   reason=result.reason, acceptance=float(np.mean(result.acceptance_fraction)),
                   failed=int(logpost.n_failed), wall_s=time.perf_counter() - t0)
        out["likelihoods"][kind] = doc
        if kind == "modal":
            # the same modal chain against the default estimator's Laplace approximation
            cmp_c = compare(result, mean_c, cov_c)
            doc_c = cmp_c.as_dict()
            for pc, row in zip(cmp_c.parameters, doc_c["parameters"]):
                row["std_ratio_se"] = _fl(pc.se_std / pc.laplace_std)
            doc_c.update({k: doc[k] for k in ("n_steps", "burn_in", "reason", "acceptance",
                                              "failed", "wall_s")})
            out["likelihoods"]["constrained"] = doc_c
        s = result.samples()
        moments[kind] = (s.mean(axis=0), np.atleast_2d(np.cov(s, rowvar=False)))
    if "residual" in moments and "modal" in moments:
        # how far the residual posterior is from the modal one (Gaussian moments)
        out["kl_modal_from_residual"] = _fl(gaussian_kl(*moments["modal"], *moments["residual"]))
    return out


def main(
    noise_factors: Sequence[float] = NOISE_FACTORS,
    models: Sequence[str] = ("planar-truss", "ladder-frame"),
    walkers: int | dict | None = None,
    steps: int | dict | None = None,
    seed: int = 0,
    plot: bool = False,
    *,
    likelihoods: Sequence[str] = LIKELIHOODS,
    out: str | Path | None = None,
    progress: bool = False,
) -> dict:
    """Run the study and return its numbers.

    Parameters
    ----------
    noise_factors : sequence of float
        Multipliers of the Appendix variances (module docstring).
    models : sequence of str
        ``"planar-truss"``, ``"ladder-frame"``.
    walkers, steps : int or dict, optional
        Sampler size for every model, or ``{model: value}``; default
        :data:`DEFAULT_SIZES` (truss 16 × 1500, ladder 8 × 400).
    seed : int
        Seed of the synthetic data (the same at every level) and, plus one, of
        the samplers.
    plot : bool
        Write ``laplace_vs_mcmc.txt`` (the table), ``.json`` and ``.png`` to
        ``out`` (default ``studies/results``).
    likelihoods : sequence of str
        Densities sampled (default ``residual`` and ``modal``).
    out : path, optional
        Output directory (with ``plot``).
    progress : bool
        emcee progress bars.

    Returns
    -------
    dict
        ``{"noise_factors", "seed", "models": {model: {"parameters", "truth",
        "prior_cov", "n_modes", "n_meas", "walkers", "steps", "levels":
        {str(f): run_level(...)}}}, "table": [rows], "wall_s"}``; a row is a
        dict with ``model, factor, likelihood, parameter, truth, laplace_mean,
        laplace_std, mcmc_mean, mcmc_std, std_ratio, std_ratio_se, mean_shift,
        kl, w2, ess, rhat, converged, kl_joint``.
    """
    t_start = time.perf_counter()
    doc: dict = {"noise_factors": [float(f) for f in noise_factors], "seed": int(seed),
                 "appendix": {"sigma_omega2": APPENDIX_SIGMA_OMEGA2,
                              "expected_mac": APPENDIX_EXPECTED_MAC},
                 "models": {}, "table": []}
    for name in models:
        cfg = setup(name)
        pm = cfg["model"]
        w, n = _size(walkers, name, 0), _size(steps, name, 1)
        entry = {"parameters": list(pm.names), "truth": cfg["truth"].tolist(),
                 "prior_cov": [q.prior_cov for q in pm.parameters], "n_modes": cfg["n_modes"],
                 "n_meas": len(cfg["dofs"]), "walkers": w, "steps": n, "levels": {}}
        for f in noise_factors:
            lev = run_level(cfg, f, walkers=w, steps=n, seed=seed, likelihoods=likelihoods,
                            progress=progress)
            entry["levels"][str(float(f))] = lev
            for kind, cmp in lev["likelihoods"].items():
                for j, row in enumerate(cmp["parameters"]):
                    doc["table"].append({
                        "model": name, "factor": float(f), "likelihood": kind,
                        "parameter": row["name"], "truth": float(cfg["truth"][j]),
                        **{k: row[k] for k in ("laplace_mean", "laplace_std", "mcmc_mean",
                                               "mcmc_std", "std_ratio", "std_ratio_se",
                                               "mean_shift", "kl", "w2", "ess", "rhat")},
                        "converged": cmp["converged"], "kl_joint": cmp["kl"],
                    })
        doc["models"][name] = entry
    doc["wall_s"] = time.perf_counter() - t_start
    if plot:
        write_results(doc, out)
    return doc


def combine(docs: Sequence[dict]) -> dict:
    """Merge the results of several :func:`main` runs (e.g. models or levels run apart)."""
    out: dict = {"noise_factors": [], "seed": docs[0]["seed"], "appendix": docs[0]["appendix"],
                 "models": {}, "table": [], "wall_s": 0.0}
    for d in docs:
        if d["seed"] != out["seed"]:
            raise ValueError("cannot combine runs with different seeds (different data)")
        out["noise_factors"] = sorted(set(out["noise_factors"]) | set(d["noise_factors"]))
        for name, entry in d["models"].items():
            have = out["models"].setdefault(name, {**entry, "levels": {}})
            have["levels"].update(entry["levels"])
        out["table"] += d["table"]
        out["wall_s"] += d["wall_s"]
    order = {"residual": 0, "modal": 1, "constrained": 2}
    out["table"].sort(key=lambda r: (list(out["models"]).index(r["model"]), r["factor"],
                                     order.get(r["likelihood"], 3)))
    return out


def write_results(doc: dict, out: str | Path | None = None) -> Path:
    """Write the table, the JSON and the figure of ``doc`` to ``out`` (default results/)."""
    out_dir = Path(out) if out is not None else RESULTS
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "laplace_vs_mcmc.json").write_text(json.dumps(doc, indent=1))
    (out_dir / "laplace_vs_mcmc.txt").write_text(format_table(doc) + "\n")
    plot_study(doc, out_dir / "laplace_vs_mcmc.png")
    return out_dir


#: The columns of :func:`format_table` (a value a run could not give, None, prints nan).
TABLE_COLUMNS = (
    Column("model", "model", "<13"), Column("f", "factor", ">6g"),
    Column("likelihood", "likelihood", "<11", gap=1), Column("param", "parameter", "<7"),
    Column("truth", "truth", ">7.4g"), Column("Lap.mean", "laplace_mean", "9.4f"),
    Column("Lap.std", "laplace_std", "9.2e"), Column("MCMC mean", "mcmc_mean", "10.4f"),
    Column("MCMC std", "mcmc_std", "9.2e"), Column("ratio", "std_ratio", "6.2f"),
    Column("+-", "std_ratio_se", "5.2f"), Column("shift", "mean_shift", "7.2f"),
    Column("KL", "kl", "8.3f"), Column("W2", "w2", "9.2e"), Column("ESS", "ess", "6.0f"),
    Column("Rhat", "rhat", "6.2f"),
    Column("conv", lambda r: "yes" if r["converged"] else "no", gap=1),
)


def format_table(doc: dict) -> str:
    """The study table as text: one row per model, noise factor, likelihood and parameter."""
    return "\n".join(text_table(TABLE_COLUMNS, doc["table"]))


def plot_study(doc: dict, path: str | Path) -> str:
    """Std ratio and 1-D KL against the noise factor, one column per model."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = list(doc["models"])
    fig = Figure(figsize=(5.5 * len(names), 7.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(names), squeeze=False)
    styles = {"residual": "-", "modal": "--", "residual-marginal": ":", "constrained": "-."}
    for c, name in enumerate(names):
        rows = [r for r in doc["table"] if r["model"] == name]
        for k, pname in enumerate(doc["models"][name]["parameters"]):
            for kind in dict.fromkeys(r["likelihood"] for r in rows):
                sel = [r for r in rows if r["parameter"] == pname and r["likelihood"] == kind]
                f = np.array([r["factor"] for r in sel])
                ratio = np.array([np.nan if r["std_ratio"] is None else r["std_ratio"]
                                  for r in sel])
                se = np.array([np.nan if r["std_ratio_se"] is None else r["std_ratio_se"]
                               for r in sel])
                kl = np.array([np.nan if r["kl"] is None else r["kl"] for r in sel])
                label = f"{pname} {kind}"
                axes[0, c].errorbar(f, ratio, yerr=se, fmt=styles.get(kind, "-") + "o",
                                    color=f"C{k}", ms=3, capsize=2, label=label)
                axes[1, c].plot(f, np.maximum(kl, 1e-5), styles.get(kind, "-") + "o",
                                color=f"C{k}", ms=3, label=label)
        axes[0, c].axhline(1.0, color="0.5", lw=0.8)
        axes[0, c].set_xscale("log")
        axes[0, c].set_yscale("log")
        axes[0, c].set_title(f"{name}: solid residual (q = MAP), dashed modal,\n"
                            "dash-dot modal vs the constrained Laplace")
        axes[0, c].set_ylabel("std ratio  MCMC / Laplace (Eq. 36)")
        axes[1, c].set_xscale("log")
        axes[1, c].set_yscale("log")
        axes[1, c].set_ylabel("1-D KL(MCMC Gaussian || Laplace), nats")
        axes[1, c].set_xlabel("noise factor f (x Appendix variances)")
        axes[0, c].legend(fontsize="x-small", ncol=2, frameon=False)
    fig.tight_layout()
    fig.savefig(str(path), dpi=120)
    return str(path)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=["planar-truss", "ladder-frame"])
    ap.add_argument("--factors", nargs="*", type=float, default=list(NOISE_FACTORS))
    ap.add_argument("--walkers", type=int, default=None)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--plot", action="store_true")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--combine", nargs="*", metavar="JSON",
                    help="merge the laplace_vs_mcmc.json of earlier runs instead of running")
    a = ap.parse_args()
    if a.combine:
        result = combine([json.loads(Path(f).read_text()) for f in a.combine])
        write_results(result, a.out)
    else:
        result = main(a.factors, a.models, a.walkers, a.steps, a.seed, a.plot, out=a.out,
                      progress=a.progress)
    print(format_table(result))
    print(f"wall time {result['wall_s']:.0f} s")
