"""The ``sample`` command: MCMC of a case's posterior beside its Laplace approximation.

::

    bayesupdate sample CASE [--out OUT] [--walkers W] [--steps S] [--max-steps M] [--seed N]
        [--likelihood modal|residual|residual-marginal] [--q map|eq34] [--logdet-q]
        [--weighting W] [--moves laplace|stretch] [--max-rhat 1.01] [--min-ess 1000]
        [--resume] [--workers N] [--quiet]

Without ``--steps`` the run goes on until it is converged (at least 50 τ long,
every split R̂ ≤ ``--max-rhat``, every bulk ESS ≥ ``--min-ess``), up to
``--max-steps`` (default 100,000).  Test data without a noise model get the
Appendix's (the rule of every command, :mod:`bayesupdate.measured.noise_rule`); a
case that asks for perfect data (``sigma_omega = 0``, no E[MAC] < 1) is refused:
with perfect data the density is improper.

CASE is a matrix case directory or a ``.toml`` case file
(:func:`bayesupdate.io.casefile.load_case_any`).  The command

1. runs the update (:func:`bayesupdate.estimate.update.update`) with the case's
   ``[solver]`` options; a staged case (``[[stage]]``) runs its stages and the
   posterior sampled is that of the LAST stage on the full model: its free
   parameters and test modes, the other parameters held at the staged
   estimates (for the LADDER case: stage 3, the six parameters on modes 1–12,
   K_uy held); a note says so;
2. takes the Laplace approximation N(p̂, Q̂_p) with the Eq. 36 covariance, or,
   where Eq. 36 is not positive definite (NaN), the Gauss–Newton covariance,
   with a printed note;
3. samples the chosen log posterior (:class:`bayesupdate.sampling.likelihood.LogPosterior`,
   same W as the update) with emcee from walkers drawn around the Laplace
   approximation (:func:`bayesupdate.sampling.sample.sample`: in log p, Laplace-informed
   Gaussian and differential-evolution moves; for a density other than the
   residual one with Q_i held, from the mode and Hessian of that density),
   with a tqdm progress bar unless ``--quiet``;
4. writes ``OUT/posterior.nc`` (arviz NetCDF, the Laplace approximation in its
   ``laplace`` group), ``OUT/comparison.json`` and ``OUT/figures/pairs.png``, and prints
   the Laplace-versus-MCMC table (:mod:`bayesupdate.sampling.compare`).

Likelihood options
    Without ``--likelihood`` the density is ``modal`` when the case gives σ_ω
    (the posterior of what the data say; the default constrained estimate is
    its mode, docs/DESIGN.md §4c), else ``residual`` with a printed note; ``--q`` or
    ``--logdet-q`` alone also choose ``residual``.
    ``--likelihood residual`` with ``--q map`` (default): the Q_i of
    Eq. 34 held at the estimate p̂, the exact density whose Laplace
    approximation is Eq. 36.  ``--q eq34`` recomputes Q_i(p) at every p, and
    ``--logdet-q`` (only with ``eq34``) adds −½ Σ log det Q_i(p), the
    normalization of N(0, Q_i(p)); it runs over all n residual components while
    only N_m carry data, which shifted the truss posterior by about 0.3 σ from
    p̂ (see :mod:`bayesupdate.sampling.likelihood`), hence not the default.
    ``residual-marginal`` integrates φ_o out; ``modal`` is the eigen-solution
    likelihood of Eqs. A1/A2 (it needs σ_ω in the test data; ``--q`` and
    ``--logdet-q`` do not apply).

The output directory
    ``OUT/chain.h5`` is the emcee HDF5 backend, written step by step: it is a
    checkpoint, the one file of OUT written while the command runs.  Beside
    it, ``OUT/run.json`` (written once, atomically, before the first step)
    records the run's settings and the point where Q_i is held.  The products
    ``posterior.nc``, ``comparison.json`` and ``figures/pairs.png`` are written together
    at the end through :func:`bayesupdate.io.outputs.staged_output`, so they are
    either all from the same finished run or untouched.  A new run refuses an
    OUT whose ``chain.h5`` already holds steps (or is no readable chain file).
    A run that fails (bad input, a disk that fills up or turns read-only)
    leaves OUT as it was: the chain and ``run.json`` are guarded by
    :func:`bayesupdate.io.checkpoint.guarded_checkpoint` (a ``--resume``
    continues the chain beside a copy of it, a ``--force`` sets the old one
    aside), and the one line says what OUT holds (for a resume: the chain back
    at its steps from before the run).  An interrupted run (Ctrl-C, SIGTERM)
    keeps the steps written so far.
``comparison.json``
    :meth:`bayesupdate.sampling.compare.Comparison.as_dict` (``parameters``: per
    parameter ``name``, ``laplace_mean``, ``laplace_std``, ``mcmc_mean``,
    ``mcmc_std``, ``mcmc_q025``, ``mcmc_q975``, ``rhat``, ``ess`` and the other
    fields of :class:`~bayesupdate.sampling.compare.ParameterComparison`; ``tau``,
    ``converged``, ``kl``, ``kl_reverse``, ``w2``, ``n_samples``), plus the run's
    settings (``likelihood``, ``q``, ``logdet_q``, ``walkers``, ``seed``,
    ``weighting``), ``laplace_covariance`` (``"eq36"`` or ``"gauss-newton"``),
    ``notes``, ``n_steps``, ``requested_steps``, ``burn_in``, ``resumed_from``,
    ``reason``, ``acceptance_fraction_mean``, ``wall_time_s``, ``cpu_time_s`` and
    ``ess_per_cpu_second`` (of this call only: a resumed run counts its own
    time), ``needed_steps``, ``criteria`` (50 τ, R̂, ESS targets), ``sampler``
    (moves, sampled coordinates, how the start was obtained), ``held`` (the
    parameters a staged case holds at its staged values), the update's
    outcome (``update``), the density's description (``logpost``), the case's
    ``truth`` when it records one, and ``failed_evaluations_in_process``
    (evaluations that returned −inf on a kernel failure, counted in this
    process only: with ``--workers`` the workers' counts are not seen).
Resuming
    ``--resume`` continues ``OUT/chain.h5`` to the requested TOTAL ``--steps``
    (a chain that already has that many is only re-analysed).  The case, the
    likelihood options, ``--walkers`` and ``--seed`` must be those of
    ``run.json``; the density is rebuilt with the recorded Q_i point, and the
    update must give back the recorded estimate (else the case has changed and
    the chain samples another density).  The continuation is the chain an
    uninterrupted run would have produced.  Ctrl-C during sampling keeps the
    steps written so far and says how to resume (exit status 130).
Modules
    The sampler's settings are :data:`COMMAND_OPTIONS` (a
    :class:`~bayesupdate.sampling.options.SampleOptions`; the parser's defaults and
    help text are read from its fields); the chain and manifest in OUT and the
    resume checks are :mod:`bayesupdate.cli.sample_chain`; the products are
    written by :mod:`bayesupdate.cli.sample_products`.
Exit status
    0 when the chain is converged (at least 50 τ long, see
    :mod:`bayesupdate.sampling.sample`), 1 when the outputs are written but it is not
    (run longer with ``--resume``), 2 for bad input (one line,
    :class:`bayesupdate.errors.InputError`).
"""

