"""The LADDER demo (Alvin 1997, Sec. V.B, Tables 3–6) on shipped synthetic data.

``bayesupdate demo`` (:func:`run_demo`) runs the case file
``bayesupdate/data/ladder.toml`` — the shipped ``ladder.bdf`` with the seven
updated parameters of Table 5, the synthetic test ``ladder_test.uff`` and the
three stages of the paper — and writes ``result.json``, ``report.md``,
``report.html`` and the updated bulk data ``ladder_updated.bdf``.

The data
--------
:func:`make_ladder_demo_data` makes the shipped files (seeded, so
deterministic): the first 14 flexible modes of the ladder at the Table 5
ratios (:data:`LADDER_TRUTH`; K_ux = K_uz = 1) at the 96 sensor DOFs (16
locations × 6), with the Appendix noise: σ_ω² = 0.1140 (rad/s)² (Eq. A1) and
E[MAC] = 0.999 (Eq. A2).

Sensor units.  A sensor location gives 3 translations (mm) and 3 rotations
(rad); Eq. A2 with an isotropic σ_φ² over such a mixed vector makes every
rotation pure noise (at a unit-norm shape the rotations are about 0.003 rad,
σ_φ is 0.0032) and, through the rotational columns of Z, inflates Q_i.  The
paper's "rotations" came from translational accelerometers a lever arm
apart, so the noise is isotropic in sensor units ``(u, ℓ θ)``.  The demo data
are drawn that way with ℓ = :data:`ROTATION_LENGTH` (50 mm: accelerometers
about 70 mm apart, σ_θ = √2 σ_u / 70 mm), and :func:`sensor_units` gives the
update the same coordinates (every rotational DOF of the model times ℓ), in
which Eq. A2 holds as written.  Frequencies and parameters do not depend on
ℓ; MACs are reported in sensor units.  Measured on seed 0: in sensor units
stage 1 gives K_θx 0.22 (COV 1.2 %) and the end max error is 0.23 %, J
1.047; the same data updated in model units (the case file without its
``rotation_length``) give K_θx 0.31 (COV 23 %) after stage 1 and end at
0.56 %, J 1.10 (COV 1.4 %); with data whose noise is isotropic in model
units, stage 1 drives K_θx to 0.01 and the end is 0.96 %.  The shipped
case file says ``rotation_length = 50.0``, so ``bayesupdate update
ladder.toml`` and the demo run the same update.

The stages (the case file's comments say the same)
--------------------------------------------------
1. K_θx, K_θy, K_θz on modes 1–8, Guyan-reduced to the sensor DOFs plus the
   48 DOFs of the 8 joint grids;
2. the same with I1, I2, J on modes 1–9, same reduction;
3. the same six on modes 1–12 on the full model (projection, Eq. 12).

K_uy is a parameter of the case (prior COV 100 %) that no stage frees.  The
paper freed it in stage 3; in this synthetic ladder it is as insensitive as
K_ux and K_uz, which the paper held for that reason: the frequency
information sqrt(Σ_i (∂ω_i/∂ln p / σ_ω)²) of modes 1–12 at the initial model
is 2.0 for K_uy (K_ux 1.1, K_uz 8.6, K_θx 363, I1 7230), so the data say
nothing about it and the flat residual lets the projection's noise bias pull
it to the positivity bound (measured with K_uy free in stage 3: K_uy → 1e-4,
and the full model's modes 2, 6 and 13 off by 38–88 %).  Its truth (0.425) is
then not recovered, and the report says so.

Why not exactly the paper's reductions: our Guyan basis is computed at the
stage's start and held (:func:`bayesupdate.kernel.reduced.reduce_for_update`), so
a joint spring between two condensed grids hardly acts in the reduced model.
Reduced to the sensor DOFs only, stage 1 drives K_θx to the positivity bound
(0.0, COV 3.5e6 %; the full stage 3 still ends at the same estimate, only
later); keeping the joint grids makes the springs exact in the reduced model
whatever their value.  Stage 3 reduced to the sensors plus the torsional
DOFs (the paper's choice) with K_uy free gave K_uy 0.15 (COV 650 %) and
0.84 % on this draw, but K_uy 0.0 and modes 2, 6, 13 off by 35–140 % on
another: the condensed K_uy is not held by the data.  The full final stage
has no reduction error (Guyan to the sensors alone is within 0.35 % on modes
1–12, more than the 0.25 % the update reaches).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..measured.units import rotation_scale, to_sensor_units
from .options import add_output_options

if TYPE_CHECKING:
    from ..workflows.update import UpdateRun

__all__ = [
    "DEMO_SEED", "LADDER_TRUTH", "LADDER_SIGMA_OMEGA", "LADDER_EXPECTED_MAC",
    "LADDER_N_MODES", "LADDER_STAGES", "ROTATION_LENGTH", "add_subcommands",
    "data_dir", "ladder_case_path", "ladder_joint_nodes", "make_ladder_demo_data",
    "run_demo", "run_ladder", "sensor_units",
]

#: Seed of the shipped ``ladder_test.uff``.
DEMO_SEED = 0
#: True parameter ratios of the synthetic test (Table 5 "final value"); K_ux = K_uz = 1.
LADDER_TRUTH: dict[str, float] = {"K_uy": 0.425, "K_thx": 0.258, "K_thy": 104.0,
                                  "K_thz": 1.46, "I1": 0.9415, "I2": 0.9178, "J": 1.0091}
#: σ_ω of the Appendix, rad/s (σ_ω² = 0.1140 (rad/s)², Eq. A1).
LADDER_SIGMA_OMEGA = math.sqrt(0.1140)
#: E[MAC] of the Appendix (Eq. A2).
LADDER_EXPECTED_MAC = 0.999
#: Test modes in the file; 1–12 are used, 13 and 14 are withheld (Table 6).
LADDER_N_MODES = 14
#: Lever arm ℓ of the sensor units (mm): rotations are measured as ℓ θ.
ROTATION_LENGTH = 50.0
#: Why intervals on this case miss the truth (shown under the estimator comparison).
LADDER_PRIOR_NOTE = (
    f"On this case a miss is expected: the true K_thy = {LADDER_TRUTH['K_thy']:g} lies "
    f"{LADDER_TRUTH['K_thy'] - 1.0:g} prior standard deviations above the Table 3 prior "
    "(mean 1, COV 100 %), so the posterior holds K_thy far below it and the other parameters "
    "compensate; K_uy is held at 1 (truth "
    f"{LADDER_TRUTH['K_uy']:g}: modes 1-12 hardly see it).  The goodness-of-fit test below says "
    "when the data and the model with its prior disagree.")
#: The stages of Sec. V.B: (name, parameters, last mode, reduction).
LADDER_STAGES = (
    ("joint rotations", ("K_thx", "K_thy", "K_thz"), 8, "guyan"),
    ("joint rotations and sections", ("K_thx", "K_thy", "K_thz", "I1", "I2", "J"), 9, "guyan"),
    ("joint rotations and sections, projected", ("K_thx", "K_thy", "K_thz", "I1", "I2", "J"),
     12, "none"),
)
_NOT_UPDATED = ("K_ux", "K_uz")


def data_dir() -> Path:
    """The package's ``data`` directory."""
    return Path(__file__).parents[1] / "data"


