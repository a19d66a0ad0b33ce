"""Tables 4–6 analog: the staged LADDER update of Sec. V.B on synthetic data.

Problem (Alvin 1997, Sec. V.B): a welded two-rung ladder of thin-wall steel
tube (CBEAM rails and rungs, 6-DOF joint springs at the four welds), 96
sensor DOFs at 16 locations, 14 test modes, and the Table 3 parameters: joint
springs K_ux … K_θz (prior COV 100 %) and the tube's I1, I2, J (prior COV
3 %); K_ux and K_uz are held.  The paper updated in three stages — the
rotational springs on modes 1–8 with a statically reduced model, then with
I1, I2, J on modes 1–9, then with K_uy on modes 1–12 with projection — and
brought the largest frequency error from 43 % to below 4 %, with updated COVs
far below the prior ones and modes 13, 14 (not used) improved.

Here the test is synthetic (:func:`bayesupdate.cli.demo.make_ladder_demo_data`):
the shipped ``ladder.bdf`` at the Table 5 ratios (K_uy 0.425, K_θx 0.258,
K_θy 104, K_θz 1.46, I1 0.9415, I2 0.9178, J 1.0091), Appendix noise (σ_ω² =
0.1140 (rad/s)², E[MAC] = 0.999, isotropic in sensor units), and the case
file ``bayesupdate/data/ladder.toml``.  :func:`main` regenerates the data for
a seed (seed 0 gives the shipped files), runs the stages and returns:

* the Table 4/6 analog: max |frequency error| over the updating modes 1–12
  before and after, and modes 13, 14 (withheld) before and after;
* the Table 5 analog: estimate relative to initial against the truth ratio,
  prior and posterior COV;
* an identifiability screen (the paper's reason to hold K_ux, K_uz): the
  frequency information sqrt(Σ_i (∂ω_i/∂ln p / σ_ω)²) of modes 1–12 at the
  initial model, per parameter of Table 3.

What it shows (seed 0; see :mod:`bayesupdate.cli.demo` for the reasons of the
method choices): the max error falls from 14.7 % (mode 4; our initial model
is closer to its truth than the paper's was) to 0.23 %, the withheld modes
from 1.27 % and 2.16 % to 0.25 % and 0.16 % (MAC of mode 14 from 0.81 to
0.999), every freed COV falls (100 % → 0.3–5.5 %, 3 % → 0.06–0.3 %).  K_θx,
K_θz, I1, I2 come back within 1.5 % of the truth; J is 4 % high and K_θy is
9.5 instead of 104 (above about 10 the weld is rigid for these modes), both
well outside their Laplace σ, so those COVs are not calibrated; K_uy (as
insensitive as K_ux and K_uz, information 2.0 against 363 for K_θx) is not
freed and stays at 1.0 against a truth of 0.425.

Run ``python studies/ladder.py`` to print the tables and write the report to
``studies/results/ladder/``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from bayesupdate.cli.demo import (
    LADDER_SIGMA_OMEGA,
    LADDER_TRUTH,
    make_ladder_demo_data,
    run_ladder,
)
from bayesupdate.io.nastran import LADDER_BDF_PARAMETERS, ladder_bdf_path, read_bdf_model
from bayesupdate.modal.eigen import solve_modes
from bayesupdate.report.document import withheld_modes

UPDATING = tuple(range(1, 13))
WITHHELD = (13, 14)


def frequency_information(n_modes: int = 12, sigma_omega: float = LADDER_SIGMA_OMEGA) -> dict:
    """Frequency information of each Table 3 parameter at the initial ladder.

    sqrt(Σ_i (∂ω_i/∂ln p_j / σ_ω)²) over the lowest ``n_modes`` flexible
    modes, with ∂λ_i/∂p_j = φ_iᵀ(∂K/∂p_j − λ_i ∂M/∂p_j)φ_i (mass-normalized
    φ) and ∂ω = ∂λ / 2ω: how many σ_ω the frequencies move for a unit change
    of ln p_j, all else held.

    Parameters
    ----------
    n_modes : int
    sigma_omega : float
        rad/s.

    Returns
    -------
    dict of str to float
    """
    pm = read_bdf_model(ladder_bdf_path(), parameters=LADDER_BDF_PARAMETERS).assemble()
    p = pm.initial
    sol = solve_modes(pm.stiffness(p), pm.mass(p), n_modes)
    phi, lam = sol.shapes, sol.eigenvalues
    out = {}
    for j, (dK, dM) in enumerate(zip(pm.stiffness_derivatives(p), pm.mass_derivatives(p))):
        dlam = np.einsum("ij,ij->j", phi, dK @ phi) - lam * np.einsum("ij,ij->j", phi, dM @ phi)
        domega = p[j] * dlam / (2.0 * np.sqrt(lam))
        out[pm.names[j]] = float(np.sqrt(np.sum((domega / sigma_omega) ** 2)))
    return out


def _errors(rows, numbers, wanted) -> dict[int, dict]:
    return {numbers[r.test_mode - 1]: {"diff_pct": float(r.diff_pct), "mac": float(r.mac),
                                       "model_mode": int(r.model_mode)}
            for r in rows if numbers[r.test_mode - 1] in wanted}


def main(out: str | Path | None = None, plot: bool = False, seed: int = 0) -> dict:
    """Run the three stages on synthetic LADDER data and return the Table 4–6 numbers.

    Parameters
    ----------
    out : path-like, optional
        Directory for ``ladder.json`` (and, with ``plot``, the report).
    plot : bool
        Also write ``report.md``/``report.html`` with figures into ``out``
        (default ``studies/results/ladder``).
    seed : int
        Noise seed of the synthetic test (0: the shipped data).

    Returns
    -------
    dict
        ``max_error_pct`` {"before", "after"} over modes 1–12, ``withheld``
        {mode: {"before", "after"}} (|error| %, and MAC), ``parameters``
        {name: {"estimate_ratio", "truth_ratio", "cov_initial_pct",
        "cov_updated_pct", "freed"}}, ``stages`` (name, modes, reduction,
        iterations, converged, seconds), ``information`` (screen) and
        ``seconds``.
    """
    with tempfile.TemporaryDirectory() as tmp:
        case = make_ladder_demo_data(tmp, seed=seed)["case"]
        run = run_ladder(case)
        spec = run.spec
        if plot:
            from bayesupdate.report.document import write_update_report
            from bayesupdate.workflows.report_data import report_data_of

            target = Path(out) if out is not None else \
                Path(__file__).resolve().parent / "results" / "ladder"
            write_update_report(target, report_data_of(run))
    numbers = spec.mode_numbers
    assert tuple(withheld_modes(spec)) == WITHHELD
    before = _errors(run.before, numbers, numbers)
    after = _errors(run.after, numbers, numbers)
    last = {}
    for _, res in run.results:
        for j, name in enumerate(res.names):
            last[name] = float(res.cov_pct_updated[j])
    params = {}
    for j, q in enumerate(spec.model.parameters):
        params[q.name] = {
            "estimate_ratio": float(run.estimate[j] / q.initial),
            "truth_ratio": float(LADDER_TRUTH[q.name] / q.initial),
            "cov_initial_pct": 100.0 * float(q.prior_cov),
            "cov_updated_pct": last.get(q.name),
            "freed": q.name in last,
        }
    doc = {
        "seed": seed,
        "max_error_pct": {k: max(abs(rows[m]["diff_pct"]) for m in UPDATING)
                          for k, rows in (("before", before), ("after", after))},
        "withheld": {m: {"before": abs(before[m]["diff_pct"]), "after": abs(after[m]["diff_pct"]),
                         "mac_before": before[m]["mac"], "mac_after": after[m]["mac"]}
                     for m in WITHHELD},
        "modes": {"before": before, "after": after},
        "parameters": params,
        "stages": [{"name": st.name, "parameters": list(st.parameters), "modes": list(st.modes),
                    "reduction": st.reduction, "extra_dofs": len(st.extra_dofs),
                    "iterations": res.iterations, "converged": bool(res.converged),
                    "reason": res.reason} for st, res in run.results],
        "information": frequency_information(),
        "seconds": run.seconds,
    }
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "ladder.json").write_text(json.dumps(doc, indent=2), encoding="utf-8")
    return doc


def _print(doc: dict) -> None:
    print(f"Table 4/6 analog (seed {doc['seed']}): max |freq error| over modes 1-12 "
          f"{doc['max_error_pct']['before']:.2f} % -> {doc['max_error_pct']['after']:.2f} %")
    for m, w in doc["withheld"].items():
        print(f"  withheld mode {m}: |error| {w['before']:.2f} % -> {w['after']:.2f} %, "
              f"MAC {w['mac_before']:.4f} -> {w['mac_after']:.4f}")
    print("Table 5 analog:")
    print(f"  {'param':6s} {'final/init':>10s} {'truth':>8s} {'COV% init':>9s} {'COV% upd':>9s}"
          f" {'info':>8s}")
    for name, p in doc["parameters"].items():
        cu = f"{p['cov_updated_pct']:9.3g}" if p["freed"] else f"{'held':>9s}"
        print(f"  {name:6s} {p['estimate_ratio']:10.4f} {p['truth_ratio']:8.4g} "
              f"{p['cov_initial_pct']:9.3g} {cu} {doc['information'][name]:8.3g}")
    for name in ("K_ux", "K_uz"):
        print(f"  {name:6s} {'held':>10s} {1.0:8.4g} {'':9s} {'':9s} "
              f"{doc['information'][name]:8.3g}")
    for st in doc["stages"]:
        print(f"  stage {st['name']!r}: modes {st['modes'][0]}-{st['modes'][-1]}, "
              f"{st['reduction']}, {st['iterations']} iterations, {st['reason']}")
    print(f"stages: {doc['seconds']:.1f} s")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "results"
                                              / "ladder"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    _print(main(args.out, plot=True, seed=args.seed))
    sys.exit(0)