from __future__ import annotations

import sys
from dataclasses import fields
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.checkpoint import guarded_checkpoint, recover_checkpoint
from ..sampling.laplace import laplace_approximation
from ..sampling.moves import laplace_at_mode
from ..sampling.options import SampleOptions
from .options import add_output_options
from .sample_chain import (
    CHAIN,
    MANIFEST,
    chain_steps,
    check_resume,
    density_digest,
    holds_steps,
    read_manifest,
    recorded_q_at,
    write_json_atomic,
)
from .sample_products import PRODUCTS, SampledRun, write_products

__all__ = ["add_subcommands", "cmd_sample", "laplace_approximation", "CHAIN", "COMMAND_OPTIONS",
           "MANIFEST", "PRODUCTS"]

#: The command's sampler settings: :class:`~bayesupdate.sampling.options.SampleOptions`'
#: defaults, except that a converged chain also has every split R-hat <= 1.01 and
#: every bulk ESS >= 1000 (``--max-rhat``, ``--min-ess``).  The parser's defaults.
COMMAND_OPTIONS = SampleOptions(max_rhat=1.01, min_ess=1000.0)


def _note(args, text: str) -> None:
    """A note on how the result was obtained (standard error, also under --quiet)."""
    print(f"bayesupdate sample: note: {text}", file=sys.stderr)