def ladder_case_path() -> Path:
    """Path of the shipped case file ``data/ladder.toml``."""
    return data_dir() / "ladder.toml"


# -------------------------------------------------------------------- data
def _ladder_model():
    from ..io.nastran import LADDER_BDF_PARAMETERS, ladder_bdf_path, read_bdf_model

    return read_bdf_model(ladder_bdf_path(), parameters=LADDER_BDF_PARAMETERS)


def ladder_joint_nodes(model) -> list[int]:
    """Grids of the welded joints (the nodes of every ``spring6`` element), sorted.

    Parameters
    ----------
    model : bayesupdate.fem.model.Model
    """
    return sorted({int(n) for el in model.elements.values() if el.kind == "spring6"
                   for n in el.nodes})


def _case_text(sensor_nodes: list[int], joint_nodes: list[int]) -> str:
    from ..io.nastran import LADDER_BDF_PARAMETERS

    lines = [
        "# The LADDER of Alvin (1997), Sec. V.B, on synthetic data (bayesupdate demo).",
        "# Written by bayesupdate.cli.demo.make_ladder_demo_data; edit that, not this file.",
        "# Truth (Table 5 ratios): " + ", ".join(f"{k} {v:g}" for k, v in LADDER_TRUTH.items())
        + "; K_ux = K_uz = 1.",
        f"# Test noise (Appendix): sigma_omega^2 = 0.1140 (rad/s)^2, E[MAC] = "
        f"{LADDER_EXPECTED_MAC}, drawn isotropic in sensor units (rotations x "
        f"{ROTATION_LENGTH:g} mm);",
        "# rotation_length applies the same units to the update (model and test rotations",
        "# times that length, mm), so `bayesupdate update ladder.toml` is the demo.",
        'description = "Synthetic LADDER (Alvin 1997, Sec. V.B): 96 sensor DOFs, 14 modes, '
        '1-12 updated, 13-14 withheld"',
        'model = "ladder.bdf"',
        'test = "ladder_test.uff"',
        f"modes = {list(range(1, LADDER_N_MODES + 1))}",
        f"sigma_omega = {LADDER_SIGMA_OMEGA:.6g}",
        f"expected_mac = {LADDER_EXPECTED_MAC}",
        f"rotation_length = {ROTATION_LENGTH!r}",
        "",
        "[solver]",
        'method = "gauss-newton"',
        'weighting = "flexibility"',
        "max_iter = 100",
        "tol = 1e-5",
        "",
        "[truth]",
        *[f"{k} = {v!r}" for k, v in LADDER_TRUTH.items()],
        "",
        "# Table 3 parameters; K_ux and K_uz are not updated (held at the BDF values), as in",
        "# the paper.  Prior COV 100 % for the joint springs, 3 % for I1, I2, J (Appendix).",
    ]
    for name, card, pid, field, cov in LADDER_BDF_PARAMETERS:
        if name in _NOT_UPDATED:
            continue
        lines += ["", "[[parameter]]", f'name = "{name}"', f'card = "{card}"', f"id = {pid}",
                  f'field = "{field}"', f"prior_cov = {1.0 if cov == 1.0 else cov}"]
    joints = ",\n".join("    " + ", ".join(f'[{n}, "{lab}"]' for lab in
                                          ("ux", "uy", "uz", "rx", "ry", "rz"))
                        for n in joint_nodes)
    lines += ["", f"# Sensor grids: {sensor_nodes}.",
              "# Stages 1-2 keep the joint grids besides the sensors (projected), so that",
              "# the joint springs act exactly in the reduced model; stage 3 is the full",
              "# model with projection.  No stage frees K_uy: in this synthetic ladder it is",
              "# as insensitive to modes 1-12 as K_ux and K_uz (see bayesupdate.cli.demo)."]
    for name, params, last, reduction in LADDER_STAGES:
        lines += ["", "[[stage]]", f'name = "{name}"',
                  "parameters = [" + ", ".join(f'"{p}"' for p in params) + "]",
                  f"modes = {list(range(1, last + 1))}", f'reduction = "{reduction}"']
        if reduction != "none":
            lines.append(f"extra_dofs = [\n{joints},\n]")
    return "\n".join(lines) + "\n"


