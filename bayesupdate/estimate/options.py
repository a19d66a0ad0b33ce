"""The estimators' options: :class:`UpdateOptions` and the one iteration-limit default.

:class:`UpdateOptions` (and :class:`~bayesupdate.estimate.calibrated.SandwichOptions`)
derive from :class:`~bayesupdate.options.Options`: the function that takes one also
takes its fields as keywords, each changing one field (``update(model, test, opts,
tol=1e-10)``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..options import Options
from .registry import DEFAULT, estimator

__all__ = ["MAX_ITER", "SEARCH_MODES", "TOL", "Options", "UpdateOptions"]

#: The iteration limit of every estimator and loop (one default for every entry point).
MAX_ITER = 200
#: Convergence threshold on the relative parameter step.
TOL = 1e-8

#: When the modal-data methods search globally (:mod:`bayesupdate.estimate.search`).
SEARCH_MODES = ("auto", "always", "off")



@dataclass(frozen=True)
class UpdateOptions(Options):
    """How :func:`update` runs; each field is also a keyword of :func:`update`.

    Attributes
    ----------
    method : str
        An estimator of :data:`~bayesupdate.estimate.registry.ESTIMATORS`:
        ``constrained`` (the default): latent test modes with the dynamic
        residual held as a constraint (:mod:`bayesupdate.estimate.constrained`, docs/DESIGN.md
        §4c), consistent when few DOFs are measured.  ``basic``,
        ``consistent`` and ``gauss-newton`` minimize the paper's dynamic
        residual (module docstring); ``eigensensitivity`` is the classical
        peer (:mod:`bayesupdate.estimate.eigensens`).  ``beta``, ``weighting``,
        ``backend``, ``q_freeze`` and ``hybrid`` apply to the residual methods
        only.
    max_iter : int
        The iteration limit (:data:`MAX_ITER`).
    tol : float
        Convergence threshold on the relative parameter step.
    beta : float
        β of Eq. 35 for ``consistent``.
    weighting : str
        W of Eq. 32 (:data:`bayesupdate.kernel.weighting.WEIGHTINGS`).
    backend : {"auto", "dense", "sparse"}
        The residual kernel's projector (:class:`~bayesupdate.kernel.residual.ResidualProblem`).
    q_freeze : float
        Once a relative step is below this, the residual variances Q_i are
        held at their current values (recomputing them at every pass can make
        the iteration cycle between two points); the estimate is then the
        minimum of J for those Q_i, and Eq. 36 is evaluated with them.
    hybrid : bool
        ``gauss-newton``: the exact Newton curvature where it is positive definite.
    keep_evaluation : bool
        Keep the final kernel evaluation in the result.
    correlate : bool
        Also solve the model's modes at the initial parameters and at the
        estimate and pair them with the test modes (Tables 4 and 6).
    fit_test : bool
        Also test the goodness of fit of the modal data at the estimate
        (:func:`bayesupdate.estimate.constrained.modal_fit_test`; residual methods:
        the latent modes are solved once there).  Skipped for perfect data.
    search : {"auto", "always", "off"}
        Global search from a Sobol design of starts over the prior
        (:mod:`bayesupdate.estimate.search`; modal-data methods): ``auto`` when the
        estimate's χ² test is rejected (p < 0.001), ``always``, or never.
    close_modes : bool
        Modal-data methods: fit each cluster of close or repeated test modes
        (and a measured mode's unmeasured twin) to one subspace of the model,
        invariant to rotations inside it (:mod:`bayesupdate.modalfit.clusters`);
        ``False`` fits every test mode to a mode of its own.
    sigma_tol : float
        ``constrained``: also converged when a step is shorter than this many
        posterior standard deviations (0: the relative step alone).
    n_extra_modes : int
        ``eigensensitivity``: model modes solved beyond the test modes, as
        candidates for the pairing.
    """

    method: str = DEFAULT
    max_iter: int = MAX_ITER
    tol: float = TOL
    beta: float = 0.95
    weighting: str = "flexibility"
    backend: str = "auto"
    q_freeze: float = 1e-3
    hybrid: bool = True
    keep_evaluation: bool = True
    correlate: bool = False
    fit_test: bool = True
    search: str = "auto"
    close_modes: bool = True
    sigma_tol: float = 1e-4
    n_extra_modes: int = 4

    owner = "update()"

    def __post_init__(self) -> None:
        estimator(self.method)  # a ValueError naming the choices
        if self.search not in SEARCH_MODES:
            raise ValueError(f"unknown search {self.search!r}; use one of "
                             f"{', '.join(SEARCH_MODES)}")