def _say(args, text: str) -> None:
    if not args.quiet:
        print(text)


# ---------------------------------------------------------------- checks
def _check_options(args) -> tuple[str | None, dict]:
    """(kind, the density's options) from the command line, or an InputError.

    A kind None is chosen from the case later (:func:`_default_density`).
    """
    if args.steps is not None and args.steps < 1:
        raise InputError(f"--steps {args.steps}: must be at least 1")
    if args.max_steps is not None and args.max_steps < max(args.steps or 1, 1):
        raise InputError(f"--max-steps {args.max_steps}: must be at least --steps")
    if args.walkers is not None and args.walkers < 1:
        raise InputError(f"--walkers {args.walkers}: must be at least 1")
    if not args.max_rhat > 1.0:
        raise InputError(f"--max-rhat {args.max_rhat}: must be above 1")
    if not args.min_ess >= 0.0:
        raise InputError(f"--min-ess {args.min_ess}: must be non-negative")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: must be at least 1")
    if args.likelihood is not None:
        return _density_options(args, args.likelihood)
    return None, {}


def _density_options(args, kind: str) -> tuple[str, dict]:
    """(kind, its options from ``--q``/``--logdet-q``), or an InputError."""
    from ..sampling.densities import density_class

    try:
        options = density_class(kind).sample_options(args.q, bool(args.logdet_q))
    except ValueError as err:
        raise InputError(str(err)) from None
    return kind, options


def _default_density(args, test) -> tuple[str, str | None]:
    """The density sampled without ``--likelihood``, and a note when it is not ``modal``.

    The modal density (Eqs. A1/A2 on the eigen-solutions) is the posterior of
    what the data say, and the one the default (constrained) estimate is the
    mode of (docs/DESIGN.md §4c); it needs σ_ω.  Without σ_ω, or when ``--q`` or
    ``--logdet-q`` asks for a residual density, the paper's residual density
    with Q_i held at the estimate is sampled.
    """
    if args.q is not None or args.logdet_q:
        return "residual", None
    if (test.sigma_omega or 0.0) > 0.0:
        return "modal", None
    return "residual", ("the case gives no sigma_omega (Eq. A1), which the modal likelihood "
                        "needs: sampling the paper's residual density (Q_i held at the "
                        "estimate), whose intervals are biased with few sensors")


def final_stage(spec):
    """The model and test of the density sampled: the case's last stage, full model.

    Returns ``(model, test, note, held, run_update)``: the stage's free
    parameters (the others, ``held``, at the staged estimates), its test modes,
    a note for the user (empty for a single all-parameter stage) and a function of the
    :class:`ResidualProblem` that gives the update whose Laplace approximation
    starts the walkers (the last stage's own result when it is unreduced).
    """
    from ..estimate.update import update
    from ..workflows.staged import run_stages, staged_estimate

    last = spec.stages[-1]
    numbers = tuple(spec.mode_numbers)
    if len(spec.stages) == 1 and last.reduction == "none" \
            and set(last.parameters) == set(spec.model.names) and tuple(last.modes) == numbers:
        return spec.model, spec.test, "", {}, lambda problem: update(
            spec.model, spec.test, problem=problem, **last.solver.as_kwargs())
    results = run_stages(spec)
    current = dict(zip(spec.model.names, staged_estimate(spec, results).tolist()))
    held = {n: current[n] for n in spec.model.names if n not in last.parameters}
    model = spec.model.fixed(held) if held else spec.model
    test = spec.test.select([numbers.index(m) for m in last.modes])
    start = np.array([current[n] for n in model.names])
    note = (f"sampling the posterior of the case's last stage ({last.name}: "
            f"{', '.join(last.parameters)}; modes {last.modes[0]}-{last.modes[-1]}; full "
            f"model) after its {len(spec.stages)} stages"
            + (f"; held at the staged values: {', '.join(held)}" if held else ""))

    def run_update(problem):
        if last.reduction == "none":
            return results[-1][1]
        return update(model, test, start=start, problem=problem, **last.solver.as_kwargs())

    return model, test, note, held, run_update