def make_ladder_demo_data(out_dir: str | os.PathLike | None = None, *,
                          seed: int = DEMO_SEED) -> dict[str, Path]:
    """Write the demo's synthetic test and case file (deterministic for a seed).

    The truth model is the shipped ``ladder.bdf`` at :data:`LADDER_TRUTH`; its
    first 14 flexible modes at the 96 sensor DOFs get the Appendix noise (Eqs.
    A1, A2 with E[MAC] = 0.999) in sensor units (rotations × ℓ, see the module
    docstring), a random sign and scale per shape, and are written in model
    units (mm, rad) as UFF data sets 55 with the sensor grids as data set 2411.

    Parameters
    ----------
    out_dir : path-like, optional
        Target directory (created); default the package's ``data`` directory,
        whose files are this function's output for :data:`DEMO_SEED`.
    seed : int
        Seed of :func:`numpy.random.default_rng`.

    Returns
    -------
    dict
        ``{"test": ladder_test.uff, "case": ladder.toml, "model": ladder.bdf}``
        (the BDF is copied when ``out_dir`` is not the data directory).
    """
    from ..fem.examples import measured_dofs
    from ..io.nastran import ladder_bdf_path
    from ..io.uff import write_uff_modes
    from ..measured.modes import TestModes
    from ..measured.synthetic import draw_noisy_modes
    from ..modal.eigen import solve_modes

    out = Path(out_dir) if out_dir is not None else data_dir()
    out.mkdir(parents=True, exist_ok=True)
    geometry = _ladder_model()
    pm = geometry.assemble()
    truth = pm.check_p([LADDER_TRUTH.get(n, 1.0) for n in pm.names])
    pairs = measured_dofs("ladder-frame")
    dofs = pm.dofs.indices(pairs)
    sol = solve_modes(pm.stiffness(truth), pm.mass(truth), LADDER_N_MODES)
    scale = rotation_scale(pm.dofs, ROTATION_LENGTH)[dofs][:, None]
    freqs, shapes = draw_noisy_modes(sol.frequencies_hz, sol.shapes[dofs] * scale,
                                     sigma_omega=LADDER_SIGMA_OMEGA,
                                     expected_mac=LADDER_EXPECTED_MAC,
                                     rng=np.random.default_rng(seed))[0]
    test = TestModes(freqs, shapes / scale, dofs)
    sensors = list(dict.fromkeys(n for n, _ in pairs))
    paths = {"test": out / "ladder_test.uff", "case": out / "ladder.toml",
             "model": out / "ladder.bdf"}
    write_uff_modes(paths["test"], test, pm.dofs,
                    node_coords={n: geometry.nodes[n] for n in sensors})
    paths["case"].write_text(_case_text(sensors, ladder_joint_nodes(geometry)),
                             encoding="utf-8")
    if paths["model"].resolve() != ladder_bdf_path().resolve():
        shutil.copyfile(ladder_bdf_path(), paths["model"])
    return paths


