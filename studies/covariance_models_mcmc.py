"""The Appendix covariance models under MCMC: A1, A1 + A2, A1 + A3 and the modal posterior.

Problem.  The residual variances Q_i of Eq. 34 come from the Appendix noise
models: A1 (σ_ω, frequencies only), A1 + A2 (with an assumed E[MAC]) or A1 + A3
(E[MAC] estimated from replicate shape estimates).  Each gives another
residual posterior; the ``modal`` posterior (eigen-solution likelihood with the
A1/A2 error model on ω² and the shapes) is the reference for what the data say.
This study samples each with the sampler of :mod:`bayesupdate.sampling.sample` (log p,
Laplace-informed moves, run until 50 τ, R̂ ≤ ``max_rhat``, ESS ≥ ``min_ess``)
and tabulates, per parameter, the posterior mean and standard deviation with
their Monte Carlo errors (σ/√ESS, σ/√(2 ESS)), beside the Laplace values
(Eq. 36, the update's) and the truth.

Data.  ``replicates`` synthetic tests at the truth with the Appendix noise
(σ_ω² = 0.1140 (rad/s)², E[MAC] = 0.999, :func:`bayesupdate.measured.simulate`);
the first is the test that is updated, and A3 is Eq. A3 on the shapes of all of
them (:func:`bayesupdate.measured.covariance.expected_mac`, the paper's form,
averaged over the modes).  Eq. A3 compares with the replicates' mean, so it
reads 1 − E[MAC] low by the factor (1 − 1/k) (see that module).

Models.  ``planar-truss``: 44 DOFs, 7 measured, 5 modes, E1, E2 at (0.6, 1.4),
no prior.  ``ladder``: the shipped LADDER case (``bayesupdate/data/ladder.toml``)
as ``bayesupdate sample`` poses it, its last stage: K_θx, K_θy, K_θz, I1, I2, J
on modes 1–12, K_uy held at 1 (its truth 0.425 is not updated: a model error
the paper's staging also has); the replicates are drawn from the case's model at
its ``[truth]``, at the case's sensor DOFs, in the case's sensor units
(rotations × ``rotation_length``, as the case file is read).

A residual noise model whose estimator does not converge has no Laplace
approximation and is not sampled: its row says why (:func:`no_posterior`: the
misfit at the truth, the share of it on rows at the variance floor, the
estimate with the floor halved).  On the LADDER this is A1 alone — its Q_i
(σ_λ² (W M φ)², Eq. 34 without A2) vanishes where W M φ does, and the
density there is set by the floor, a numerical constant, not by the data.

Run ``python studies/covariance_models_mcmc.py [--models planar-truss ladder]
[--min-ess 1000] [--plot]``; with ``--plot`` the table and the JSON go to
``studies/results/covariance_models_mcmc.*`` (``.md`` the markdown table).
The Laplace values beside the MCMC ones are those of the estimator whose
approximation each density is meant to have: the paper's Gauss–Newton (Eq.
36) for a residual density, the default constrained estimator for the modal
one (its objective is the modal density, DESIGN §4c).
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
from bayesupdate.measured.covariance import expected_mac  # noqa: E402
from bayesupdate.report.text import Column, text_table  # noqa: E402
from bayesupdate.sampling.compare import format_with_error  # noqa: E402
from bayesupdate.sampling.laplace import laplace_approximation  # noqa: E402
from bayesupdate.sampling.likelihood import LogPosterior  # noqa: E402
from bayesupdate.sampling.sample import sample  # noqa: E402

SIGMA_OMEGA = float(np.sqrt(0.1140))  # rad/s, Eq. A1
EXPECTED_MAC = 0.999  # Eq. A2
NOISE_MODELS = ("A1", "A1+A2", "A1+A3", "modal")
RESULTS = Path(__file__).resolve().parent / "results"
LADDER_CASE = Path(__file__).resolve().parents[1] / "bayesupdate" / "data" / "ladder.toml"


def setup(name: str) -> dict:
    """The set-up of one study model.

    Returns ``model`` (updated), ``truth`` (of its parameters), ``sim_model`` and
    ``sim_truth`` (what the replicates are drawn from), ``dofs``, ``n_modes``
    and ``weighting``.
    """
    if name == "planar-truss":
        pm = example(name).assemble()
        truth = np.array([0.6, 1.4])
        return {"model": pm, "truth": truth, "sim_model": pm, "sim_truth": truth,
                "dofs": pm.dofs.indices(measured_dofs(name)), "n_modes": 5,
                "weighting": "flexibility"}
    if name == "ladder":
        from bayesupdate.io.casefile import load_case_any

        spec = load_case_any(LADDER_CASE)
        last = spec.stages[-1]
        held = {n: 1.0 for n in spec.model.names if n not in last.parameters}
        full_truth = np.array([spec.truth.get(n, 1.0) for n in spec.model.names])
        sub = spec.model.fixed(held)
        return {"model": sub, "truth": np.array([spec.truth[n] for n in sub.names]),
                "sim_model": spec.model, "sim_truth": full_truth,
                "dofs": np.asarray(spec.test.dofs), "n_modes": len(last.modes),
                "weighting": last.solver.weighting, "held": held}
    raise ValueError(f"no study set-up for {name!r} (planar-truss, ladder)")


def noise_models(cfg: dict, replicates: int, seed: int) -> tuple[dict, float]:
    """The test under each noise model (``{name: TestModes}``) and the A3 E[MAC]."""
    tests = simulate(cfg["sim_model"], cfg["dofs"], cfg["n_modes"], truth=cfg["sim_truth"],
                     sigma_omega=SIGMA_OMEGA, expected_mac=EXPECTED_MAC,
                     replicates=replicates, rng=np.random.default_rng(seed))
    a3 = float(np.mean(expected_mac(np.stack([t.shapes for t in tests]))))
    test = tests[0]
    return {"A1": test.with_noise(SIGMA_OMEGA, None),
            "A1+A2": test.with_noise(SIGMA_OMEGA, EXPECTED_MAC),
            "A1+A3": test.with_noise(SIGMA_OMEGA, a3),
            "modal": test.with_noise(SIGMA_OMEGA, EXPECTED_MAC)}, a3


def run_model(name: str, *, replicates: int = 5, seed: int = 0, min_ess: float = 1000.0,
              max_rhat: float = 1.01, steps: int = 1000, max_steps: int = 100000,
              models: Sequence[str] = NOISE_MODELS, progress: bool = False) -> dict:
    """Sample every noise model of one study model; returns its rows and run facts.

    ``progress`` prints the sampler's line at every extension of a chain (its
    length, CPU time, τ, ESS, R̂), so that a run stopped by hand leaves its figures.
    """
    cfg = setup(name)
    pm = cfg["model"]
    tests, a3 = noise_models(cfg, replicates, seed)
    out = {"parameters": list(pm.names), "truth": cfg["truth"].tolist(), "a3_expected_mac": a3,
           "replicates": replicates, "runs": {}}
    for label in models:
        test = tests[label]
        problem = ResidualProblem(pm, test, weighting=cfg["weighting"])
        # the Laplace approximation of each density: the paper's estimator with the same
        # noise model (Eq. 36) for a residual density; the default (constrained)
        # estimator for the modal one, whose objective is the modal density (DESIGN §4c)
        c0 = time.process_time()
        if label == "modal":
            res = update(pm, test, method="constrained")
        else:
            res = update(pm, test, method="gauss-newton", problem=problem,
                         weighting=cfg["weighting"])
        cpu_update = time.process_time() - c0
        if label != "modal" and not res.converged:
            out["runs"][label] = no_posterior(cfg, test, res, problem)
            cell = out["runs"][label]
            print(f"{name} {label}: no posterior ({res.reason}); misfit at the truth "
                  f"{cell['misfit_truth']:.3g} over {cell['n_terms']} terms", flush=True)
            continue
        mean, cov, form, _ = laplace_approximation(res)
        if label == "modal":
            logpost = LogPosterior(problem, "modal")
        else:
            logpost = LogPosterior(problem, "residual", q="map", q_at=mean)
        r = sample(logpost, start_mean=mean, start_cov=cov, walkers=max(2 * pm.n_params, 12),
                   steps=steps, max_steps=max_steps, seed=seed + 1, progress=progress,
                   refine_start=label == "modal", max_rhat=max_rhat,
                   min_ess=min_ess or None)
        s = r.samples()
        m, sd = s.mean(axis=0), s.std(axis=0, ddof=1)
        out["runs"][label] = {
            "laplace_method": res.method, "update_converged": bool(res.converged),
            "update_cpu_s": cpu_update, "start": r.scheme.get("start", ""),
            "laplace_mean": mean.tolist(), "laplace_std": np.sqrt(np.diag(cov)).tolist(),
            "laplace_covariance": form, "mcmc_mean": m.tolist(), "mcmc_std": sd.tolist(),
            "se_mean": (sd / np.sqrt(r.ess)).tolist(),
            "se_std": (sd / np.sqrt(2 * r.ess)).tolist(), "ess": r.ess.tolist(),
            "rhat": r.rhat.tolist(), "tau": r.tau.tolist(), "converged": bool(r.converged),
            "reason": r.reason, "n_steps": int(r.n_steps), "cpu_s": float(r.cpu_time),
            "acceptance": float(np.mean(r.acceptance_fraction)),
        }
        print(f"{name} {label}: {'converged' if r.converged else 'NOT converged'} after "
              f"{r.n_steps} steps, {r.cpu_time:.0f} CPU-s (update {cpu_update:.1f} CPU-s), "
              f"min ESS {np.min(r.ess):.0f}, max R-hat {np.max(r.rhat):.4f}", flush=True)
    return out


def no_posterior(cfg: dict, test, res, problem: ResidualProblem) -> dict:
    """What a residual noise model says when its estimator finds no mode.

    The misfit Σ_i ‖R̂_i‖² at the truth against its number of terms (about one
    each under a right noise model), the share of it on the rows whose
    variance is the floor ``q_floor × max(q)`` (A1 alone: q = σ_λ² (W M φ)²
    vanishes where W M φ does, so those rows are weighted by the floor, an
    arbitrary constant), and the estimate again with the floor halved: a
    density that depends on the floor is not a noise model of the data, and it
    is not sampled.
    """
    pm = cfg["model"]
    ev = problem.evaluate(cfg["truth"], jacobian=False)
    total = ev.misfit
    at_floor = sum(float(np.sum(m.r[m.q <= problem.q_floor * m.q.max() * (1 + 1e-9)] ** 2))
                   for m in ev.modes)
    half = ResidualProblem(pm, test, weighting=cfg["weighting"], q_floor=problem.q_floor / 2)
    res_half = update(pm, test, method="gauss-newton", problem=half, weighting=cfg["weighting"])
    return {"no_posterior": True, "laplace_method": res.method, "update_converged": False,
            "reason": res.reason, "estimate": res.estimate.tolist(),
            "estimate_half_floor": res_half.estimate.tolist(), "misfit_truth": total,
            "n_terms": int(sum(m.r.size for m in ev.modes)),
            "floor_share_of_misfit": at_floor / total if total > 0 else float("nan")}


def _rows(name: str, entry: dict) -> list[dict]:
    """The table rows of one model's runs (:func:`main`'s docstring)."""
    rows = []
    ref = entry["runs"].get("modal")
    for label, run in entry["runs"].items():
        if run.get("no_posterior"):
            continue
        for j, pname in enumerate(entry["parameters"]):
            row = {"model": name, "noise": label, "parameter": pname,
                   "truth": entry["truth"][j],
                   **{k: run[k][j] for k in ("laplace_mean", "laplace_std", "mcmc_mean",
                                             "se_mean", "mcmc_std", "se_std", "ess", "rhat")},
                   "converged": run["converged"]}
            if ref is not None:
                row["std_vs_modal"] = run["mcmc_std"][j] / ref["mcmc_std"][j]
                row["shift_vs_modal"] = ((run["mcmc_mean"][j] - ref["mcmc_mean"][j])
                                         / ref["mcmc_std"][j])
            rows.append(row)
    return rows


def main(models: Sequence[str] = ("planar-truss", "ladder"), *, replicates: int = 5,
         seed: int = 0, min_ess: float = 1000.0, max_rhat: float = 1.01, steps: int = 1000,
         max_steps: int = 100000, noise: Sequence[str] = NOISE_MODELS, plot: bool = False,
         out: str | Path | None = None, progress: bool = False) -> dict:
    """Run the study; returns ``{"models": {name: run_model(...)}, "table": rows, "wall_s"}``.

    A row: ``model, noise, parameter, truth, laplace_mean, laplace_std, mcmc_mean,
    se_mean, mcmc_std, se_std, ess, rhat, converged``, and ``std_vs_modal`` (the
    ratio of this posterior's std to the modal posterior's) and
    ``shift_vs_modal`` (the mean difference in modal stds) when the modal run is
    in the study.
    """
    t0 = time.perf_counter()
    doc: dict = {"models": {}, "table": [], "seed": seed, "replicates": replicates}
    for name in models:
        entry = run_model(name, replicates=replicates, seed=seed, min_ess=min_ess,
                          max_rhat=max_rhat, steps=steps, max_steps=max_steps, models=noise,
                          progress=progress)
        doc["models"][name] = entry
        doc["table"].extend(_rows(name, entry))
    doc["wall_s"] = time.perf_counter() - t0
    if plot:
        out_dir = Path(out) if out is not None else RESULTS
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "covariance_models_mcmc.json").write_text(json.dumps(doc, indent=1))
        (out_dir / "covariance_models_mcmc.txt").write_text(format_table(doc) + "\n")
        (out_dir / "covariance_models_mcmc.md").write_text(format_markdown(doc) + "\n")
    return doc


def format_markdown(doc: dict) -> str:
    """The study table as markdown: one table per model, a row per noise model and parameter.

    Columns: truth; the Laplace mean ± std (Eq. 36 of the paper's estimator for
    the residual densities, the constrained estimator for the modal one); the
    MCMC mean ± its Monte Carlo error σ/√ESS and std ± σ/√(2 ESS); the std and
    mean shift relative to the modal posterior; ESS, R̂, converged.
    """
    out = []
    for name, entry in doc["models"].items():
        out += [f"### {name} (A3 E[MAC] = {entry['a3_expected_mac']:.5f} from "
                f"{entry['replicates']} replicates)", "",
                "| noise | parameter | truth | Laplace mean ± std | MCMC mean ± MC err | "
                "MCMC std ± MC err | std / modal std | (mean − modal mean) / modal std | "
                "ESS | R̂ | CPU-s | converged |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        runs = entry["runs"]
        ref = runs.get("modal")
        for label, run in runs.items():
            if run.get("no_posterior"):
                continue
            for j, pname in enumerate(entry["parameters"]):
                lap = f"{run['laplace_mean'][j]:.5g} ± {run['laplace_std'][j]:.3g}"
                mean = format_with_error(run["mcmc_mean"][j], run["se_mean"][j])
                std = format_with_error(run["mcmc_std"][j], run["se_std"][j])
                ratio = shift = ""
                if ref is not None:
                    rs, rse = ref["mcmc_std"][j], ref["se_std"][j]
                    q = run["mcmc_std"][j] / rs
                    # error of a ratio of independent estimates (0 for the modal row itself)
                    qe = 0.0 if run is ref else q * np.hypot(run["se_std"][j] / run["mcmc_std"][j],
                                                             rse / rs)
                    ratio = format_with_error(q, qe) if qe > 0 else f"{q:.3f}"
                    d = (run["mcmc_mean"][j] - ref["mcmc_mean"][j]) / rs
                    de = 0.0 if run is ref else np.hypot(run["se_mean"][j],
                                                         ref["se_mean"][j]) / rs
                    shift = format_with_error(d, de) if de > 0 else f"{d:.2f}"
                out.append(f"| {label} | {pname} | {entry['truth'][j]:.4g} | {lap} | {mean} | "
                           f"{std} | {ratio} | {shift} | {run['ess'][j]:.0f} | "
                           f"{run['rhat'][j]:.4f} | {run['cpu_s']:.0f} | "
                           f"{'yes' if run['converged'] else 'no'} |")
        out += ["", "Laplace: " + "; ".join(
            f"{label} from {run['laplace_method']} ({run['laplace_covariance']}"
            f"{'' if run['update_converged'] else ', update NOT converged'})"
            for label, run in runs.items() if not run.get("no_posterior")), ""]
        out += [_no_posterior_line(label, run, entry["parameters"])
                for label, run in runs.items() if run.get("no_posterior")]
    return "\n".join(out)


def _no_posterior_line(label: str, run: dict, names: Sequence[str]) -> str:
    """One line on a noise model that gives no posterior (:func:`no_posterior`)."""
    def vec(v):
        return ", ".join(f"{n} {x:.3g}" for n, x in zip(names, v))

    return (f"{label}: no posterior, not sampled. The paper's estimator does not converge "
            f"({run['reason']}); it ends at {vec(run['estimate'])}, and with the variance "
            f"floor halved at {vec(run['estimate_half_floor'])}. The misfit at the truth is "
            f"{run['misfit_truth']:.3g} over {run['n_terms']} terms, "
            f"{100 * run['floor_share_of_misfit']:.0f} % of it on rows at the floor.")


#: The columns of :func:`format_table` (a missing ratio to the modal run prints nan).
TABLE_COLUMNS = (
    Column("model", "model", "<13"), Column("noise", "noise", "<7"),
    Column("param", "parameter", "<7"), Column("truth", "truth", ">8.4g"),
    Column("Lap.mean", "laplace_mean", ">10.5g"), Column("Lap.std", "laplace_std", ">10.3g"),
    Column("MCMC mean", "mcmc_mean", ">11.5g"), Column("+-", "se_mean", ">9.2g"),
    Column("MCMC std", "mcmc_std", ">10.3g"), Column("+-", "se_std", ">9.2g"),
    Column("std/modal", "std_vs_modal", ">10.3f"),
    Column("shift/modal", "shift_vs_modal", ">12.2f"), Column("ESS", "ess", ">7.0f"),
    Column("Rhat", "rhat", ">7.3f"),
    Column("conv", lambda r: "yes" if r["converged"] else "no", gap=1),
)


def format_table(doc: dict) -> str:
    """The study table as text, one row per model, noise model and parameter."""
    lines = text_table(TABLE_COLUMNS, doc["table"])
    for name, entry in doc["models"].items():
        lines += [f"{name} " + _no_posterior_line(label, run, entry["parameters"])
                  for label, run in entry["runs"].items() if run.get("no_posterior")]
    return "\n".join(lines)


def combine(docs: Sequence[dict]) -> dict:
    """One study document from several runs (e.g. models or noise models run apart).

    The runs of a model that appears in more than one document are merged (its
    data are the same for the same seed and replicates); the table is rebuilt.
    """
    out: dict = {"models": {}, "table": [], "wall_s": sum(d.get("wall_s", 0.0) for d in docs)}
    for d in docs:
        for name, entry in d["models"].items():
            if name in out["models"]:
                if entry["a3_expected_mac"] != out["models"][name]["a3_expected_mac"]:
                    raise ValueError(f"{name}: the runs come from different data")
                out["models"][name]["runs"].update(entry["runs"])
            else:
                out["models"][name] = json.loads(json.dumps(entry))
    for name, entry in out["models"].items():
        order = [k for k in NOISE_MODELS if k in entry["runs"]]
        entry["runs"] = {k: entry["runs"][k] for k in order}
        out["table"].extend(_rows(name, entry))
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=["planar-truss", "ladder"])
    ap.add_argument("--noise", nargs="*", default=list(NOISE_MODELS))
    ap.add_argument("--replicates", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--min-ess", type=float, default=1000.0)
    ap.add_argument("--max-rhat", type=float, default=1.01)
    ap.add_argument("--steps", type=int, default=1000, help="first run length per density")
    ap.add_argument("--max-steps", type=int, default=100000,
                    help="stop extending an unconverged chain at this length")
    ap.add_argument("--plot", action="store_true", help="write the table and the JSON")
    ap.add_argument("--out", default=None)
    ap.add_argument("--progress", action="store_true",
                    help="print the sampler's tau, ESS and R-hat at every extension of a chain")
    ap.add_argument("--combine", nargs="+", default=None, metavar="JSON",
                    help="write the tables of these study JSON files together (no sampling)")
    a = ap.parse_args()
    if a.combine:
        result = combine([json.loads(Path(f).read_text()) for f in a.combine])
        out_dir = Path(a.out) if a.out is not None else RESULTS
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "covariance_models_mcmc.json").write_text(json.dumps(result, indent=1))
        (out_dir / "covariance_models_mcmc.txt").write_text(format_table(result) + "\n")
        (out_dir / "covariance_models_mcmc.md").write_text(format_markdown(result) + "\n")
        print(format_markdown(result))
        raise SystemExit(0)
    result = main(a.models, replicates=a.replicates, seed=a.seed, min_ess=a.min_ess,
                  max_rhat=a.max_rhat, steps=a.steps, max_steps=a.max_steps, noise=a.noise,
                  plot=a.plot, out=a.out, progress=a.progress)
    print(format_table(result))
    print(f"wall time {result['wall_s']:.0f} s")
