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
    its mode, DESIGN §4c), else ``residual`` with a printed note; ``--q`` or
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
Exit status
    0 when the chain is converged (at least 50 τ long, see
    :mod:`bayesupdate.sampling.sample`), 1 when the outputs are written but it is not
    (run longer with ``--resume``), 2 for bad input (one line,
    :class:`bayesupdate.errors.InputError`).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.checkpoint import guarded_checkpoint, recover_checkpoint
from ..sampling.laplace import laplace_approximation
from ..sampling.moves import laplace_at_mode
from .options import add_output_options

__all__ = ["add_subcommands", "cmd_sample", "laplace_approximation", "CHAIN", "MANIFEST",
           "PRODUCTS"]

#: The emcee backend inside OUT (written incrementally).
CHAIN = "chain.h5"
#: The run's settings inside OUT (written before the first step).
MANIFEST = "run.json"
#: The group of the chain in the emcee HDF5 backend (emcee's default name).
_CHAIN_GROUP = "mcmc"
#: The products written together at the end.
PRODUCTS = ("posterior.nc", "comparison.json", "figures")
#: Settings that a resumed run must repeat.
_RESUME_KEYS = ("likelihood", "q", "logdet_q", "walkers", "seed", "parameter_names", "weighting",
                "moves")
#: Largest estimate change, in Laplace standard deviations, accepted on resume.
_RESUME_ESTIMATE_TOL = 1e-3
#: Without --steps: the first run length, then extensions (to 1.1 x the length the
#: criteria ask for, at least 100 steps more) up to this total.  Short: a posterior
#: with tau ~ 5 meets 50 tau and ESS 1000 (12 walkers) near 400 steps.
_AUTO_FIRST_STEPS = 300
_AUTO_MAX_STEPS = 100000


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
    mode of (DESIGN §4c); it needs σ_ω.  Without σ_ω, or when ``--q`` or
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


def _chain_steps(path: Path) -> int:
    """Steps stored in an emcee HDF5 backend (0 for one initialized without a step).

    Raises
    ------
    InputError
        ``path`` is no readable chain: not HDF5 (garbage bytes, an empty file), cut
        short, another HDF5 file, or a chain whose last step cannot be read back.
    """
    import emcee
    import h5py

    from ..errors import one_line

    try:
        with h5py.File(path, "r") as f:
            if _CHAIN_GROUP not in f:
                raise KeyError(f"no emcee chain {_CHAIN_GROUP!r} in it")
        backend = emcee.backends.HDFBackend(os.fspath(path), read_only=True)
        n = int(backend.iteration)
        if n:
            backend.get_last_sample()  # the rows and random state a resume starts from
        return n
    except (OSError, KeyError, ValueError, TypeError, IndexError) as err:
        raise InputError(f"{path} is not a readable chain file ({one_line(err)}); start again "
                         "with --force, or choose another --out") from None


def _holds_steps(path: Path) -> bool:
    """Whether ``path`` is a readable chain with at least one step (worth resuming)."""
    try:
        return path.exists() and _chain_steps(path) > 0
    except InputError:
        return False


def _read_manifest(out: Path) -> dict:
    path = out / MANIFEST
    if not path.is_file():
        raise InputError(f"{path}: missing; {out} holds no run of 'bayesupdate sample' "
                         "to resume")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: unreadable ({err})") from None


def density_digest(model, test) -> str:
    """SHA-256 of what defines the posterior sampled: K, M, the prior and the test data.

    Recorded in the manifest, so that ``--resume`` refuses a case whose model or test
    data have changed (it would append another posterior's steps to the chain).
    """
    import hashlib

    h = hashlib.sha256()
    for mat in (model.stiffness(), model.mass()):
        mat = mat.tocsr()
        for arr in (mat.indptr, mat.indices, mat.data):
            h.update(np.ascontiguousarray(arr).tobytes())
    prior = model.prior
    h.update(repr((prior.names, prior.kinds, prior.initial.tolist(),
                   np.nan_to_num(prior.prior_cov, nan=-1.0).tolist())).encode())
    for arr in (test.frequencies_hz, test.shapes, test.dofs):
        h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
    h.update(repr((test.sigma_omega, test.expected_mac)).encode())
    return h.hexdigest()