# ------------------------------------------------------------------ update
def sensor_units(spec, rotation_length: float = ROTATION_LENGTH):
    """The case in sensor units: :func:`~bayesupdate.measured.units.to_sensor_units`.

    Its model and test data with every rotation θ written as ℓ θ (ℓ =
    ``rotation_length``, in the model's length unit); returns the new
    :class:`CaseSpec`, its description noting the units.
    """
    model, test = to_sensor_units(spec.model, spec.test, rotation_length)
    note = f"rotations in sensor units (x {rotation_length:g})"
    return replace(spec, model=model, test=test,
                   description=f"{spec.description}; {note}" if spec.description else note)


def run_ladder(case: str | os.PathLike | None = None, *,
               rotation_length: float | None = None,
               progress: Callable[[int, object, object], None] | None = None,
               callback: Callable[[object], None] | None = None,
               compare: bool = False,
               on_compare: Callable[[], None] | None = None) -> UpdateRun:
    """Run the LADDER case file as ``bayesupdate update`` does (one staged run, once).

    The run is :func:`bayesupdate.workflows.update.run_update` of the case; the
    demo, the study and the report read it, none runs a stage again.

    Parameters
    ----------
    case : path-like, optional
        Case file (default the shipped ``ladder.toml``, whose ``rotation_length``
        puts the update in sensor units).
    rotation_length : float, optional
        ℓ of :func:`sensor_units` (mm) for a case file that gives none
        (default: the case file's; a case that has one is used as it is).
    progress : callable, optional
        Called as ``progress(number, stage, result)`` after each stage.
    callback : callable, optional
        Called with every iteration's record (progress lines).
    compare : bool
        Also run the paper's estimator beside the default (the demo's comparison).
    on_compare : callable, optional
        Called before that second run.

    Returns
    -------
    UpdateRun
        In sensor units; ``before``, ``after`` over all 14 test modes (Tables 4, 6).
    """
    from ..io.casefile import read_case_file
    from ..workflows.update import run_update

    spec = read_case_file(case or ladder_case_path())
    if spec.rotation_length is None and rotation_length is not None:
        spec = replace(sensor_units(spec, rotation_length), rotation_length=rotation_length)
    return run_update(spec, compare=compare, progress=progress, callback=callback,
                      on_compare=on_compare)


