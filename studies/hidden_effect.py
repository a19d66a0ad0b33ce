"""Study: does the discovery workflow name a hidden effect and close the gap by adding it.

Problem.  Updating parameters cannot fix a model that lacks a piece of
physics (Alvin 1997, Sec. V.B: the LADDER needed joint springs before any
update worked).  Here synthetic LADDER-frame data (``example("ladder-frame")``,
96 sensor DOFs at 16 locations, the 14 lowest flexible modes above a test band
of 37.6 Hz, half the nominal first frequency — suspension modes of a free–free
test lie below it) are made from a truth model that contains one effect the
updating model lacks, with the Appendix noise (σ_ω² = 0.1140 (rad/s)², i.e.
σ_ω = 0.3376 rad/s, and E[MAC] = 0.999).  The model updated is the nominal
ladder with the tube section properties I1, I2, J free (prior COV 3 %, Table
3; truth 1) and the joint rates held at nominal (truth nominal, except for
the hidden joint).  :func:`bayesupdate.discovery.discover.discover` runs with every
registered effect kind as a candidate (joint_spring, added_mass,
support_spring, stiffness_loss, missing_element) and the default settings.

Hidden effects (drawn per trial with ``SeedSequence(seed)``):

``joint_spring``
    one of the four rung–rail joints (Spring6 elements 45–48), one rotational
    direction (rx, ry, rz in the joint axes), its rate at a factor drawn
    log-uniformly in [0.05, 0.3] of nominal (a flexible weld).
``added_mass``
    an unmodelled point mass at one of the 16 sensor locations.
``support_spring``
    a spring to ground in uz (a suspension or fixture contact) at one node of
    the rails or rungs (not the rung-end nodes that coincide with rail nodes),
    at most 400 N/mm so that the suspension modes stay below the test band.

"Large enough to matter".  After adding the right effect the largest frequency
error is set by the test noise (≈ 0.13 %: the largest of 14 errors of σ_ω at
75–700 Hz), so a 5× reduction is only possible when the effect moves some
frequency by well over 0.65 %.  The joint range above moves them by 1–18 %.
The mass and the support spring are sized per trial so that the largest
change of the 14 test frequencies (truth against nominal, sorted) is
s ~ U[1 %, 3 %], 8–23 times the frequency noise of the first mode
(σ_ω/ω₁ = 0.07 %); the physical sizes this gives are reported
(``size_range``).  With ``mass_fraction=(lo, hi)`` the masses are drawn instead
as a uniform fraction of the sensor location's local mass (e.g. the issue's
5–20 %), to measure the rates for smaller masses.

Reported per kind: the rate at which the first effect found has the right
kind and location (joint: the spring element; mass and support spring: the
node or a node at the same point — the rail and rung-end nodes of a welded
joint coincide, and a spring at one cannot be told from one at the other;
``right_strict_rate`` counts the exact node only), of the right direction
too, the ratio of the largest frequency error before (step 0: I1, I2, J
updated, no effect) and after adding the effects found, the rate of both
(right and ratio ≥ 5), the coverage of the true value by the reported 95 %
interval, how often the hidden location is among the 6 nodes of largest
Eq. 7 residual at step 0 (``eq7_top6_rate``: the paper's zooming alone),
and the run time; and, on data with nothing hidden, the rate of "nothing
missing" (its complement is the false-alarm rate of the whole workflow).

Run ``python studies/hidden_effect.py`` for the full study (50 trials per kind
and 50 without an effect); it prints a table and writes
``studies/results/hidden_effect.json`` and ``.png``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from bayesupdate.discovery.discover import discover, parse_hide
from bayesupdate.discovery.effects import local_mass
from bayesupdate.fem.examples import _ladder_sensor_nodes, example, measured_dofs
from bayesupdate.measured import simulate
from bayesupdate.modal.eigen import solve_modes

KINDS = ("joint_spring", "added_mass", "support_spring")
SIGMA_OMEGA = math.sqrt(0.1140)  # rad/s, Appendix
EXPECTED_MAC = 0.999
N_MODES = 14
UPDATED = ("I1", "I2", "J")
JOINTS = (45, 46, 47, 48)
JOINT_DIRECTIONS = ("rx", "ry", "rz")
JOINT_FACTOR = (0.05, 0.3)
EFFECT_SIZE = (0.01, 0.03)
SUPPORT_MAX = 400.0  # N/mm
_RUNG_ENDS = (3000, 3006, 4000, 4006)


def ladder_setup(updated: Sequence[str] = UPDATED):
    """The updating model (``updated`` free), the sensor DOF indices and the test band (Hz)."""
    full = example("ladder-frame").assemble()
    unknown = sorted(set(updated) - set(full.names))
    if unknown:
        raise ValueError(f"unknown ladder parameters {unknown}; choose from {full.names}")
    model = full.fixed({n: 1.0 for n in full.names if n not in updated})
    dofs = model.dofs.indices(measured_dofs("ladder-frame"))
    f1 = solve_modes(model.stiffness(), model.mass(), 1).frequencies_hz[0]
    return model, dofs, 0.5 * float(f1)


def _band_frequencies(model, extra_k, extra_m, band: float) -> np.ndarray:
    K, M = model.stiffness(), model.mass()
    if extra_k is not None:
        K = K + extra_k
    if extra_m is not None:
        M = M + extra_m
    f = solve_modes(K, M, N_MODES + 6).frequencies_hz
    return f[f >= band][:N_MODES]


def _effect(model, spec: str, band: float, f0: np.ndarray) -> float:
    dk, dm, _ = parse_hide(spec, model)
    f = _band_frequencies(model, dk, dm, band)
    return float(np.max(np.abs(f / f0 - 1.0)))


def _size_for(model, make_spec, lo: float, hi: float, target: float, band, f0):
    """Bisection in log(size) for an effect of ``target`` (monotone in the size); None if > hi."""
    if _effect(model, make_spec(hi), band, f0) < target:
        return None
    a, b = math.log(lo), math.log(hi)
    for _ in range(18):  # relative precision exp(8 / 2**18) - 1 ~ 3e-5
        mid = 0.5 * (a + b)
        if _effect(model, make_spec(math.exp(mid)), band, f0) < target:
            a = mid
        else:
            b = mid
    return math.exp(0.5 * (a + b))


def draw_hidden(kind: str, model, rng: np.random.Generator, band: float, f0: np.ndarray,
                mass_fraction: tuple[float, float] | None = None) -> dict:
    """Draw one hidden effect: its ``--hide`` spec and the truth (kind, location, value)."""
    if kind == "joint_spring":
        eid = int(rng.choice(JOINTS))
        lab = str(rng.choice(JOINT_DIRECTIONS))
        f = float(math.exp(rng.uniform(*np.log(JOINT_FACTOR))))
        spec = f"joint_spring:e{eid}:{lab}:{f:.6g}"
        return {"kind": kind, "spec": spec, "node": None, "element": eid, "dof": lab, "value": f,
                "effect": _effect(model, spec, band, f0)}
    if kind == "added_mass":
        nodes = _ladder_sensor_nodes()
        while True:
            node = int(rng.choice(nodes))
            lm = local_mass(model, node)
            if mass_fraction is not None:
                m = float(rng.uniform(*mass_fraction)) * lm
            else:
                m = _size_for(model, lambda v, n=node: f"added_mass:{n}:{v:.8g}", 1e-3 * lm,
                              3.0 * lm, float(rng.uniform(*EFFECT_SIZE)), band, f0)
            if m is not None:
                break
        spec = f"added_mass:{node}:{m:.8g}"
        return {"kind": kind, "spec": spec, "node": node, "element": None, "dof": None,
                "value": m, "fraction_of_local_mass": m / lm,
                "effect": _effect(model, spec, band, f0)}
    if kind == "support_spring":
        nodes = [n for n in sorted(model.geometry.nodes) if n not in _RUNG_ENDS]
        while True:
            node = int(rng.choice(nodes))
            k = _size_for(model, lambda v, n=node: f"support_spring:{n}:uz:{v:.8g}", 0.1,
                          SUPPORT_MAX, float(rng.uniform(*EFFECT_SIZE)), band, f0)
            if k is not None:
                break
        spec = f"support_spring:{node}:uz:{k:.8g}"
        return {"kind": kind, "spec": spec, "node": node, "element": None, "dof": "uz",
                "value": k, "effect": _effect(model, spec, band, f0)}
    raise ValueError(f"unknown hidden kind {kind!r}; use one of {KINDS}")


def make_test(model, dofs, band: float, rng: np.random.Generator, spec: str | None = None):
    """Noisy test modes of the truth (model + hidden effect) in the test band."""
    dk, dm = (None, None) if spec is None else parse_hide(spec, model)[:2]
    sim = simulate(model, dofs, N_MODES + 6, sigma_omega=SIGMA_OMEGA,
                   expected_mac=EXPECTED_MAC, rng=rng, extra_stiffness=dk, extra_mass=dm)[0]
    f_true = sim.meta["frequencies_hz_true"]
    keep = [i for i in range(f_true.size) if f_true[i] >= band][:N_MODES]
    return sim.select(keep)


def run_trial(model, dofs, band: float, f0, kind: str | None, rng: np.random.Generator,
              mass_fraction=None, **options) -> dict:
    """One trial: draw, simulate, discover; the outcome as a flat dict."""
    truth = None if kind is None else draw_hidden(kind, model, rng, band, f0, mass_fraction)
    test = make_test(model, dofs, band, rng, None if truth is None else truth["spec"])
    t0, c0 = time.perf_counter(), time.process_time()
    res = discover(model, test, **options)
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {"hidden": truth, "elapsed_s": elapsed, "cpu_s": cpu, "n_found": len(res.found),
           "found": [s.as_dict() for s in res.found], "stop_reason": res.stop_reason,
           "pvalue_step0": res.states[0].test.pvalue,
           "max_err_nominal": res.nominal_gap.max_freq_err_pct,
           "max_err_before": res.gaps[0].max_freq_err_pct,
           "max_err_after": res.gaps[-1].max_freq_err_pct}
    out["ratio"] = out["max_err_before"] / out["max_err_after"]
    if truth is not None:
        hidden_nodes = set(model.geometry.elements[truth["element"]].nodes) if (
            truth["element"] is not None) else {truth["node"]}
        top = {n for n, _ in res.residual_maps[0].top_nodes(6)}
        out["eq7_top6"] = bool(hidden_nodes & top)
    if truth is not None and res.found:
        f = res.found[0]
        c = f.candidate
        if truth["element"] is not None:
            loc_ok = strict = c.element == truth["element"]
        else:
            strict = c.node == truth["node"]
            loc_ok = c.node is not None and bool(np.allclose(
                model.geometry.nodes[c.node], model.geometry.nodes[truth["node"]]))
        out["location_strict_ok"] = bool(c.kind == kind and strict)
        out["kind_ok"] = c.kind == kind
        out["location_ok"] = bool(out["kind_ok"] and loc_ok)
        out["dof_ok"] = bool(out["location_ok"] and (truth["dof"] is None or c.dof == truth["dof"]))
        lo, hi = f.as_dict()["interval_95"]
        out["covered"] = bool(out["dof_ok"] and lo is not None and lo <= truth["value"] <= hi)
        out["estimate"] = f.score.value
    elif truth is not None:
        out.update(kind_ok=False, location_ok=False, location_strict_ok=False, dof_ok=False,
                   covered=False, estimate=None)
    return out


def _rate(flags: Sequence[bool]) -> float:
    return float(np.mean(flags)) if len(flags) else math.nan


def summarize_kind(rows: list[dict]) -> dict:
    """Rates and ratios of one hidden kind."""
    right = [r["location_ok"] for r in rows]
    ratio = np.array([r["ratio"] for r in rows])
    ok5 = ratio >= 5.0
    values = [r["hidden"]["value"] for r in rows]
    summary = {
        "trials": len(rows),
        "right_kind_and_location": int(sum(right)),
        "right_rate": _rate(right),
        "right_strict_rate": _rate([r["location_strict_ok"] for r in rows]),
        "kind_rate": _rate([r["kind_ok"] for r in rows]),
        "direction_rate": _rate([r["dof_ok"] for r in rows]),
        "detected_rate": _rate([r["pvalue_step0"] < 0.01 for r in rows]),
        "ratio_ge5_rate": _rate(ok5.tolist()),
        "success_rate": _rate([a and b for a, b in zip(right, ok5.tolist())]),
        "ratio_median": float(np.median(ratio)),
        "ratio_min": float(np.min(ratio)),
        "max_err_before_median_pct": float(np.median([r["max_err_before"] for r in rows])),
        "max_err_after_median_pct": float(np.median([r["max_err_after"] for r in rows])),
        "coverage95_rate": _rate([r["covered"] for r in rows]),
        "eq7_top6_rate": _rate([r["eq7_top6"] for r in rows]),
        "extra_effects_rate": _rate([r["n_found"] > 1 for r in rows]),
        "size_range": [float(min(values)), float(max(values))],
        "effect_range_pct": [100 * min(r["hidden"]["effect"] for r in rows),
                             100 * max(r["hidden"]["effect"] for r in rows)],
        "elapsed_median_s": float(np.median([r["elapsed_s"] for r in rows])),
        "cpu_median_s": float(np.median([r["cpu_s"] for r in rows])),
    }
    if rows and "fraction_of_local_mass" in rows[0]["hidden"]:
        fr = [r["hidden"]["fraction_of_local_mass"] for r in rows]
        summary["fraction_of_local_mass_range"] = [float(min(fr)), float(max(fr))]
    summary["accepted"] = bool(summary["success_rate"] >= 0.9)
    misses = [{"hidden": r["hidden"]["spec"],
               "found": [f["parameter"] for f in r["found"]], "ratio": r["ratio"],
               "stop": r["stop_reason"]}
              for r in rows if not (r["location_ok"] and r["ratio"] >= 5.0)]
    summary["misses"] = misses
    return summary


def main(trials: int = 50, kinds: Sequence[str] = KINDS, seed: int = 0, plot: bool = False,
         null_trials: int | None = None, mass_fraction: tuple[float, float] | None = None,
         updated: Sequence[str] = UPDATED, progress: bool = False, **options) -> dict:
    """Run the study (module docstring) and return its numbers.

    Parameters
    ----------
    trials : int
        Randomized trials per hidden kind.
    kinds : sequence of str
        Hidden kinds (of :data:`KINDS`).
    seed : int
        Root of the ``SeedSequence`` of every trial.
    plot : bool
        Write ``studies/results/hidden_effect.png``.
    null_trials : int, optional
        Trials with nothing hidden (default ``trials``).
    mass_fraction : (float, float), optional
        Draw the hidden masses as this fraction range of the local mass
        instead of by effect size.
    updated : sequence of str
        The ladder parameters updated (default I1, I2, J; the paper's Table 3
        set without K_ux, K_uz is ``("K_uy", "K_thx", "K_thy", "K_thz", "I1",
        "I2", "J")``); the others are held at nominal, and the truth of all
        of them is nominal.
    progress : bool
        One line per trial on stderr.
    **options
        Passed to :func:`bayesupdate.discovery.discover.discover`.

    Returns
    -------
    dict
        ``kinds`` (per kind: rates, ratios, misses; see :func:`summarize_kind`),
        ``null`` (``nothing_missing_rate``, ``false_alarm_rate`` and the
        step-0 p-values), ``settings`` and ``elapsed_s``.
    """
    t0 = time.perf_counter()
    model, dofs, band = ladder_setup(updated)
    f0 = _band_frequencies(model, None, None, band)
    n_null = trials if null_trials is None else int(null_trials)
    seeds = np.random.SeedSequence(seed).spawn(len(kinds) + 1)
    out: dict = {"kinds": {}, "settings": {
        "trials": trials, "null_trials": n_null, "seed": seed, "updated": list(updated),
        "sigma_omega": SIGMA_OMEGA, "expected_mac": EXPECTED_MAC, "n_modes": N_MODES,
        "band_hz": band, "joint_factor": list(JOINT_FACTOR), "effect_size": list(EFFECT_SIZE),
        "support_max": SUPPORT_MAX, "mass_fraction": mass_fraction, "options": options}}
    for kind, ss in zip(kinds, seeds):
        rows = []
        for k, s in enumerate(ss.spawn(trials)):
            rows.append(run_trial(model, dofs, band, f0, kind, np.random.default_rng(s),
                                  mass_fraction, **options))
            if progress:
                r = rows[-1]
                print(f"ladder {kind} {k}: found={[f['parameter'] for f in r['found']]} "
                      f"ratio={r['ratio']:.1f} {r['cpu_s']:.1f} CPU-s", file=sys.stderr)
        out["kinds"][kind] = summarize_kind(rows)
    null_rows = []
    for k, s in enumerate(seeds[-1].spawn(n_null)):
        null_rows.append(run_trial(model, dofs, band, f0, None, np.random.default_rng(s),
                                   **options))
        if progress:
            r = null_rows[-1]
            print(f"ladder clean {k}: found={[f['parameter'] for f in r['found']]} "
                  f"{r['cpu_s']:.1f} CPU-s", file=sys.stderr)
    nothing = [r["n_found"] == 0 for r in null_rows]
    out["null"] = {"trials": n_null, "nothing_missing": int(sum(nothing)),
                   "nothing_missing_rate": _rate(nothing),
                   "false_alarm_rate": 1.0 - _rate(nothing) if n_null else math.nan,
                   "test_rejections_rate": _rate([r["pvalue_step0"] < 0.01 for r in null_rows]),
                   "pvalues_step0": [r["pvalue_step0"] for r in null_rows],
                   "found": [f["parameter"] for r in null_rows for f in r["found"]],
                   "accepted": bool(_rate(nothing) >= 0.9) if n_null else False}
    out["elapsed_s"] = time.perf_counter() - t0
    if plot:
        _plot(out, Path(__file__).resolve().parent / "results" / "hidden_effect.png")
    return out


def format_table(out: dict) -> str:
    """A plain-text summary."""
    lines = [f"{'hidden kind':<16}{'trials':>7}{'right':>7}{'dir':>6}{'ratio>=5':>9}"
             f"{'both':>6}{'ratio med':>10}{'cov95':>7}{'s/trial':>8}"]
    for kind, s in out["kinds"].items():
        lines.append(f"{kind:<16}{s['trials']:>7}{s['right_rate']:>7.2f}{s['direction_rate']:>6.2f}"
                     f"{s['ratio_ge5_rate']:>9.2f}{s['success_rate']:>6.2f}"
                     f"{s['ratio_median']:>10.1f}{s['coverage95_rate']:>7.2f}"
                     f"{s['elapsed_median_s']:>8.1f}")
    n = out["null"]
    lines.append(f"nothing hidden: {n['nothing_missing']}/{n['trials']} report nothing missing "
                 f"(false alarms {n['false_alarm_rate']:.2f}); {out['elapsed_s']:.0f} s in all")
    return "\n".join(lines)


def _plot(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = list(out["kinds"])
    fig, ax = plt.subplots(figsize=(7, 3.5))
    x = np.arange(len(kinds) + 1)
    right = [out["kinds"][k]["right_rate"] for k in kinds] + [out["null"]["nothing_missing_rate"]]
    both = [out["kinds"][k]["success_rate"] for k in kinds] + [math.nan]
    ax.bar(x - 0.2, right, 0.4, label="right kind and location (nothing: nothing missing)")
    ax.bar(x + 0.2, both, 0.4, label="and max frequency error 5x smaller")
    ax.axhline(0.9, color="k", ls="--", lw=0.8)
    ax.set_xticks(x, kinds + ["nothing hidden"])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("rate")
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    result = main(plot=True)
    print(format_table(result))
    target = Path(__file__).resolve().parent / "results" / "hidden_effect.json"
    target.write_text(json.dumps(result, indent=1))
    print(f"wrote {target}", file=sys.stderr)