def _check_resume(manifest: dict, settings: dict, out: Path) -> None:
    recorded = manifest.get("density_digest")
    if recorded is not None and recorded != settings["density_digest"]:
        raise InputError(f"--resume: the case's model, prior or test data differ from those "
                         f"of the interrupted run ({out / MANIFEST}): the chain would join "
                         "two posteriors; use --force to start again, or another --out")
    for key in _RESUME_KEYS:
        if manifest.get(key, "stretch" if key == "moves" else None) != settings[key]:
            option = {"likelihood": "--likelihood", "q": "--q", "logdet_q": "--logdet-q",
                      "walkers": "--walkers", "seed": "--seed", "moves": "--moves",
                      "weighting": "--weighting"}.get(key, f"the case's {key}")
            raise InputError(f"--resume: {option} = {settings[key]!r} differs from the "
                             f"interrupted run's {manifest.get(key)!r} ({out / MANIFEST})")


def _write_json_atomic(path: Path, doc: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(doc, indent=2), encoding="utf-8")
    os.replace(tmp, path)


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
    both noise models are given (DESIGN §4c: the same objective); a residual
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


# --------------------------------------------------------------- command
def cmd_sample(args) -> int:
    """``sample CASE --out OUT --walkers W --steps S --seed N ...`` (module docstring)."""
    from ..io.casefile import load_case_any, require_test_data
    from ..kernel.residual import ResidualProblem
    from ..sampling.likelihood import LogPosterior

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
    q, logdet_q = options.get("q"), bool(options.get("logdet_q", False))
    spec = spec.with_solver(method=_start_method(spec, kind))
    model, test, stage_note, held, run_update = final_stage(spec)
    n_p = model.n_params
    if args.walkers is None:
        args.walkers = max(2 * n_p, 12)
    if args.walkers < 2 * n_p:
        raise InputError(f"--walkers {args.walkers}: emcee needs at least 2 n_p = {2 * n_p} "
                         f"walkers for the case's {n_p} parameters")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory")
    if args.resume and args.force:
        raise InputError("--resume continues the chain in --out, --force replaces it: "
                         "give one of them")
    chain_path = out / CHAIN
    # a run killed outright (SIGKILL) may have left the chain's state from before it
    recover_checkpoint(out, (CHAIN, MANIFEST), lambda: _holds_steps(chain_path))
    if args.resume:
        done = _chain_steps(chain_path) if chain_path.exists() else 0
        if done == 0:
            raise InputError(f"--resume: {chain_path} holds no steps to continue")
        manifest = _read_manifest(out)
    else:
        done = 0 if args.force or not chain_path.exists() else _chain_steps(chain_path)
        if done > 0:
            raise InputError(f"{chain_path} already holds {done} steps; pass --resume to "
                             "continue it (--steps is the total), --force to replace it, or "
                             "choose another --out")
        from ..io.outputs import check_output_dir

        # the rule of every command: a non-empty --out is refused unless --force (which
        # sets the old chain and its manifest aside until the new run has finished)
        check_output_dir(out, args.force)
        manifest = None

    solver = spec.stages[-1].solver
    from ..measured.noise_rule import state_noise

    state_noise(spec.test, spec.test_source)  # the one noise rule, said once
    if stage_note:
        _note(args, stage_note)
    problem = ResidualProblem(model, test, weighting=solver.weighting)
    try:
        res = run_update(problem)
    except ValueError as err:
        raise InputError(f"{args.case}: the update failed: {err}") from None
    if not res.converged:
        _note(args, f"the update did not converge ({res.reason}); the Laplace approximation "
                    "is taken at its last iterate")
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
        _check_resume(manifest, settings, out)
        if q == "map":
            q_at = np.asarray(manifest.get("q_at"), dtype=float)
            sd = np.sqrt(np.diag(cov))
            if q_at.shape != mean.shape or np.any(np.abs(mean - q_at) > _RESUME_ESTIMATE_TOL
                                                  * sd):
                raise InputError(f"--resume: the case's update no longer gives the estimate "
                                 f"recorded in {out / MANIFEST}; the chain samples another "
                                 "density (has the case changed?)")
    try:
        if q == "map":
            options["q_at"] = q_at
        logpost = LogPosterior(problem, kind, **options)
    except ValueError as err:
        raise InputError(f"{args.case}: {err}") from None

    estimator_laplace = None
    if not logpost.density.laplace_exact:
        # like with like (DESIGN §4e): the Laplace reported is of the density sampled, its
        # mode and Hessian found from the estimator's; the estimator's stands beside it
        estimator_laplace = {"estimator": res.method, "form": form,
                             "mean": [float(v) for v in mean],
                             "std": [float(v) for v in np.sqrt(np.diag(cov))]}
        mean, cov, info = laplace_at_mode(logpost, mean, cov)
        form = "sampled-density"
        _note(args, f"the Laplace approximation compared is the {kind} density's own mode and "
                    f"Hessian ({info['hessian']}; the mode is {info['shift']:.2f} of the "
                    f"{res.method} estimate's sd from it), not the {res.method} estimate's")
    settings["estimator_laplace"] = estimator_laplace
    basins = _basins(res, model.names)
    # the chain is written in OUT step by step; a run that fails (a disk that fills up or
    # turns read-only) puts the chain and manifest back as they were before it
    outcome = ("nothing was changed there" if manifest is None else
               f"{CHAIN} is back at its {done} steps from before this run: continue with "
               "--resume when there is room")
    with guarded_checkpoint(out, (CHAIN, MANIFEST), in_place=manifest is not None,
                            kept=lambda: _holds_steps(chain_path), outcome=outcome):
        out.mkdir(parents=True, exist_ok=True)
        if manifest is None:
            _write_json_atomic(out / MANIFEST, {
                **settings, "case": str(Path(args.case).resolve()),
                "q_at": None if q != "map" else [float(v) for v in q_at],
                "laplace_mean": [float(v) for v in mean], "laplace_covariance": form,
                "note": "settings of the run whose chain is chain.h5 (bayesupdate sample)",
            })
        elif args.steps is None or args.steps > done:
            _say(args, f"resuming {chain_path} at step {done} of "
                       f"{args.steps or 'until converged'}")
        else:
            _say(args, f"{chain_path} already holds {done} steps (>= --steps {args.steps}): "
                       "analysing it without sampling")
        result = _run_sampler(args, logpost, mean, cov, chain_path, manifest is not None,
                              basins)
        return _write_products(args, spec, res, result, logpost, mean, cov, form, why,
                               settings, held, basins)