def _start_method(spec, kind: str) -> str:
    """The estimator whose Laplace approximation starts the walkers.

    The modal density's maximum is the default (constrained) estimate when
    both noise models are given (docs/DESIGN.md §4c: the same objective); a residual
    density's is the paper's estimate (the case's residual method, else
    Gauss–Newton), whose Laplace approximation is Eq. 36.
    """
    from ..estimate.update import RESIDUAL_METHODS
    from ..sampling.densities import density_class

    start = density_class(kind).start_method(spec.test)
    if start is not None:
        return start
    method = spec.stages[-1].solver.method
    return method if method in RESIDUAL_METHODS else "gauss-newton"


def _case_and_density(args) -> tuple[object, str, dict]:
    """The case (with ``--weighting``), the density sampled and its options, or an InputError."""
    from ..io.casefile import load_case_any, require_test_data

    kind, options = _check_options(args)
    spec = load_case_any(args.case)
    require_test_data(spec, "sample")
    if args.weighting is not None:
        spec = spec.with_solver(weighting=args.weighting)
    if not (spec.test.sigma_omega or 0.0) > 0.0 and not (
            spec.test.expected_mac is not None and spec.test.expected_mac < 1.0):
        raise InputError(f"{args.case}: sampling needs a noise model, and the case gives "
                         "neither sigma_omega (Eq. A1) nor expected_mac < 1 (Eq. A2) "
                         "(sigma_omega = 0 in the case file asks for perfect data): with "
                         "perfect data the density is improper")
    if kind is None:
        kind, why = _default_density(args, spec.test)
        args.likelihood = kind
        if why:
            _note(args, why)
        kind, options = _density_options(args, kind)
    return spec, kind, options


def _check_walkers(args, n_p: int) -> None:
    """Set ``args.walkers`` without ``--walkers`` (max(2 n_p, 12)); refuse fewer than 2 n_p."""
    if args.walkers is None:
        args.walkers = COMMAND_OPTIONS.n_walkers(n_p)
    if args.walkers < 2 * n_p:
        raise InputError(f"--walkers {args.walkers}: emcee needs at least 2 n_p = {2 * n_p} "
                         f"walkers for the case's {n_p} parameters")


def _chain_state(args, out: Path) -> tuple[int, dict | None]:
    """Steps in ``OUT/chain.h5`` and, for ``--resume``, the manifest of the run continued.

    A new run refuses a chain that holds steps and, without ``--force``, a non-empty OUT.
    """
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory")
    if args.resume and args.force:
        raise InputError("--resume continues the chain in --out, --force replaces it: "
                         "give one of them")
    chain_path = out / CHAIN
    # a run killed outright (SIGKILL) may have left the chain's state from before it
    recover_checkpoint(out, (CHAIN, MANIFEST), lambda: holds_steps(chain_path))
    if args.resume:
        done = chain_steps(chain_path) if chain_path.exists() else 0
        if done == 0:
            raise InputError(f"--resume: {chain_path} holds no steps to continue")
        return done, read_manifest(out)
    done = 0 if args.force or not chain_path.exists() else chain_steps(chain_path)
    if done > 0:
        raise InputError(f"{chain_path} already holds {done} steps; pass --resume to "
                         "continue it (--steps is the total), --force to replace it, or "
                         "choose another --out")
    from ..io.outputs import check_output_dir

    # the rule of every command: a non-empty --out is refused unless --force (which
    # sets the old chain and its manifest aside until the new run has finished)
    check_output_dir(out, args.force)
    return done, None


def _update(args, spec, problem, run_update, stage_note: str):
    """The update whose Laplace approximation starts the walkers (notes on how it went)."""
    from ..measured.noise_rule import state_noise

    state_noise(spec.test, spec.test_source)  # the one noise rule, said once
    if stage_note:
        _note(args, stage_note)
    try:
        res = run_update(problem)
    except ValueError as err:
        raise InputError(f"{args.case}: the update failed: {err}") from None
    if not res.converged:
        _note(args, f"the update did not converge ({res.reason}); the Laplace approximation "
                    "is taken at its last iterate")
    return res


def _log_posterior(args, problem, kind: str, options: dict, q_at):
    """The density sampled (:class:`~bayesupdate.sampling.likelihood.LogPosterior`)."""
    from ..sampling.likelihood import LogPosterior

    try:
        if options.get("q") == "map":
            options["q_at"] = q_at
        return LogPosterior(problem, kind, **options)
    except ValueError as err:
        raise InputError(f"{args.case}: {err}") from None


