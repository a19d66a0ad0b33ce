"""The modal-data fit: one problem for every estimator, sampler and discovery step.

A floor between the modal tools (:mod:`bayesupdate.modal`, :mod:`bayesupdate.measured`)
and their users: the default estimator (:mod:`bayesupdate.estimate.constrained`),
eigensensitivity (:mod:`bayesupdate.estimate.eigensens`), discovery
(:mod:`bayesupdate.discovery.modal_fit`) and the modal density
(:mod:`bayesupdate.sampling.modal_density`) all fit with these pieces:

``data``
    The unit test shapes and the A1/A2 whitening weights (:class:`ModalData`).
``pairing``
    Which model mode each test mode is fitted to: the strict and the robust rule, on
    fast unchecked MACs.
``misfit``
    The whitened eigenvalue and scaled-shape residuals, their Jacobian from mode
    derivatives, and the fit record :class:`ModalResiduals`.
``derivatives``
    Fox–Kapoor, Nelson and modal-expansion derivatives of one mode.
``clusters``
    Close and repeated modes as subspaces: their misfit, derivatives and Newton steps.
``bordered``
    The bordered matrix of a latent mode, its factors, and Newton on the constraint.
``eigenfit`` and ``latent``
    The two problems: model modes from an eigen-solution (:class:`EigenProblem`) and
    latent modes tracked by continuation (:class:`LatentProblem`).
"""

from .data import ModalData, ModalDataError, modal_weights
from .eigenfit import EigenProblem, ModalFit
from .latent import LatentError, LatentFit, LatentProblem
from .misfit import ModalResiduals, clustered_residuals, modal_jacobian, modal_residuals
from .pairing import pair_robust, pair_start, pair_strict, unit_mac

__all__ = ["EigenProblem", "LatentError", "LatentFit", "LatentProblem", "ModalData",
           "ModalDataError", "ModalFit", "ModalResiduals", "clustered_residuals",
           "modal_jacobian", "modal_residuals", "modal_weights", "pair_robust", "pair_start",
           "pair_strict", "unit_mac"]