def _basins(res, names) -> list | None:
    """The update's basins as ``(mean, cov, weight)`` in p, when it found two or more."""
    rows = getattr(res, "basins", None) or []
    if len(rows) < 2:
        return None
    return [(np.array([b["parameters"][n] for n in names]), np.array(b["covariance"]),
             float(b["weight"])) for b in rows]


def basin_masses(samples: np.ndarray, basins: list) -> dict:
    """The MCMC mass of each basin (samples by nearest basin) beside its Laplace weight.

    Returns
    -------
    dict
        ``rows`` (``parameters``, ``laplace_weight``, ``mcmc_mass`` per basin) and
        ``note``: says when the chain saw fewer basins than the search found.
    """
    from ..sampling.moves import basin_of

    means, covs, weights = zip(*basins)
    which = basin_of(samples, means, covs)
    mass = np.bincount(which, minlength=len(basins)) / max(len(which), 1)
    seen = int(np.sum(mass >= 0.01))
    note = "" if seen == len(basins) else (
        f"the chain spent 99 % of its samples in {seen} of the {len(basins)} basins the "
        "search found; the others hold less than 1 % of its mass")
    return {"rows": [{"mean": [float(v) for v in m], "laplace_weight": float(w),
                      "mcmc_mass": float(q)} for m, w, q in zip(means, weights, mass)],
            "note": note}