def _compared_laplace(args, kind: str, logpost, res, mean, cov, form: str):
    """``(mean, cov, form, estimator_laplace)``: the Laplace approximation compared.

    The estimator's where it is that of the density sampled, else the density's own
    mode and Hessian, with the estimator's beside it (``estimator_laplace``).
    """
    if logpost.density.laplace_exact:
        return mean, cov, form, None
    # like with like (docs/DESIGN.md §4e): the Laplace reported is of the density sampled,
    # its mode and Hessian found from the estimator's; the estimator's stands beside it
    estimator_laplace = {"estimator": res.method, "form": form,
                         "mean": [float(v) for v in mean],
                         "std": [float(v) for v in np.sqrt(np.diag(cov))]}
    mean, cov, info = laplace_at_mode(logpost, mean, cov)
    _note(args, f"the Laplace approximation compared is the {kind} density's own mode and "
                f"Hessian ({info['hessian']}; the mode is {info['shift']:.2f} of the "
                f"{res.method} estimate's sd from it), not the {res.method} estimate's")
    return mean, cov, "sampled-density", estimator_laplace


# --------------------------------------------------------------- command
def cmd_sample(args) -> int:
    """``sample CASE --out OUT --walkers W --steps S --seed N ...`` (module docstring)."""
    from ..kernel.residual import ResidualProblem

    spec, kind, options = _case_and_density(args)
    q, logdet_q = options.get("q"), bool(options.get("logdet_q", False))
    spec = spec.with_solver(method=_start_method(spec, kind))
    model, test, stage_note, held, run_update = final_stage(spec)
    _check_walkers(args, model.n_params)
    out = Path(args.out)
    done, manifest = _chain_state(args, out)
    solver = spec.stages[-1].solver
    problem = ResidualProblem(model, test, weighting=solver.weighting)
    res = _update(args, spec, problem, run_update, stage_note)
    mean, cov, form, why = laplace_approximation(res)
    if why:
        _note(args, why)
    settings = {
        "likelihood": kind, "q": q, "logdet_q": logdet_q, "walkers": int(args.walkers),
        "seed": int(args.seed), "parameter_names": list(model.names),
        "weighting": solver.weighting, "moves": args.moves,
        "density_digest": density_digest(model, test),
    }
    q_at = mean
    if manifest is not None:
        check_resume(manifest, settings, out)
        if q == "map":
            q_at = recorded_q_at(manifest, mean, cov, out)
    logpost = _log_posterior(args, problem, kind, options, q_at)
    mean, cov, form, settings["estimator_laplace"] = _compared_laplace(
        args, kind, logpost, res, mean, cov, form)
    run = SampledRun(spec=spec, update=res, logpost=logpost, mean=mean, cov=cov, form=form,
                     why=why, settings=settings, held=held, basins=_basins(res, model.names))
    return _sample_and_write(args, run, done, manifest, q_at)


def _sample_and_write(args, run: SampledRun, done: int, manifest: dict | None, q_at) -> int:
    """Record the run (a new one), sample into OUT's chain, write the products.

    The chain is written in OUT step by step; a run that fails (a disk that fills up or
    turns read-only) puts the chain and manifest back as they were before it.
    """
    out = Path(args.out)
    chain_path = out / CHAIN
    outcome = ("nothing was changed there" if manifest is None else
               f"{CHAIN} is back at its {done} steps from before this run: continue with "
               "--resume when there is room")
    with guarded_checkpoint(out, (CHAIN, MANIFEST), in_place=manifest is not None,
                            kept=lambda: holds_steps(chain_path), outcome=outcome):
        out.mkdir(parents=True, exist_ok=True)
        if manifest is None:
            write_json_atomic(out / MANIFEST, {
                **run.settings, "case": str(Path(args.case).resolve()),
                "q_at": None if run.settings["q"] != "map" else [float(v) for v in q_at],
                "laplace_mean": [float(v) for v in run.mean], "laplace_covariance": run.form,
                "note": "settings of the run whose chain is chain.h5 (bayesupdate sample)",
            })
        elif args.steps is None or args.steps > done:
            _say(args, f"resuming {chain_path} at step {done} of "
                       f"{args.steps or 'until converged'}")
        else:
            _say(args, f"{chain_path} already holds {done} steps (>= --steps {args.steps}): "
                       "analysing it without sampling")
        result = _run_sampler(args, run, chain_path, manifest is not None)
        return write_products(args, run, result)


