"""Bias and coverage with few sensors: the constrained estimator beside the paper's.

A real modal test has about a hundred sensors on a model of 10^3–10^5 DOFs.
This study measures, by Monte Carlo over noisy replicate tests, whether the
default estimator (``constrained``: latent test modes, DESIGN §4c) is
consistent there, and how the paper's residual estimator (Gauss–Newton on the
Eq. 34-weighted dynamic residual, W = K⁺ held) fares on the same data.

Structures (each at three sizes, sparse sensors, Appendix noise):

* the ``frame-tower`` example (Beam3D space frame, 9 E parameters, prior COV
  30 %, 96 translational sensors, 12 modes);
* a clamped rectangular space truss (Bar elements, 12 DOFs per bay, 6 E parameters
  (longerons, battens, diagonals in the lower and upper halves), prior COV
  30 %, 12 translational sensors, 6 modes), built here.

Per replicate the truth is drawn from the prior, N(p₀, Q_p), redrawn in the
rare case (about 0.4 % of draws per parameter at 30 % COV) that a parameter
falls below 25 % of nominal; test modes carry A1 noise (σ_ω = 0.2 % of the
first circular frequency) and A2 noise (E[MAC] = 0.999), and every estimator
starts from the nominal model.  Truths from the prior are what makes the
frequentist coverage of a Bayesian interval nominal where the prior matters:
with truths drawn from a narrower set than the prior (``--truth uniform``,
within ±20 % of nominal, an earlier version of this study), the directions
that the data leave to the prior over-cover, and so do the parameters
correlated with them (measured on the 768-DOF truss: std of z 0.38 on the
prior-dominated lower diagonals and 0.8 on the well-determined longerons,
pooled coverage 0.983, for ``constrained`` and eigensensitivity alike).  Per estimator and
size the table gives, over the replicates that converged: the bias in σ per
parameter, mean(p̂ − p_true)/rms(σ̂) (its largest |·|, "bias/σ"; standard error
std(p̂ − p_true)/(√n rms(σ̂)), per parameter in the JSON); beside it the mean of
z = (p̂ − p_true)/σ̂ (its largest |·|, "mean z", standard error 1/√n), which
differs from the bias where σ̂ varies between replicates with the error (on the
3072-DOF truss the replicates whose σ̂ of the lower diagonals is small have
negative errors: mean z −0.52 where the bias is −0.36 σ); the pooled 95 %
coverage of p̂ ± 1.96 σ̂ over all
parameters and replicates; the share converged; and the median CPU time per
fit.  σ̂ is each estimator's own posterior standard deviation (Laplace for
``constrained``, the Gauss–Newton form of Eq. 36 for the paper's).

Run ``python studies/consistency_at_scale.py`` (the full run: 30 replicates
per size for the default, fewer for the paper's estimator at 10^4 DOFs, which
costs ~1 CPU-minute a fit; about two CPU-hours) to print the table and write
``studies/results/consistency_at_scale.json``; ``--quick`` for a short run.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bayesupdate.estimate.update import update
from bayesupdate.fem.elements import Bar
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.fem.model import Model
from bayesupdate.io.outputs import write_json
from bayesupdate.measured import simulate
from bayesupdate.modal import solve_modes

EXPECTED_MAC = 0.999
SIGMA_OMEGA_REL = 0.002
TRUTH_RANGE = 0.2  # --truth uniform: within ±20 % of nominal
TRUTH_FLOOR = 0.25  # --truth prior: redraw below a quarter of nominal
PRIOR_COV = 0.3
ESTIMATORS = {
    "constrained (default)": {"method": "constrained"},
    "paper: Gauss-Newton, W=K+": {"method": "gauss-newton", "weighting": "flexibility"},
}

# ------------------------------------------------------------ the space truss
TRUSS_WIDTH = 1.0  # m (x)
TRUSS_DEPTH = 0.8  # m (y): a rectangle, so that the two bending families are apart
TRUSS_BAY = 1.0  # m
TRUSS_STEEL = {"E": 2.0e11, "rho": 7850.0}  # Pa, kg/m^3
TRUSS_AREAS = {"long": 2.0e-3, "batt": 1.0e-3, "diag": 1.0e-3}  # m^2


def _truss_node(station: int, corner: int) -> int:
    return 1 + 4 * station + corner


def space_truss(bays: int) -> Model:
    """A rectangular space truss of ``bays`` bays, clamped at its base (12 DOFs per bay).

    Four longerons along z at the corners of a 1 m × 0.8 m rectangle; at every station a
    ring of four battens and one batten-plane diagonal (so that the rectangle
    cannot shear); one diagonal in each of the four faces of every bay.  Steel
    bars with consistent mass.  Parameters ``E_long0/1``, ``E_batt0/1``,
    ``E_diag0/1`` scale E of each member family in the lower and upper halves
    (prior COV 30 %).

    Parameters
    ----------
    bays : int
        Number of bays (≥ 4).

    Returns
    -------
    Model
    """
    model = Model(name=f"space-truss-{bays}")
    corners = [(0.0, 0.0), (TRUSS_WIDTH, 0.0), (TRUSS_WIDTH, TRUSS_DEPTH), (0.0, TRUSS_DEPTH)]
    for s in range(bays + 1):
        for c, (x, y) in enumerate(corners):
            model.add_node(_truss_node(s, c), x, y, s * TRUSS_BAY)
    members: list[tuple[int, int, str]] = []
    for s in range(bays + 1):
        half = "0" if s <= bays // 2 else "1"
        lower = "0" if s < bays // 2 else "1"
        if s > 0:
            members += [(_truss_node(s, c), _truss_node(s, (c + 1) % 4), f"batt{half}")
                        for c in range(4)]
            members.append((_truss_node(s, 0), _truss_node(s, 2), f"batt{half}"))
        if s < bays:
            members += [(_truss_node(s, c), _truss_node(s + 1, c), f"long{lower}")
                        for c in range(4)]
            members += [(_truss_node(s, c), _truss_node(s + 1, (c + 1) % 4), f"diag{lower}")
                        for c in range(4)]
    for eid, (a, b, group) in enumerate(members, start=1):
        props = {"E": TRUSS_STEEL["E"], "A": TRUSS_AREAS[group[:4]], "rho": TRUSS_STEEL["rho"]}
        model.add(Bar(eid, (a, b), props, group=group))
    for c in range(4):
        model.fix(_truss_node(0, c))
    for fam, words in (("long", "longerons"), ("batt", "battens"), ("diag", "face diagonals")):
        for h, where in enumerate(("lower", "upper")):
            model.add_parameter(f"E_{fam}{h}", "E", group=f"{fam}{h}", prior_cov=PRIOR_COV,
                                description=f"E of the {where}-half {words}")
    return model


def truss_sensors(bays: int) -> list[tuple[int, str]]:
    """12 DOFs: ux, uy at corners 0 and 2 of the stations at 1/3, 2/3 and the tip."""
    stations = sorted({max(1, round(bays / 3)), max(2, round(2 * bays / 3)), bays})
    return [(_truss_node(s, c), lab) for s in stations for c in (0, 2) for lab in ("ux", "uy")]


# ------------------------------------------------------------------ the cases
@dataclass(frozen=True)
class Structure:
    """One structure at one size."""

    name: str
    size: int
    n_modes: int

    def build(self):
        """(ParametricModel, measured DOF indices)."""
        if self.name == "frame-tower":
            pm = example("frame-tower", levels=self.size).assemble()
            return pm, pm.dofs.indices(measured_dofs("frame-tower", levels=self.size))
        pm = space_truss(self.size).assemble()
        return pm, pm.dofs.indices(truss_sensors(self.size))


def draw_truth(pm, rng: np.random.Generator, how: str = "prior") -> np.ndarray:
    """A true parameter vector: from the prior (default) or uniform within ±20 %.

    ``"prior"`` draws p ~ N(p₀, diag(σ_p²)) and redraws while any parameter is
    below ``TRUTH_FLOOR`` × nominal (a soft member at a quarter of its
    stiffness is already an extreme structure); ``"uniform"`` draws each
    parameter uniformly within ±``TRUTH_RANGE`` of nominal.
    """
    p0 = pm.initial
    if how == "uniform":
        return p0 * (1.0 + TRUTH_RANGE * rng.uniform(-1.0, 1.0, pm.n_params))
    if how != "prior":
        raise ValueError(f"unknown truth distribution {how!r}: use 'prior' or 'uniform'")
    std = np.array([q.prior_std for q in pm.parameters], dtype=float)
    while True:
        truth = p0 + std * rng.standard_normal(pm.n_params)
        if np.all(truth >= TRUTH_FLOOR * p0):
            return truth


def replicate(pm, dofs, n_modes: int, seed: int, truth_from: str = "prior"):
    """A true parameter vector (:func:`draw_truth`) and one noisy test (A1 and A2 noise)."""
    rng = np.random.default_rng(seed)
    truth = draw_truth(pm, rng, truth_from)
    f1 = solve_modes(pm.stiffness(truth), pm.mass(truth), 1).frequencies_hz[0]
    test = simulate(pm, dofs, n_modes, truth=truth, expected_mac=EXPECTED_MAC,
                    sigma_omega=SIGMA_OMEGA_REL * 2 * np.pi * f1, rng=rng)[0]
    return truth, test


def run_structure(structure: Structure, replicates: dict[str, int], seed0: int = 0,
                  max_iter: int = 200, truth_from: str = "prior") -> dict:
    """Every estimator on the replicates of one structure; z-scores, coverage, times.

    ``max_iter`` is :func:`~bayesupdate.estimate.update.update`'s own default: the
    study measures what a user gets.  At 60, 3 of 30 space-truss replicates
    stopped unconverged, their J still falling by 0.02–0.1 per iteration (the
    damping held at 1e-4 for 50 iterations); with 200 every one converges (replicate
    3 at 72 iterations).
    """
    pm, dofs = structure.build()
    n_max = max(replicates.values())
    cases = [replicate(pm, dofs, structure.n_modes, seed0 + k, truth_from)
             for k in range(n_max)]
    out = {"structure": structure.name, "size": structure.size, "n_dof": pm.n_dof,
           "n_meas": len(dofs), "n_modes": structure.n_modes, "n_params": pm.n_params,
           "estimators": {}}
    for label, options in ESTIMATORS.items():
        z, z_all, times, converged = [], [], [], 0
        errors, stds = [], []
        n = replicates.get(label, 0)
        for truth, test in cases[:n]:
            t0 = time.process_time()
            try:
                res = update(pm, test, max_iter=max_iter, keep_evaluation=False, **options)
            except Exception as exc:  # noqa: BLE001 - a failed fit is a result here
                times.append(time.process_time() - t0)
                out.setdefault("errors", []).append(f"{label}: {exc}")
                continue
            times.append(time.process_time() - t0)
            std = res.std_gn
            if np.all(np.isfinite(std)) and np.all(std > 0):
                z_all.append((res.estimate - truth) / std)
                if res.converged:
                    converged += 1
                    z.append(z_all[-1])
                    errors.append(res.estimate - truth)
                    stds.append(std)
        z_arr = np.array(z).reshape(-1, pm.n_params)
        z_every = np.array(z_all).reshape(-1, pm.n_params)
        entry = {"replicates": n, "converged": converged,
                 "median_cpu_s": float(np.median(times)) if times else None}
        if z_arr.shape[0]:
            mean_z = z_arr.mean(axis=0)
            err = np.array(errors).reshape(-1, pm.n_params)
            rms_std = np.sqrt(np.mean(np.array(stds).reshape(-1, pm.n_params) ** 2, axis=0))
            bias = err.mean(axis=0) / rms_std
            bias_se = err.std(axis=0, ddof=1) / np.sqrt(err.shape[0]) / rms_std
            entry.update({
                "bias_sigma": bias.tolist(),
                "bias_sigma_se": bias_se.tolist(),
                "max_abs_bias_sigma": float(np.abs(bias).max()),
                "mean_z": mean_z.tolist(),
                "max_abs_mean_z": float(np.abs(mean_z).max()),
                "bias_se": float(1.0 / np.sqrt(z_arr.shape[0])),
                "errors": err.tolist(),
                "stds": np.array(stds).reshape(-1, pm.n_params).tolist(),
                "coverage95": float(np.mean(np.abs(z_arr) <= 1.959964)),
                "coverage95_per_param": np.mean(np.abs(z_arr) <= 1.959964, axis=0).tolist(),
                "coverage_se": float(np.sqrt(0.95 * 0.05 / z_arr.size)),
            })
        if z_every.shape[0] > z_arr.shape[0]:
            # the replicates that stopped unconverged (iteration limit) counted too
            entry.update({
                "all_stopped": int(z_every.shape[0]),
                "all_max_abs_bias_sigma": float(np.abs(z_every.mean(axis=0)).max()),
                "all_coverage95": float(np.mean(np.abs(z_every) <= 1.959964)),
            })
        out["estimators"][label] = entry
    return out


def main(sizes: dict[str, list[int]] | None = None, replicates: int = 30,
         paper_replicates: dict[int, int] | None = None, seed0: int = 0,
         out: str | Path | None = None, truth_from: str = "prior") -> list[dict]:
    """Run the study; return one record per structure and size.

    Parameters
    ----------
    sizes : dict, optional
        ``{"frame-tower": [levels, ...], "space-truss": [bays, ...]}``.
    replicates : int
        Replicates per size for the default estimator.
    paper_replicates : dict, optional
        Replicates of the paper's estimator by n_dof threshold
        (``{n_dof_max: count}``; default: all up to 4,000 DOFs, 10 above).
    seed0 : int
    out : path, optional
        JSON output path.
    truth_from : {"prior", "uniform"}
        How the truths are drawn (:func:`draw_truth`).
    """
    sizes = sizes or {"frame-tower": [8, 28, 139], "space-truss": [8, 64, 256]}
    modes = {"frame-tower": 12, "space-truss": 6}
    records = []
    for name, values in sizes.items():
        for size in values:
            st = Structure(name, size, modes[name])
            n_dof = (72 * size) if name == "frame-tower" else 12 * size
            n_paper = replicates
            for limit, count in sorted((paper_replicates or {4000: replicates,
                                                            10**9: 10}).items()):
                if n_dof <= limit:
                    n_paper = min(count, replicates)
                    break
            rec = run_structure(st, {"constrained (default)": replicates,
                                     "paper: Gauss-Newton, W=K+": n_paper}, seed0=seed0,
                                truth_from=truth_from)
            records.append(rec)
            print(format_record(rec), flush=True)
    if out is not None:
        write_json(out, records, indent=2)
    return records


def format_record(rec: dict) -> str:
    """One table block per structure and size."""
    lines = [f"{rec['structure']} {rec['size']}: {rec['n_dof']} DOFs, {rec['n_meas']} sensors, "
             f"{rec['n_modes']} modes, {rec['n_params']} parameters"]
    for label, e in rec["estimators"].items():
        if "mean_z" not in e:
            lines.append(f"  {label:28s} {e['converged']}/{e['replicates']} converged")
            continue
        lines.append(
            f"  {label:28s} bias/sigma max {e['max_abs_bias_sigma']:6.2f}"
            f"  mean z max {e['max_abs_mean_z']:6.2f} (se {e['bias_se']:.2f})"
            f"  coverage95 {e['coverage95']:.3f} (se {e['coverage_se']:.3f})"
            f"  converged {e['converged']}/{e['replicates']}"
            f"  median CPU {e['median_cpu_s']:.1f} s")
        if "all_stopped" in e:
            lines.append(
                f"  {'':28s} with the unconverged: bias/sigma max "
                f"{e['all_max_abs_bias_sigma']:6.2f}  coverage95 {e['all_coverage95']:.3f}"
                f"  ({e['all_stopped']} replicates with a finite covariance)")
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, 10 replicates")
    ap.add_argument("--replicates", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--truth", choices=("prior", "uniform"), default="prior",
                    help="truths drawn from the prior (default) or within ±20 %% of nominal")
    ap.add_argument("--sizes", nargs="+", default=None, metavar="NAME=N,N",
                    help="e.g. frame-tower=8,28 space-truss=8 (default: three sizes each)")
    ap.add_argument("--out", default=None, help="JSON output path")
    ap.add_argument("--paper-replicates", type=int, default=None,
                    help="replicates of the paper's estimator (default: as --replicates up to "
                         "4,000 DOFs, 10 above)")
    args = ap.parse_args()
    results = args.out or Path(__file__).parent / "results" / "consistency_at_scale.json"
    chosen = ({k: [int(v) for v in vals.split(",")]
               for k, vals in (item.split("=", 1) for item in args.sizes)}
              if args.sizes else None)
    if args.quick:
        main(chosen or {"frame-tower": [8, 14], "space-truss": [8, 32]}, replicates=10,
             seed0=args.seed, out=results, truth_from=args.truth)
    else:
        paper = ({10**9: args.paper_replicates} if args.paper_replicates is not None
                 else None)
        main(chosen, replicates=args.replicates, paper_replicates=paper, seed0=args.seed,
             out=results, truth_from=args.truth)
