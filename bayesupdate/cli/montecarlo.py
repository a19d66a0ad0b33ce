"""``bayesupdate simulate`` and ``bayesupdate montecarlo``: synthetic replicates and coverage.

The numbers come from :mod:`bayesupdate.experiments.montecarlo`; this module
reads the case, checks the options, and writes the files.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..experiments.montecarlo import (
    MonteCarloOptions,
    format_summary,
    replicate_seeds,
    run_montecarlo,
)
from ..fem.dofs import ModelError
from ..fem.parametric import ParametricModel
from ..measured.noise_rule import state_noise
from ..measured.synthetic import SimulateOptions, simulate
from .fields import add_field_option
from .options import add_noise_options, add_output_options

__all__ = ["add_subcommands", "cmd_montecarlo", "cmd_simulate"]


def _parse_truth(items: Sequence[str] | None) -> dict[str, float]:
    from ..io.loaders import parse_truth_args

    return parse_truth_args(items)


def _truth_from(model: ParametricModel, truth: dict[str, float], where: str,
                complete: bool) -> np.ndarray:
    try:
        p = model.vector(truth)
    except ModelError as exc:
        raise InputError(f"{where} names {exc}") from None
    missing = [n for n in model.names if n not in truth]
    if complete and missing:
        raise InputError(f"{where} gives no value for {missing}")
    try:
        return model.check_p(p)
    except ValueError as exc:
        raise InputError(f"{where}: {exc}") from None


def _noise_args(args, test) -> tuple[float | None, float | None]:
    sigma = args.sigma_omega if args.sigma_omega is not None else test.sigma_omega
    emac = args.expected_mac if args.expected_mac is not None else test.expected_mac
    if sigma is None and emac is None:
        raise InputError("no noise given: pass --sigma-omega and/or --expected-mac (the case's "
                         "test.json has neither)")
    if sigma is not None and not (math.isfinite(sigma) and sigma >= 0):
        raise InputError(f"--sigma-omega {sigma}: must be a finite, non-negative rad/s value")
    if emac is not None and not (0 < emac <= 1):
        raise InputError(f"--expected-mac {emac}: must lie in (0, 1]")
    return sigma, emac


def _hidden_effect(args, model: ParametricModel):
    """Extra stiffness and mass of the truth model only (``simulate --hide``).

    Returns ``(extra_stiffness, extra_mass)``, sparse ``(n_dof, n_dof)`` or None.
    Each ``--hide KIND:LOCATION:VALUE`` (syntax in
    :func:`bayesupdate.discovery.hide.parse_hide`) adds an effect the case's model
    lacks; without any the truth model is the case's model.
    """
    from ..discovery.hide import parse_hide

    extra_k = extra_m = None
    for text in getattr(args, "hide", None) or ():
        dk, dm, description = parse_hide(text, model)
        if not args.quiet:
            print(f"hidden in the truth model: {description}")
        if dk is not None:
            extra_k = dk if extra_k is None else extra_k + dk
        if dm is not None:
            extra_m = dm if extra_m is None else extra_m + dm
    return extra_k, extra_m


def parse_sensors(text: str) -> list[list]:
    """``GRID:COMPONENTS,...`` (NASTRAN component digits 1–6) → ``[[grid, "ux"], ...]``.

    ``"3:123,5:12"`` gives ux, uy, uz at grid 3 and ux, uy at grid 5.

    Raises
    ------
    InputError
        One line naming the item that is not ``GRID:DIGITS``.
    """
    from ..fem.dofs import DOF_LABELS

    out = []
    for item in text.replace(" ", ",").split(","):
        if not item:
            continue
        grid, sep, digits = item.partition(":")
        if (not sep or not grid.strip().isdigit() or not digits
                or any(c not in "123456" for c in digits) or len(set(digits)) != len(digits)):
            raise InputError(f"--sensors {item!r}: expected GRID:COMPONENTS with NASTRAN "
                             "component digits 1-6, e.g. 3:123,5:12")
        out += [[int(grid), DOF_LABELS[int(c) - 1]] for c in digits]
    if not out:
        raise InputError("--sensors: no sensors given (GRID:COMPONENTS,...)")
    return out


def _bare_case(args):
    """The case read as one without test data, at ``--sensors`` with ``--modes``."""
    from pathlib import Path

    from ..io.casefile import read_case_file

    if Path(args.case).suffix.lower() != ".toml":
        raise InputError(f"{args.case}: --sensors needs a .toml case file whose model has "
                         "grids (a NASTRAN deck); a matrix case names its DOFs in test.json")
    if args.modes is not None and args.modes < 1:
        raise InputError("--modes must be at least 1")
    return read_case_file(args.case, sensors=parse_sensors(args.sensors), n_modes=args.modes)


def cmd_simulate(args) -> int:
    """``simulate CASE --replicates K ... --out DIR``: K synthetic test.json files.

    Replicate r is drawn with ``SeedSequence(seed).spawn(K)[r]``, the stream
    ``montecarlo`` uses for its replicate r, around the modes of the case's
    model at its parameters' initial values (or ``--truth``), at the case's
    measured DOFs, with as many modes as the case's test.json.
    """
    from ..io.jsonio import write_test_json
    from ..io.loaders import load_case
    from ..io.outputs import check_output_dir, staged_output

    if args.sensors:
        case = _bare_case(args)
    else:
        if args.modes is not None:
            raise InputError("--modes goes with --sensors (the case's test data fix the modes)")
        case = load_case(args.case)
    model, test = case.model, case.test
    if args.replicates < 1:
        raise InputError("--replicates must be at least 1")
    sigma, emac = _noise_args(args, test)
    # one rule with montecarlo: the truth the case records (export-case --truth), with
    # --truth overriding single values; without either, the initial values
    truth = _truth_from(model, {**(case.truth or {}), **_parse_truth(args.truth)}, "--truth",
                        complete=False)
    check_output_dir(args.out, args.force)
    extra_k, extra_m = _hidden_effect(args, model)
    if args.sigma_omega is None and args.expected_mac is None:
        # the one noise rule, said once (a bare case's "test source" is the case file)
        state_noise(test, case.path if test.meta.get("bare") else case.test_source)
    # one replicate per file, each from its own seed
    options = SimulateOptions(sigma_omega=sigma, expected_mac=emac,
                              second_estimator=args.second_estimator,
                              extra_stiffness=extra_k, extra_mass=extra_m)
    width = max(3, len(str(args.replicates - 1)))
    seeds = replicate_seeds(args.seed, args.replicates)
    with staged_output(args.out, force=args.force) as tmp:
        for r, s in enumerate(seeds):
            try:
                rep = simulate(model, test.dofs, test.n_modes, options, truth=truth,
                               rng=np.random.default_rng(s))[0]
            except ValueError as exc:
                raise InputError(f"replicate {r}: {exc}") from None
            # sensors by grid where the model has grids (a renumbered deck keeps them)
            write_test_json(tmp / f"test_{r:0{width}d}.json", rep,
                            model.dofs if model.geometry is not None else None)
    if not args.quiet:
        print(f"wrote {args.replicates} test files to {args.out} ({test.n_modes} modes, "
              f"{test.n_meas} measured DOFs, truth {dict(zip(model.names, truth.tolist()))})")
        unseen = rep.meta.get("unseen_modes") or []
        if unseen:
            print(f"skipped the model's flexible mode(s) {', '.join(map(str, unseen))}: they do "
                  "not move at the sensors, so a test with them would not identify them")
    return 0


def cmd_montecarlo(args) -> int:
    """``montecarlo CASE --replicates N ... --out OUT``: coverage.json and figures."""
    from ..io.loaders import load_case
    from ..io.outputs import check_output_dir, staged_output
    from ..report.plots_montecarlo import plot_montecarlo

    check_output_dir(args.out, args.force)
    case = load_case(args.case)
    model, test = case.model, case.test
    if case.truth is None:
        raise InputError(f"{args.case}: test.json records no truth; export the case with "
                         "--truth name=value (bayesupdate export-case ... --truth ...)")
    truth = _truth_from(model, case.truth, f"{args.case}: test.json truth", complete=True)
    sigma, emac = _noise_args(args, test)
    if args.workers is not None and args.workers < 1:
        raise InputError("--workers must be at least 1")
    if args.sigma_omega is None and args.expected_mac is None:
        state_noise(test, case.test_source)
    executor = args.scheduler if args.scheduler else (
        "serial" if args.workers == 1 else "process")
    options = MonteCarloOptions(
        replicates=args.replicates, sigma_omega=sigma, expected_mac=emac,
        update_options={"method": args.method, "weighting": args.weighting},
        executor=executor, workers=args.workers, progress=not args.quiet)
    result = run_montecarlo(model, truth, test.dofs, test.n_modes, options, seed=args.seed)
    doc = result.as_dict()
    doc["case"] = str(args.case)
    with staged_output(args.out, force=args.force) as tmp:
        (tmp / "coverage.json").write_text(json.dumps(doc, indent=2))
        plot_montecarlo(result, tmp)
    if not args.quiet:
        print(format_summary(result))
        print(f"wrote {args.out}/coverage.json")
    return 0


def add_subcommands(sub) -> None:
    """Add the ``simulate`` and ``montecarlo`` subcommands to an argparse subparsers action."""
    from ..estimate.update import METHODS, UpdateOptions
    from ..kernel.weighting import WEIGHTINGS

    p = sub.add_parser("simulate", help="synthetic noisy replicates of a case's test data",
                       description="Synthetic noisy replicates of a case's test data, at the "
                                   "truth the case records (export-case --truth), else at its "
                                   "initial values; --truth overrides single values.")
    p.add_argument("case", help="matrix case directory or .toml case file")
    add_field_option(p, "--replicates", SimulateOptions, "replicates", type=int, required=True)
    add_noise_options(p)
    p.add_argument("--truth", nargs="+", action="extend", metavar="NAME=VALUE",
                   help="true parameter values (default: the case's recorded truth, else "
                        "its initial values)")
    p.add_argument("--sensors", default=None, metavar="GRID:COMPONENTS,...",
                   help="simulate at these sensors instead of the case's test data, e.g. "
                        "3:123,5:12 (NASTRAN component digits 1-6: ux uy uz rx ry rz); a "
                        ".toml case whose model is a NASTRAN deck, with --modes")
    p.add_argument("--modes", type=int, default=None, metavar="N",
                   help="with --sensors: the number of modes (default the case's n_modes)")
    add_field_option(p, "--second-estimator", SimulateOptions, "second_estimator",
                     action="store_true")
    p.add_argument("--hide", action="append", default=[], metavar="KIND:LOCATION:VALUE",
                   help="an effect in the truth model that the case's model lacks, e.g. "
                        "joint_spring:1002:rz:0.1 or added_mass:7:0.5 (repeatable)")
    add_output_options(p, "test_000.json ...")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("montecarlo", help="coverage of the Eq. 36 intervals by Monte Carlo")
    p.add_argument("case", help="matrix case directory or .toml case file that records a truth")
    add_field_option(p, "--replicates", MonteCarloOptions, "replicates", type=int,
                     required=True)
    add_noise_options(p)
    add_output_options(p, "coverage.json and the figures")
    add_field_option(p, "--workers", MonteCarloOptions, "workers", type=int)
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address (tcp://host:port) instead of local processes")
    estimator = UpdateOptions()  # the estimator's defaults are update()'s
    p.add_argument("--method", choices=METHODS, default=estimator.method,
                   help=f"estimator (default {estimator.method}; gauss-newton, consistent and "
                        "basic are the paper's, with the calibrated sandwich form)")
    p.add_argument("--weighting", choices=WEIGHTINGS, default=estimator.weighting,
                   help=f"W of Eq. 32 (default {estimator.weighting})")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=cmd_montecarlo)
