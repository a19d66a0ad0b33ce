"""The ``bayesupdate`` command line.

Every command validates its input first and exits with status 2 and one line
naming the file and the problem when something is wrong; output directories
are written through :func:`bayesupdate.io.outputs.staged_output`, so that they
are complete or untouched.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..fem.dofs import ModelError

__all__ = ["main", "build_parser"]

#: Test modes used by ``export-case`` for each built-in example.
DEFAULT_MODES = {"planar-truss": 5, "ladder-frame": 14, "shear-building": 3}


def _truth_args(values: Sequence[str] | None) -> dict[str, float]:
    from ..io.loaders import parse_truth_args

    return parse_truth_args(values)


def _truth_vector(model, truth: dict[str, float]) -> np.ndarray:
    try:
        return model.vector(truth)
    except ModelError as exc:
        raise InputError(f"--truth names {exc}") from None


def _print(args, text: str) -> None:
    if not getattr(args, "quiet", False):
        print(text)


def check_noise_options(sigma_omega: float | None, expected_mac: float | None) -> None:
    """--sigma-omega (finite, ≥ 0 rad/s) and --expected-mac (in (0, 1]), or one InputError."""
    import math

    if sigma_omega is not None and not (math.isfinite(sigma_omega) and sigma_omega >= 0):
        raise InputError(f"--sigma-omega {sigma_omega:g}: must be a finite, non-negative "
                         "frequency noise in rad/s")
    if expected_mac is not None and not (0 < expected_mac <= 1):
        raise InputError(f"--expected-mac {expected_mac:g}: an expected MAC must lie in (0, 1]")


def say(args, text: str) -> None:
    """A progress line on stderr (silenced by --quiet)."""
    if not getattr(args, "quiet", False):
        print(text, file=sys.stderr, flush=True)


# ------------------------------------------------------------------ commands
def cmd_modes(args) -> int:
    """``bayesupdate modes MODEL [--n N] [--json]``."""
    from ..io.loaders import load_model
    from ..modal.eigen import solve_modes

    model = load_model(args.model)
    sol = solve_modes(model.stiffness(), model.mass(), args.n)
    if args.json:
        print(json.dumps({"n_dof": model.n_dof, "rigid_body_modes": int(sol.n_rigid),
                          "frequencies_hz": [float(f) for f in sol.frequencies_hz]}))
    else:
        print(f"{model.name or args.model}: {model.n_dof} DOFs, {sol.n_rigid} rigid-body modes")
        for k, f in enumerate(sol.frequencies_hz, start=1):
            print(f"  mode {k:3d}  {f:12.4f} Hz")
    return 0


def cmd_export_case(args) -> int:
    """``bayesupdate export-case EXAMPLE OUT [--truth name=value ...]``."""
    from ..fem.examples import measured_dofs
    from ..io.loaders import example_names, load_model
    from ..io.matrixcase import write_matrix_case
    from ..measured.synthetic import simulate

    if args.example not in example_names():
        raise InputError(f"{args.example}: not a built-in example ({', '.join(example_names())})")
    check_noise_options(args.sigma_omega, args.expected_mac)
    if args.modes is not None and args.modes < 1:
        raise InputError(f"--modes {args.modes}: must be at least 1")
    model = load_model(args.example)
    truth = _truth_vector(model, _truth_args(args.truth))
    dofs = model.dofs.indices(measured_dofs(args.example))
    n_modes = args.modes or DEFAULT_MODES.get(args.example, 5)
    rng = np.random.default_rng(args.seed)
    test = simulate(model, dofs, n_modes, truth=truth, sigma_omega=args.sigma_omega,
                    expected_mac=args.expected_mac, replicates=1, rng=rng)[0]
    write_matrix_case(args.out, model, test)
    _print(args, f"wrote matrix case {args.out} ({model.n_dof} DOFs, {len(dofs)} measured, "
                 f"{n_modes} modes, truth {dict(zip(model.names, truth.tolist()))})")
    return 0


def cmd_update(args) -> int:
    """``bayesupdate update CASE --out OUT [options]``: the estimator (staged if the case says)."""
    from ..io.casefile import bulk_parameter_specs, load_case_any, require_test_data
    from ..io.outputs import check_output_dir, staged_output
    from ..workflows.update import check_case, run_update

    if args.beta is not None and not 0 < args.beta <= 1:
        raise InputError(f"--beta {args.beta:g}: beta of Eq. 35 must lie in (0, 1]")
    if args.max_iter is not None and args.max_iter < 1:
        raise InputError(f"--max-iter {args.max_iter}: must be at least 1")
    if args.tol is not None and not args.tol > 0:
        raise InputError(f"--tol {args.tol:g}: must be positive")
    check_output_dir(args.out, args.force)
    spec = load_case_any(args.case).with_solver(
        method=args.method, beta=args.beta, weighting=args.weighting, max_iter=args.max_iter,
        tol=args.tol)
    require_test_data(spec, "update")
    before = check_case(spec, str(args.case))  # Table 4, a test of another model refused

    def progress(number, stage, result):
        _print(args, f"stage {number} ({stage.name}): {result.method}, {result.reason} "
                     f"after {result.iterations} iterations")

    say(args, f"{spec.model.n_dof} DOFs, {spec.test.n_meas} measured, {spec.test.n_modes} "
              f"modes, {len(spec.stages)} stage(s)")
    run = run_update(spec, before=before, compare=not args.no_compare,
                     progress=progress if len(spec.stages) > 1 else None,
                     callback=_iteration_progress(args),
                     on_compare=lambda: say(args, "the paper's estimator beside the default "
                                                  "(--no-compare skips it)"))
    for line in run.notices:
        print(line, file=sys.stderr)
    deck = bulk_parameter_specs(spec)
    with staged_output(args.out, force=args.force) as tmp:
        (tmp / "result.json").write_text(json.dumps(run.result_document(), indent=2))
        if deck is not None:  # the engineer's own deck back, with the updated fields
            from ..io.nastran import write_updated_bdf

            src, specs = deck
            write_updated_bdf(src, tmp / f"{src.stem}_updated{src.suffix}",
                              dict(zip(spec.model.names, run.estimate.tolist())), specs)
        if not args.no_report:
            from ..report.document import write_update_report
            from ..workflows.report_data import report_data_of

            write_update_report(tmp, report_data_of(run), extra_sections=run.sections(),
                                notices=[n.removeprefix("warning: ") for n in run.notices]
                                + _next_step(args, run.fit_lines))
    _print_tables(args, run, None if deck is None else deck[0])
    return 0 if run.converged else 1


def _print_tables(args, run, deck) -> None:
    """Update's terminal output: Tables 4, 5 (per stage) and 6, the summary, the status.

    ``deck`` is the engineer's bulk data file when its updated copy was written.
    """
    from ..modal.tables import format_correlation_table, parameter_table

    results = run.results
    _print(args, format_correlation_table(run.before,
                                          "Initial model-test comparison (Table 4 form)"))
    _print(args, "")
    for st, res in results:
        title = "Parameter update results (Table 5 form)"
        if len(results) > 1:
            title += f", stage {st.name}"
        _print(args, parameter_table(res, title))
        _print(args, "")
    _print(args, format_correlation_table(run.after, "Final model-test comparison (Table 6 form)"))
    _print(args, "")
    _print(args, _summary(args, results, run.document, run.fit_lines))
    reasons = "; ".join(_strip_status(r.reason) for _, r in results)
    wrote = "result.json" + ("" if deck is None else
                             f", {deck.stem}_updated{deck.suffix} (the updated deck)")
    _print(args, f"{'converged' if run.converged else 'NOT converged'}: {reasons}; "
                 f"wrote {args.out}/{wrote}")


def _discover_hint(case: str) -> str:
    """The command that looks for the physics a rejected model lacks."""
    from pathlib import Path

    if Path(case).is_dir():  # a matrix case: its model and test.json
        return f"bayesupdate discover {case} --test {Path(case) / 'test.json'} --out DIR"
    return f"bayesupdate discover {case} --out DIR"


def _summary(args, results, doc: dict, fit_lines: Sequence[str]) -> str:
    """The end of update's terminal output: intervals, χ² and p, bounds, the next step.

    The final stage's estimates with their 95 % intervals, every parameter at a bound
    flagged; the χ² goodness-of-fit line; when the final test rejects the fit
    (:func:`bayesupdate.estimate.judge.fit_test_lines` warns), the command to run next.
    """
    from ..workflows.update import bound_text

    final = results[-1][1]
    low, high = final.interval()
    bound = {b["name"] for b in doc.get("at_bound", [])}
    lines = ["95 % intervals (final stage): " + ", ".join(
        f"{n} {est:.4g} [{lo:.4g}, {hi:.4g}]" + (" AT BOUND" if n in bound else "")
        for n, est, lo, hi in zip(final.names, final.estimate, low, high))]
    lines += [f"at a bound: {bound_text(b)}" for b in doc.get("at_bound", [])]
    if doc.get("close_modes"):
        lines.append("close or repeated modes fitted as one subspace each: " + ", ".join(
            "+".join(c) if len(c) > 1 else f"{c[0]} (with its unmeasured twin)"
            for c in doc["close_modes"]))
    for line in fit_lines:
        lines.append(line.removeprefix("warning: ").split(": the model cannot fit")[0]
                     + (" (rejected)" if line.startswith("warning") else ""))
    lines += _next_step(args, fit_lines)
    return "\n".join(lines)


def _next_step(args, fit_lines: Sequence[str]) -> list[str]:
    """The command to run next when the final χ² test rejects the fit (else nothing)."""
    if not any(line.startswith("warning") for line in fit_lines):
        return []
    return ["next step: the model cannot fit its test data; look for the physics it lacks "
            f"with `{_discover_hint(str(args.case))}`"]


def _strip_status(reason: str) -> str:
    """A stop reason without its leading "converged: " (the summary line says it once)."""
    return reason.split(": ", 1)[1] if reason.startswith("converged: ") else reason


def _iteration_progress(args):
    """The per-iteration progress callback of the stages (None with --quiet)."""
    if getattr(args, "quiet", False):
        return None

    def callback(state) -> None:
        it = getattr(state, "iteration", None)
        J = getattr(state, "objective", None)
        if it is not None and J is not None:
            say(args, f"  iteration {it}: J = {J:.6g}")

    return callback


# -------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    from .. import __version__
    from ..estimate.registry import DEFAULT, help_text, names
    from ..io.loaders import example_names
    from ..kernel.weighting import WEIGHTINGS
    from .options import add_noise_options, add_output_options

    parser = argparse.ArgumentParser(
        prog="bayesupdate",
        description="Finite element model updating from modal test data by Bayesian "
                    "minimization of dynamic residuals (Alvin 1997).")
    parser.add_argument("--version", action="version", version=f"bayesupdate {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    examples = ", ".join(example_names())

    p = sub.add_parser("modes", help="rigid-body count and flexible frequencies of a model",
                       description="Rigid-body count and flexible frequencies of a model. "
                                   f"Built-in examples: {examples}.")
    p.add_argument("model", help=f"built-in example ({examples}), matrix case directory or "
                                 "NASTRAN .bdf file")
    p.add_argument("--n", type=int, default=10, help="number of flexible modes (default 10)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_modes)

    p = sub.add_parser("export-case", help="write a built-in example as a matrix case",
                       description="Write a built-in example as a matrix case with synthetic "
                                   f"test data. Built-in examples: {examples}.")
    p.add_argument("example", help=f"built-in example ({examples})")
    p.add_argument("out", help="output directory of the matrix case (must not exist or be "
                               "empty)")
    p.add_argument("--truth", nargs="+", action="extend", metavar="NAME=VALUE",
                   help="true parameter values of the synthetic test data (recorded in "
                        "test.json; simulate and montecarlo use them)")
    p.add_argument("--modes", type=int, default=None,
                   help="number of test modes (default: the example's)")
    add_noise_options(p, default="none", seed="seed of the noise")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=cmd_export_case)

    p = sub.add_parser("update", help="update a case's parameters from its test data")
    p.add_argument("case", help="matrix case directory or .toml case file")
    add_output_options(p, "result.json and the report")
    p.add_argument("--method", choices=names(), default=None,
                   help=f"estimator (default: the case's, else {DEFAULT}). {help_text()}")
    p.add_argument("--beta", type=float, default=None,
                   help="beta of Eq. 35 for the consistent method, in (0, 1] (default 0.95)")
    p.add_argument("--weighting", choices=WEIGHTINGS, default=None,
                   help="W of Eq. 32 (default: the case's, else flexibility)")
    p.add_argument("--max-iter", type=int, default=None,
                   help="iteration limit per stage (default: the case's, else 200)")
    p.add_argument("--tol", type=float, default=None,
                   help="convergence threshold on the relative parameter step "
                        "(default: the case's, else 1e-8)")
    p.add_argument("--no-report", action="store_true", help="write result.json only")
    p.add_argument("--no-compare", action="store_true",
                   help="skip the second run that puts the paper's residual estimator beside "
                        "the default (or the default beside a residual method)")
    p.add_argument("--quiet", action="store_true",
                   help="no tables and no progress lines on stderr")
    p.set_defaults(func=cmd_update)

    # commands that live beside their subject: simulate / montecarlo, sample, discover, demo
    from . import demo, discover, montecarlo, sample

    for module in (montecarlo, sample, discover, demo):
        module.add_subcommands(sub)
    return parser


def _one_line_warnings(command: str):
    """A ``warnings.showwarning`` that prints one clean line (no source line, no path)."""

    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        print(f"bayesupdate {command}: warning: {text}", file=sys.stderr if file is None
              else file)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bayesupdate`` console script.

    Bad input ends with exit status 2 and one line; warnings are shown as one
    line each; Ctrl-C (SIGINT) ends with status 130 and SIGTERM with 143,
    without a traceback (output directories are staged, so they are complete
    or untouched).
    """
    import signal
    import warnings

    parser = build_parser()
    args = parser.parse_args(argv)
    previous = warnings.showwarning
    warnings.showwarning = _one_line_warnings(args.command)
    term = sigint = None
    if threading_is_main():
        term = signal.signal(signal.SIGTERM, _raise_terminated)
        # Ctrl-C stops the command even when it was started with SIGINT ignored
        sigint = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return int(args.func(args) or 0)
    except (InputError, FileNotFoundError, IsADirectoryError, PermissionError,
            NotADirectoryError, FileExistsError) as exc:
        print(f"bayesupdate {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"bayesupdate {args.command}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"bayesupdate {args.command}: terminated", file=sys.stderr)
        return 143
    finally:
        warnings.showwarning = previous
        if term is not None:
            signal.signal(signal.SIGTERM, term)
            signal.signal(signal.SIGINT, sigint)


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM (a BaseException, like KeyboardInterrupt)."""


def _raise_terminated(signum, frame):
    raise Terminated()


def threading_is_main() -> bool:
    """True in the main thread (where signal handlers can be installed)."""
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