def run_demo(out_dir: str | os.PathLike | None = None, quiet: bool = False,
             force: bool | None = None, mcmc: bool = False,
             mcmc_min_ess: float = 1000.0) -> Path:
    """Run the LADDER demo and write its outputs; print and return the report's path.

    Writes ``result.json`` (as ``bayesupdate update`` does, plus the sensor
    units, the run time and ``one_stage``: the default estimator in one stage on all
    seven parameters with lognormal springs, :mod:`bayesupdate.cli.demo_one_stage`),
    ``report.md``, ``report.html`` (self-contained)
    with ``figures/``, and ``ladder_updated.bdf`` (the BDF with the updated
    fields), through a staged directory (complete or untouched).

    Parameters
    ----------
    out_dir : path-like, optional
        Output directory, default ``./bayesupdate-demo``.
    quiet : bool
        Print only the report's path (no stage messages).
    force : bool, optional
        Replace the files of a non-empty ``out_dir`` (False: refuse it, the
        command line's rule; None: replace silently).
    mcmc : bool
        Also sample the modal posterior of the last stage and add Laplace
        against MCMC to the report and to ``result.json`` (``mcmc``):
        :mod:`bayesupdate.cli.demo_mcmc`, minutes of CPU rather than seconds.
    mcmc_min_ess : float
        The bulk ESS every parameter must reach (with 50 τ and R̂ ≤ 1.01).

    Returns
    -------
    Path
        ``out_dir/report.html``.
    """
    from ..io.casefile import bulk_parameter_specs
    from ..io.nastran import ladder_bdf_path, write_updated_bdf
    from ..io.outputs import check_output_dir, staged_output
    from ..report.document import write_update_report
    from ..workflows.report_data import report_data_of
    from .demo_one_stage import one_stage_document, one_stage_section, run_one_stage

    out = Path(out_dir) if out_dir is not None else Path("bayesupdate-demo")
    check_output_dir(out, force)
    t0 = time.perf_counter()

    def say(text: str) -> None:
        if not quiet:
            print(text, file=sys.stderr, flush=True)

    def progress(number, stage, result):
        say(f"stage {number} ({stage.name}, modes {stage.modes[0]}-{stage.modes[-1]}, "
            f"{stage.reduction}): {result.reason} after {result.iterations} iterations")

    say(f"bayesupdate demo: LADDER (Alvin 1997, Sec. V.B) from {ladder_case_path()}")
    run = run_ladder(progress=progress, compare=True,
                     callback=None if quiet else lambda rec: say(
                         f"  iteration {rec.iteration}: J = {rec.objective:.6g}"),
                     on_compare=lambda: say("the default estimator (constrained) beside the "
                                            "paper's"))
    spec = run.spec
    doc = run.result_document(sensor_units={
        "rotation_length_mm": spec.rotation_length,
        "note": "model and test rotations multiplied by the length; MAC values are in these "
                "units"})
    for line in run.notices:
        say(line)
    sections = run.sections(comparison_note=LADDER_PRIOR_NOTE,
                            conflict_title="Prior-data conflict (the staged run's last stage)")
    say("the default estimator in one stage, all seven parameters, lognormal springs")
    _, one = run_one_stage(spec)
    say(f"one stage: {one.reason} after {one.iterations} iterations")
    doc["one_stage"] = one_stage_document(one, spec.truth)
    values = dict(zip(spec.model.names, run.estimate.tolist()))
    sections.insert(0, one_stage_section(one, values, spec.truth))
    lm = _demo_mcmc(run, doc, say, mcmc_min_ess, quiet) if mcmc else None
    with staged_output(out, force=force) as tmp:
        if lm is not None:
            from .demo_mcmc import mcmc_section

            (tmp / "figures").mkdir(parents=True, exist_ok=True)
            sections.append(mcmc_section(lm, tmp / "figures"))
        write_update_report(tmp, report_data_of(run), extra_sections=sections,
                            notices=[n.removeprefix("warning: ") for n in run.notices])
        write_updated_bdf(ladder_bdf_path(), tmp / "ladder_updated.bdf", values,
                          bulk_parameter_specs(spec)[1])
        doc["seconds"] = {"stages": run.seconds, "total": time.perf_counter() - t0}
        (tmp / "result.json").write_text(json.dumps(doc, indent=2), encoding="utf-8")
    path = out / "report.html"
    say(f"done in {time.perf_counter() - t0:.1f} s; wrote {out}/report.html, report.md, "
        "result.json, ladder_updated.bdf")
    print(path)
    return path


