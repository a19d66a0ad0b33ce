"""Case file types: solver options, stages, the validated case, and the allowed keys."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from ..errors import InputError
from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from .options import MAX_ITER, TOL
from .registry import DEFAULT

__all__ = ["CaseFileError", "CaseSpec", "SolverOptions", "Stage"]

TOP_KEYS = ("model", "example", "matrices", "test", "modes", "sigma_omega", "expected_mac",
            "rotation_length", "description", "example_options", "solver", "uff", "truth",
            "parameter", "stage", "sensors", "n_modes", "units")
#: Keys of the case file's ``[units]`` table: the model's units of force, length, mass.
UNIT_KEYS = ("force", "length", "mass")
SOLVER_KEYS = ("method", "beta", "weighting", "max_iter", "tol")
STAGE_KEYS = ("name", "parameters", "modes", "reduction", "n_modes", "extra_dofs") + SOLVER_KEYS
EXAMPLE_PARAMETER_KEYS = ("name", "parameter", "property", "group", "elements", "initial",
                          "prior_cov", "prior", "description")
MATRIX_PARAMETER_KEYS = ("name", "parameter", "initial", "prior_cov", "prior", "description")
BDF_PARAMETER_KEYS = ("name", "card", "id", "field", "initial", "prior_cov", "prior",
                      "description")
UFF_KEYS = ("sign_map", "direction_map")
REDUCTIONS = ("none", "guyan", "craig-bampton")
#: Per-mode entries of ``TestModes.meta`` (UFF reader, synthetic data) subset with the modes.
PER_MODE_META = ("uff_sets", "mode_numbers", "load_cases", "complex", "complexity", "damping",
                  "modal_mass", "frequencies_hz_estimator2", "frequencies_hz_true")
BDF_SUFFIXES = (".bdf", ".dat", ".nas", ".blk")
UFF_SUFFIXES = (".uff", ".unv")


class CaseFileError(InputError):
    """A case file that cannot be used (one line naming the file and the problem)."""


class BadCase(Exception):
    """A problem found in the case file (wrapped with its name)."""


# --------------------------------------------------------------------- types
@dataclass(frozen=True)
class SolverOptions:
    """Options of :func:`bayesupdate.estimate.update.update`.

    Attributes
    ----------
    method : {"basic", "consistent", "gauss-newton"}
    beta : float
        β of Eq. 35 (``consistent``), in [0, 1].
    weighting : str
        W of Eq. 32, one of :data:`bayesupdate.kernel.weighting.WEIGHTINGS`.
    max_iter : int
    tol : float
        Convergence threshold on the relative parameter step.
    """

    method: str = DEFAULT
    beta: float = 0.95
    weighting: str = "flexibility"
    max_iter: int = MAX_ITER
    tol: float = TOL

    def as_kwargs(self) -> dict:
        """Keyword arguments for :func:`bayesupdate.estimate.update.update`."""
        return {"method": self.method, "beta": self.beta, "weighting": self.weighting,
                "max_iter": self.max_iter, "tol": self.tol}


@dataclass(frozen=True)
class Stage:
    """One stage of a staged update (Sec. V.B).

    Attributes
    ----------
    name : str
    parameters : tuple of str
        The free parameters; the others are held at their current values.
    modes : tuple of int
        Test mode numbers (1-based numbers of the test file) used.
    reduction : {"none", "guyan", "craig-bampton"}
    n_modes : int
        Fixed-interface modes kept by ``craig-bampton`` (0 otherwise).
    extra_dofs : tuple of int
        Global DOF indices kept besides the measured ones (projected).
    solver : SolverOptions
    """

    name: str
    parameters: tuple[str, ...]
    modes: tuple[int, ...]
    reduction: str = "none"
    n_modes: int = 0
    extra_dofs: tuple[int, ...] = ()
    solver: SolverOptions = SolverOptions()


@dataclass(frozen=True)
class CaseSpec:
    """A validated case: model, test modes, solver options and stages.

    Attributes
    ----------
    path : Path
        The case file (or matrix case directory).
    model : ParametricModel
        With exactly the parameters to update.
    test : TestModes
        The selected test modes, noise model applied.
    mode_numbers : tuple of int
        1-based number, in the test file, of every column of ``test``.
    solver : SolverOptions
        The ``[solver]`` options (stages may override them).
    stages : tuple of Stage
        Never empty (the implicit stage ``"all"`` without ``[[stage]]``).
    truth : dict or None
        True parameter values if the case records them.
    kind : {"toml", "matrix"}
    model_source, test_source : str
        Where the model and the test came from.
    description : str
    rotation_length : float or None
        ℓ of the sensor units (``rotation_length`` in the case file): model and
        test rotations are multiplied by it (:mod:`bayesupdate.measured.units`).
    units : dict or None
        The model's units from the case file's ``[units]`` (``force``, ``length``,
        ``mass``: labels such as ``"N"``, ``"mm"``, ``"t"``), for reports and axis
        labels; ``None`` when the case gives none (a deck carries no unit system).
    """

    path: Path
    model: ParametricModel
    test: TestModes
    mode_numbers: tuple[int, ...]
    solver: SolverOptions
    stages: tuple[Stage, ...]
    truth: dict[str, float] | None = None
    kind: str = "toml"
    model_source: str = ""
    test_source: str = ""
    description: str = ""
    rotation_length: float | None = None
    units: dict[str, str] | None = None

    def with_solver(self, **overrides) -> CaseSpec:
        """A copy whose solver options (and every stage's) take the given values.

        ``None`` values are ignored, so command-line options that were not
        given leave the case file's choices alone.  Values are not validated
        here (the command line restricts them with ``choices``).
        """
        given = {k: v for k, v in overrides.items() if v is not None}
        unknown = sorted(set(given) - set(SOLVER_KEYS))
        if unknown:
            raise TypeError(f"with_solver: unknown solver options {unknown}")
        stages = tuple(replace(st, solver=replace(st.solver, **given)) for st in self.stages)
        return replace(self, solver=replace(self.solver, **given), stages=stages)