def _basins(res, names) -> list | None:
    """The update's basins as ``(mean, cov, weight)`` in p, when it found two or more."""
    rows = getattr(res, "basins", None) or []
    if len(rows) < 2:
        return None
    return [(np.array([b["parameters"][n] for n in names]), np.array(b["covariance"]),
             float(b["weight"])) for b in rows]


def _run_sampler(args, run: SampledRun, chain_path: Path, resume: bool):
    """Sample into ``chain_path`` (new, or continued with --resume); Ctrl-C says what is left.

    A failure passes on: :func:`guarded_checkpoint` (in :func:`cmd_sample`) puts the
    chain and its manifest back as they were before the run.
    """
    from ..sampling.sample import sample

    options = COMMAND_OPTIONS.with_changes({
        "walkers": args.walkers, "steps": args.steps, "max_steps": args.max_steps,
        "seed": args.seed, "moves": args.moves, "max_rhat": args.max_rhat,
        "min_ess": args.min_ess or None, "backend_path": chain_path, "resume": resume,
        "pool": args.workers if args.workers and args.workers > 1 else None,
        "progress": not args.quiet,
        # the update's Laplace approximation is of the residual density with Q_i held at
        # the estimate; any other density's own mode and Hessian were found before
        "refine_start": False})
    try:
        return sample(run.logpost, options, start_mean=run.mean, start_cov=run.cov,
                      basins=run.basins)
    except KeyboardInterrupt:
        if holds_steps(chain_path):
            n = chain_steps(chain_path)
            print(f"bayesupdate sample: interrupted; {chain_path} holds {n} steps: continue "
                  "with the same command and --resume", file=sys.stderr)
        else:
            print("bayesupdate sample: interrupted before the first step; nothing written",
                  file=sys.stderr)
        raise SystemExit(130) from None
    except ValueError as err:
        raise InputError(f"sampling cannot start: {err}") from None


# ----------------------------------------------------------------- parser
def _sampler_option(p, name: str, **kwargs) -> None:
    """``--name`` for the :class:`SampleOptions` field ``name``.

    Its default is :data:`COMMAND_OPTIONS`'s, its help the field's ``metadata["help"]``
    with ``{default}`` filled in.
    """
    help_text = next(f for f in fields(SampleOptions) if f.name == name).metadata["help"]
    default = getattr(COMMAND_OPTIONS, name)
    shown = f"{default:g}" if isinstance(default, float) else default
    p.add_argument(f"--{name.replace('_', '-')}", default=default,
                   help=help_text.format(default=shown), **kwargs)


def add_subcommands(sub) -> None:
    """Add the ``sample`` subcommand to an argparse subparsers action."""
    from ..kernel.weighting import WEIGHTINGS
    from ..sampling.likelihood import density_names
    from ..sampling.options import MOVES

    p = sub.add_parser("sample", help="MCMC of a case's posterior against its Laplace "
                                      "approximation (Eq. 36)")
    p.add_argument("case", help="matrix case directory or .toml case file")
    add_output_options(p, "chain.h5, posterior.nc, comparison.json, figures/pairs.png",
                       default="bayesupdate-sample", replaces="the files (and the chain)",
                       unless="--force or --resume")
    for name in ("walkers", "steps", "max_steps", "seed"):
        _sampler_option(p, name, type=int)
    _sampler_option(p, "moves", choices=MOVES)
    for name in ("max_rhat", "min_ess"):
        _sampler_option(p, name, type=float)
    p.add_argument("--weighting", choices=WEIGHTINGS, default=None,
                   help="W of Eq. 32 for the update and the density (default: the case's)")
    p.add_argument("--likelihood", choices=density_names(), default=None,
                   help="log posterior sampled (default: modal when the case gives "
                        "sigma_omega, else residual)")
    p.add_argument("--q", choices=("map", "eq34"), default=None,
                   help="residual variances Q_i held at the estimate (map, default) or "
                        "recomputed at every p (eq34)")
    p.add_argument("--logdet-q", action="store_true",
                   help="add -1/2 sum log det Q_i(p) (with --q eq34)")
    p.add_argument("--resume", action="store_true",
                   help="continue OUT/chain.h5 to --steps in total")
    p.add_argument("--workers", type=int, default=None,
                   help="processes evaluating the walkers (default: this one)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    p.set_defaults(func=cmd_sample)