def _demo_mcmc(run: UpdateRun, doc: dict, say: Callable[[str], None], min_ess: float,
               quiet: bool):
    """Sample the modal posterior of the staged run's last stage; ``doc["mcmc"]`` its summary."""
    from .demo_mcmc import run_ladder_mcmc

    say("sampling the modal posterior of the last stage (MCMC, until converged)")
    lm = run_ladder_mcmc(run.spec, run.results, min_ess=min_ess, progress=not quiet)
    say(f"MCMC: {lm.result.reason} ({lm.cpu_time:.0f} CPU-s)")
    doc["mcmc"] = _mcmc_document(lm)
    return lm


def _mcmc_document(lm) -> dict:
    """The ``mcmc`` entry of the demo's result.json (:func:`bayesupdate.compare.compare`)."""
    from ..sampling.compare import compare

    r = lm.result
    doc = compare(r, lm.laplace_mean, lm.laplace_cov).as_dict()
    doc.update({
        "density": "modal (Eqs. A1/A2), last stage", "laplace": "constrained",
        "held": {k: float(v) for k, v in lm.held.items()},
        "paper_eq36": {"mean": lm.paper_mean.tolist(),
                       "std": np.sqrt(np.diag(lm.paper_cov)).tolist()},
        "truth": lm.truth, "reason": r.reason, "n_steps": int(r.n_steps),
        "walkers": int(r.n_walkers), "burn_in": int(r.burn_in), "cpu_time_s": lm.cpu_time,
        "sampler": {k: v for k, v in r.scheme.items() if k != "proposal_cov"},
    })
    return doc


# --------------------------------------------------------------------- CLI
def cmd_demo(args) -> int:
    """``bayesupdate demo [--out DIR] [--quiet] [--mcmc [--mcmc-min-ess N]]``."""
    from ..errors import InputError

    if args.mcmc_min_ess is not None and not args.mcmc:
        raise InputError("--mcmc-min-ess applies only with --mcmc")
    min_ess = 1000.0 if args.mcmc_min_ess is None else args.mcmc_min_ess
    if not min_ess >= 0.0:
        raise InputError(f"--mcmc-min-ess {min_ess}: must be non-negative")
    run_demo(args.out, quiet=args.quiet, force=args.force, mcmc=args.mcmc,
             mcmc_min_ess=min_ess)
    return 0


def add_subcommands(sub) -> None:
    """Add ``demo [--out DIR] [--quiet]`` to the subparsers of ``bayesupdate``."""
    p = sub.add_parser("demo", help="run the LADDER example (Alvin 1997, Sec. V.B) and "
                                    "write an HTML report")
    add_output_options(p, "report.html with figures/, report.md, result.json, ladder_updated.bdf",
                       default="bayesupdate-demo")
    p.add_argument("--quiet", action="store_true",
                   help="print only the report's path (no progress lines on stderr)")
    p.add_argument("--mcmc", action="store_true",
                   help="also sample the modal posterior of the last stage and add Laplace "
                        "against MCMC to the report (minutes of CPU)")
    p.add_argument("--mcmc-min-ess", type=float, default=None,
                   help="with --mcmc: the bulk ESS every parameter must reach (default 1000; "
                        "50 tau and R-hat <= 1.01 always)")
    p.set_defaults(func=cmd_demo)


if __name__ == "__main__":  # pragma: no cover
    run_demo(sys.argv[1] if len(sys.argv) > 1 else None)