def _run_sampler(args, logpost, mean, cov, chain_path, resume, basins=None):
    """Sample into ``chain_path`` (new, or continued with --resume); Ctrl-C says what is left.

    A failure passes on: :func:`guarded_checkpoint` (in :func:`cmd_sample`) puts the
    chain and its manifest back as they were before the run.
    """
    from ..sampling.sample import sample

    workers = args.workers if args.workers and args.workers > 1 else None
    if args.steps is None:  # run until the criteria are met, up to --max-steps
        steps, max_steps = _AUTO_FIRST_STEPS, args.max_steps or _AUTO_MAX_STEPS
    else:
        steps, max_steps = args.steps, args.max_steps
    steps = min(steps, max_steps) if max_steps is not None else steps
    # the update's Laplace approximation is of the residual density with Q_i held at the
    # estimate; any other density's own mode and Hessian were found before (cmd_sample)
    refine = False
    try:
        return sample(logpost, start_mean=mean, start_cov=cov, walkers=args.walkers,
                      steps=steps, max_steps=max_steps, seed=args.seed,
                      backend_path=chain_path, resume=resume, pool=workers,
                      progress=not args.quiet, moves=args.moves, refine_start=refine,
                      max_rhat=args.max_rhat, min_ess=args.min_ess or None, basins=basins)
    except KeyboardInterrupt:
        if _holds_steps(chain_path):
            n = _chain_steps(chain_path)
            print(f"bayesupdate sample: interrupted; {chain_path} holds {n} steps: continue "
                  "with the same command and --resume", file=sys.stderr)
        else:
            print("bayesupdate sample: interrupted before the first step; nothing written",
                  file=sys.stderr)
        raise SystemExit(130) from None
    except ValueError as err:
        raise InputError(f"sampling cannot start: {err}") from None


def _densities(kind: str, res, estimator_laplace: dict | None) -> dict:
    """What each side of the comparison is a posterior of (DESIGN §4e, like with like).

    The Laplace approximation compared is the estimator's where it is exactly that
    of the density sampled (the residual density with Q_i held at the estimate),
    and otherwise the sampled density's own mode and Hessian, with the estimator's
    beside it (``estimator_laplace``).
    """
    own = estimator_laplace is not None
    return {"mcmc": kind, "laplace": kind if own else "residual (Q_i held at the estimate)",
            "laplace_from": "mode and Hessian of the sampled density" if own else
            f"the {res.method} estimate (Eq. 36)", "like_with_like": True,
            "estimator_laplace": estimator_laplace}


def _write_products(args, spec, res, result, logpost, mean, cov, form, why, settings,
                    held, basins=None) -> int:
    from ..io.outputs import staged_output, write_by_copy
    from ..report.plots_mcmc import pair_plot
    from ..sampling.arviz_compat import write_netcdf
    from ..sampling.compare import compare, format_comparison_table
    from ..sampling.sample import to_inference_data

    comparison = compare(result, mean, cov)
    doc = comparison.as_dict()
    doc.update({
        "case": str(args.case),
        **settings,
        "laplace_covariance": form,
        "notes": [why] if why else [],
        "n_steps": int(result.n_steps),
        "requested_steps": None if args.steps is None else int(args.steps),
        "burn_in": int(result.burn_in),
        "resumed_from": int(result.resumed_from),
        "reason": result.reason,
        "acceptance_fraction_mean": float(np.mean(result.acceptance_fraction)),
        "wall_time_s": float(result.wall_time),
        "cpu_time_s": float(result.cpu_time),
        "ess_per_cpu_second": [float(v) for v in result.ess_per_cpu_second],
        "needed_steps": int(result.needed_steps),
        "criteria": {"tau_factor": float(result.tau_factor), "max_rhat": result.max_rhat,
                     "min_ess": result.min_ess},
        "sampler": {k: v for k, v in result.scheme.items() if k != "proposal_cov"},
        "held": {k: float(v) for k, v in held.items()},
        "failed_evaluations_in_process": int(logpost.n_failed),
        "update": {"converged": bool(res.converged), "reason": res.reason,
                   "iterations": int(res.iterations), "method": res.method,
                   "estimate": dict(zip(res.names, [float(v) for v in res.estimate]))},
        "logpost": logpost.describe(),
        "densities": _densities(args.likelihood, res, settings.get("estimator_laplace")),
    })
    if basins is not None:
        doc["basins"] = basin_masses(result.samples(), basins)
        if doc["basins"]["note"]:
            print(f"warning: {doc['basins']['note']}", file=sys.stderr)
    misses = []
    if spec.truth:
        doc["truth"] = {k: float(v) for k, v in spec.truth.items()}
        # the MCMC 95 % interval (2.5-97.5 % quantiles) against a known truth, flagged
        misses = [pc.name for pc in comparison.parameters if pc.name in spec.truth
                  and not pc.mcmc_q025 <= float(spec.truth[pc.name]) <= pc.mcmc_q975]
        doc["truth_outside_mcmc_95"] = misses
    idata = to_inference_data(result, logpost, mean, cov, spec.test)
    title = (f"{args.likelihood} likelihood"
             + (f", q = {settings['q']}" if settings["q"] else "")
             + (", log det Q" if settings["logdet_q"] else ""))
    laplace = {"eq36": "Eq. 36", "sampled-density": f"{args.likelihood} density's mode"}.get(
        form, "Gauss-Newton")
    with staged_output(args.out, force=True if args.force else None) as tmp:
        # HDF5 can crash on a full disk: the netCDF is written elsewhere and copied
        write_by_copy(tmp / "posterior.nc", lambda path: write_netcdf(idata, path))
        (tmp / "comparison.json").write_text(json.dumps(doc, indent=2), encoding="utf-8")
        known = spec.truth or {}
        (tmp / "figures").mkdir()
        pair_plot(result.samples(), result.names, mean, cov, tmp / "figures" / "pairs.png",
                  seed=args.seed, title=f"MCMC ({title}) and Laplace ({laplace})",
                  truth=[known.get(n) for n in result.names] if known else None)
    _say(args, format_comparison_table(
        comparison, f"Laplace ({laplace}) vs MCMC ({title}; {result.n_steps} steps x "
                    f"{result.n_walkers} walkers, burn-in {result.burn_in})"))
    _say(args, "tau [" + " ".join(f"{t:.1f}" for t in result.tau) + "] steps; ESS per "
               "CPU-second [" + " ".join(f"{e:.2f}" for e in result.ess_per_cpu_second)
               + f"]; max R-hat {np.max(result.rhat):.4f}; acceptance "
               f"{np.mean(result.acceptance_fraction):.3f}; {result.cpu_time:.0f} CPU-s")
    if misses:
        hint = (" (the residual density is the paper's, biased with few sensors; "
                "--likelihood modal samples the modal-data posterior)"
                if args.likelihood.startswith("residual") else "")
        print(f"warning: the MCMC 95 % intervals miss the truth for {', '.join(misses)}"
              f"{hint}", file=sys.stderr)
    advice = "" if result.converged else (
        f" (continue with the same command, --resume and --steps {result.needed_steps})")
    _say(args, f"{result.reason}{advice}; wrote {args.out}/posterior.nc, comparison.json, "
               "figures/pairs.png")
    return 0 if result.converged else 1


# ----------------------------------------------------------------- parser
def add_subcommands(sub) -> None:
    """Add the ``sample`` subcommand to an argparse subparsers action."""
    from ..kernel.weighting import WEIGHTINGS
    from ..sampling.likelihood import density_names
    from ..sampling.sample import MOVES

    p = sub.add_parser("sample", help="MCMC of a case's posterior against its Laplace "
                                      "approximation (Eq. 36)")
    p.add_argument("case", help="matrix case directory or .toml case file")
    add_output_options(p, "chain.h5, posterior.nc, comparison.json, figures/pairs.png",
                       default="bayesupdate-sample", replaces="the files (and the chain)",
                       unless="--force or --resume")
    p.add_argument("--walkers", type=int, default=None,
                   help="emcee walkers (>= 2 n_p; default max(2 n_p, 12))")
    p.add_argument("--steps", type=int, default=None,
                   help="total steps per walker (with --resume: including those done); "
                        "default: run until converged, up to --max-steps")
    p.add_argument("--max-steps", type=int, default=None,
                   help=f"extend an unconverged run up to this many steps in total (default "
                        f"{_AUTO_MAX_STEPS} without --steps; none with --steps)")
    p.add_argument("--seed", type=int, default=1, help="seed of the walkers (default 1)")
    p.add_argument("--moves", choices=MOVES, default="laplace",
                   help="proposal: laplace (Gaussian from the Laplace covariance with "
                        "differential evolution, in log p; default) or stretch")
    p.add_argument("--max-rhat", type=float, default=1.01,
                   help="converged needs every split R-hat <= this (default 1.01)")
    p.add_argument("--min-ess", type=float, default=1000.0,
                   help="converged needs every bulk ESS >= this (default 1000; 0: no target)")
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
