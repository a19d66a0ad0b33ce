"""Candidate missing effects: an open library of physics a model may lack.

Updating parameters cannot fix a model that lacks a piece of physics (the
paper's LADDER needed joint springs before any update worked, Sec. V.B).  An
:class:`EffectKind` proposes, at given locations, :class:`Candidate` effects:
each is one new parameter p of the model, with a physical range (its bounds)
and a prior.  Most are affine,

    K(p) = K + (p − p_zero) dK,     M(p) = M + (p − p_zero) dM,

with ``p_zero`` the value at which the effect vanishes, so that the model with
the candidate at ``p_zero`` *is* the current model; a semi-rigid joint adds
DOFs (below).  Kinds (the registry :data:`EFFECTS`; add one with
:func:`register_effect`):

``joint_spring``
    A connection is more compliant than modelled.  Two forms:

    * *an existing joint element is softer*: for a two-node :class:`Spring6`
      (or :class:`ScalarSpring`) at the node, one candidate per rate it has
      (``ux .. rz`` in the joint axes), dK = that rate's term at nominal, p a
      multiplier in (0, 1] (p_zero = 1, prior N(1, 1.0²), Table 3's joint
      priors, truncated to (0, 1]).  The rate is (p_group + p − 1) × nominal,
      p_group the model's own multiplier of that rate (1 if it has none).
    * *a rigid member end is semi-rigid* (any frame model, no spring needed):
      the end of a beam member at a grid is released into a spring —
      the member gets its own end coordinates tied to the grid by a spring on
      the released components only, as NASTRAN pin flags with a CBUSH would
      (:class:`Release`).  Components are those of the member's element axes
      (NASTRAN's pin-flag convention): ``456`` all rotations, ``4`` torsion,
      ``5`` and ``6`` bending about element y and z, ``123`` all
      translations (one candidate each per member end), and, where three or
      more members meet, the whole joint (``456`` and ``123`` of every member
      but the stiffest, which carries the grid).  One parameter per
      candidate: κ = k/k_ref, each released component's spring k = κ k_ref
      with k_ref that component's own end stiffness of the member (4EI/L in
      bending, GJ/L in torsion, EA/L axially, 12EI/L³ in shear).  It is
      reported as the fixity factor γ = κ/(1 + κ) ∈ (0, 1) (0 pinned, 1 rigid;
      Monforton and Wu 1963), whose prior is uniform.
``added_mass``
    A point mass on the translational DOFs of a node: dM = m_s I₃ at the node,
    m_s = 5 % of the model's total mass, p = mass / m_s ≥ 0, a half-normal
    prior with std 1 (that is, m_s); start and prior mean ε = 10⁻³.
``support_spring``
    A spring to ground on one DOF of a node (a translation; a rotation only at
    a grid with a constrained component, where a moment connection to ground
    exists — a semi-rigid support): dK = k_s e_d e_dᵀ, with
    k_s = 10⁻³ K_dd (a fraction of the diagonal of K at that DOF), p = k / k_s
    ≥ 0; the prior is uniform in the spring's share k/(k + K_dd) of the
    stiffness there (from a soft suspension to a support as stiff as the
    structure; a half-normal of scale k_s would forbid a stiff support).
``stiffness_loss``
    A local stiffness loss of one element (two-node joint springs are left to
    ``joint_spring``): dK = the element's nominal stiffness, multiplier in
    (0, 1], prior N(1, 0.3²) truncated to (0, 1].
``missing_element``
    A member the model lacks between two nearby nodes that no element joins
    (within 1.5 × the median length of the model's two-node elements).  On a
    frame (beam elements) a beam with the section, material and orientation
    of the member most nearly parallel to it, p its share of that member
    (dK, dM the whole element, p ≥ 0, half-normal prior with std 1: p = 1 is a
    full member); on a truss a bar with EA_s / L, EA_s the median E·A of the
    model's elements, p = EA / EA_s.

Bounds.  Every candidate carries its physical range (a loss in (0, 1],
springs, masses and members ≥ 0, a fixity in (0, 1)); an estimate that wants
to leave it disqualifies the candidate (:meth:`Candidate.out_of_bounds`) —
that is evidence for a different effect, not this one at an impossible value.

Element matrices are mapped to the model's free DOFs with constrained DOFs
dropped; an element touching a DOF eliminated by a rigid link is not offered
as a candidate (a documented limitation, :class:`EffectError` from the
matrix builders).  Kinds that need elements (joint_spring, stiffness_loss,
missing_element) need the model's geometry (``ParametricModel.geometry``);
``added_mass`` and ``support_spring`` work on any DOF map (on a matrix case a
"node" is a DOF index, and it is named so).

Semi-rigid joints are exact: the released member end gets its own coordinates,
tied to its grid by springs (:mod:`.matrices` derives the extended model).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.stats import norm

from ..fem.dofs import DofMap
from ..fem.parametric import Parameter, ParametricModel
from .matrices import (
    EffectError,
    Release,
    ReleaseEnd,
    element_matrix,
    extend_released,
    local_mass,
    node_dof_matrix,
    place,
    pseudo_owner,
    remap_dofs,
    total_mass,
    translations,
)

__all__ = [
    "EFFECTS",
    "Candidate",
    "EffectError",
    "EffectKind",
    "Locations",
    "Release",
    "ReleaseEnd",
    "register_effect",
    "generate_candidates",
    "element_matrix",
    "node_dof_matrix",
    "total_mass",
    "local_mass",
    "translations",
    "pseudo_owner",
    "place",
]

#: Prior COV of a joint-rate multiplier (Table 3's joint priors).
JOINT_PRIOR_COV = 1.0
#: Prior COV of an element (or connection region) stiffness multiplier.
LOSS_PRIOR_COV = 0.3
#: Mass scale of ``added_mass``, as a fraction of the model's total mass.
MASS_FRACTION = 0.05
#: Stiffness scale of ``support_spring``, as a fraction of the diagonal of K.
SUPPORT_FRACTION = 1e-3
#: Start value and prior mean of the additive kinds (in units of their scale).
ADDITIVE_START = 1e-3
#: Search radius of ``missing_element``, in median element lengths.
MISSING_RADIUS = 1.5
#: Smallest share of its neighbour's section a missing member may have: a member under 1 % as
#: stiff as the members beside it is a tie or a spring, and a fit that wants one is evidence
#: for a spring (a thin brace to a fixed grid fits as well as a support spring at its end)
MIN_MEMBER_SHARE = 0.01
#: Fixity above which a release is taken as wanting to stay rigid (out of bounds).
RIGID_FIXITY = 0.995
#: Component sets of a member-end release, in element axes (NASTRAN pin flags).
RELEASE_SETS = ("456", "4", "5", "6", "123")
_GRID_MULT = (0.03, 0.1, 0.25, 0.5, 0.8, 0.95)
_GRID_ADD = (1e-3, 0.01, 0.05, 0.2, 0.6, 2.0)
_GRID_FIXITY = (0.05, 0.15, 0.3, 0.5, 0.7, 0.85, 0.95)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclass(frozen=True)
class Locations:
    """Where to look: node ids and element ids, most suspicious first.

    ``fixed`` holds the values of geometry parameters the model holds fixed
    (for the member terms of a released joint; default: their initial values).
    """

    nodes: tuple[int, ...] = ()
    elements: tuple[int, ...] = ()
    fixed: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Candidate:
    """One candidate effect: a new parameter with its physics, range and prior.

    Attributes
    ----------
    kind : str
        Registry name of the effect kind.
    name : str
        Parameter name, ``KIND:LOCATION`` (``joint_spring:e12@5:456`` for a
        release of member 12 at grid 5, ``joint_spring:5:456`` for the whole
        joint).
    description : str
        Words for an analyst.
    dK, dM : csr_matrix, shape (n_dof, n_dof), or None
        Change of K and M per unit of the parameter (affine kinds), or the
        linearization in the compliance at rigid (releases: for screening).
    initial : float
        Prior mean and starting value of the parameter (affine kinds).
    prior_std : float
        Prior standard deviation (> 0; releases: unused, uniform fixity prior).
    zero : float
        Parameter value at which the effect vanishes (1 for a multiplier, 0 for
        an added quantity; 0 compliance for a release).
    scale : float
        Physical value per unit of the parameter for additive kinds; 1 else.
    quantity : str
        What :meth:`value` returns, in words.
    node, element : int or None
        Location (a node, an element, or both).
    dof : str or None
        DOF label, direction or component set where it applies.
    nodes : tuple of int
        All nodes involved.
    reference : float
        A physical reference for the words (local mass, nominal rate ...).
    positive : bool
        Whether the parameter is kept positive.
    lower, upper : float
        The physical range of the parameter (multipliers (0, 1], additive
        [0, ∞); a release's κ in (0, ∞) with the fixity below RIGID_FIXITY).
    release : Release or None
        The released member ends of a semi-rigid joint.
    dofs : DofMap or None
        The DOF map ``dK``/``dM`` are written on (remapped on :meth:`attach`).
    fixed : dict
        Values of the geometry parameters the model holds fixed (releases).
    parts : tuple
        A release's member-end blocks for :meth:`local_change` (rows, B, A,
        k_ref, P, C_eᵀM_eC_e).
    share_unit : float or None
        With a value: the prior is uniform in the share ζ = κ/(1 + κ),
        κ = p / share_unit (the fixity of a release, share_unit 1; a support
        spring's k/(k + K_dd), share_unit K_dd/k_s), π(p) = (1/share_unit)/(1 + κ)²;
        None: the truncated normal of ``initial`` and ``prior_std``.
    """

    kind: str
    name: str
    description: str
    dK: sp.csr_matrix | None
    dM: sp.csr_matrix | None
    initial: float
    prior_std: float
    zero: float
    scale: float = 1.0
    quantity: str = "multiplier of nominal"
    node: int | None = None
    element: int | None = None
    dof: str | None = None
    nodes: tuple[int, ...] = ()
    reference: float = float("nan")
    positive: bool = True
    lower: float = 0.0
    upper: float = math.inf
    release: Release | None = None
    dofs: DofMap | None = None
    fixed: Mapping[str, float] = field(default_factory=dict)
    parts: tuple = ()
    share_unit: float | None = None

    # ------------------------------------------------------------ semantics
    @property
    def prior_cov(self) -> float:
        """Prior COV as :class:`Parameter` stores it (std / |initial|)."""
        return float(self.prior_std) / abs(float(self.initial))

    @property
    def multiplier(self) -> bool:
        """True when the parameter multiplies a nominal quantity (p_zero = 1)."""
        return self.release is None and self.zero != 0.0

    @property
    def gaussian_prior(self) -> bool:
        """Whether the prior is a (truncated) normal on the parameter (not a share prior)."""
        return self.share_unit is None

    @property
    def neutral(self) -> float:
        """A parameter value at which the effect is (practically) absent and the fit can start.

        ``zero`` for a multiplier; the small start value for an added quantity
        (a positive parameter cannot start at 0); κ = 10³ (fixity 0.999) for a
        release.
        """
        if self.release is not None:
            return 1e3
        return float(self.zero) if self.multiplier else float(self.initial)

    def parameter(self) -> Parameter:
        """The new :class:`Parameter` (prior mean ``initial``; a release has no Gaussian prior)."""
        if self.release is not None:
            return Parameter(self.name, 1.0, None, self.description, True)
        if self.share_unit is not None:
            return Parameter(self.name, float(self.initial), None, self.description, True)
        return Parameter(self.name, float(self.initial), self.prior_cov, self.description,
                         self.positive)

    # -------------------------------------------------------------- building
    def attach(self, model: ParametricModel) -> ParametricModel:
        """``model`` with this candidate as one more parameter.

        Affine kinds: K(p) = K + (p − zero) dK and M(p) likewise (the matrices
        remapped by (node, label) when the model's DOF map differs from the
        one they were built on), so the new model at p = ``zero`` equals
        ``model``.  A release appends its coordinates and the parameter κ.
        """
        if self.release is not None:
            return extend_released(model, self)
        dK = remap_dofs(self.dK, self.dofs, model.dofs)
        dM = remap_dofs(self.dM, self.dofs, model.dofs)
        at_zero = Parameter(self.name, float(self.zero), None, self.description, self.positive)
        tmp = model.add_parameter(at_zero, dK=dK, dM=dM)
        return tmp.with_parameters(tmp.parameters[:-1] + (self.parameter(),))

    # -------------------------------------------------------------- scoring
    @property
    def screen_dK(self) -> sp.csr_matrix | None:
        """∂K of the screened parameter (the compliance q for a release)."""
        return self.dK

    @property
    def screen_dM(self) -> sp.csr_matrix | None:
        """∂M of the screened parameter."""
        return self.dM

    @property
    def screen_zero(self) -> float:
        """Value of the screened parameter at which the effect vanishes."""
        return 0.0 if self.release is not None else self.zero

    def screen_sign_ok(self, step: float) -> bool:
        """Whether a linearized step keeps the effect inside its range.

        Added quantities and releases must grow from zero; a multiplier bounded
        above by 1 (a loss) must fall.
        """
        if self.release is not None or not self.multiplier:
            return step > 0
        return step < 0 if self.upper <= 1.0 else True

    def screen_log_prior(self, q: float) -> float:
        """Share prior: log π + ½ log 2π at the linearized step q (a release's compliance)."""
        if self.release is not None:
            return -2.0 * math.log1p(max(q, 0.0)) + _HALF_LOG_2PI
        return self.evidence_term(self.zero + q)

    def log_prior_normalizer(self) -> float:
        """log of 1/P(range) under the untruncated normal prior (log 2 for a half-normal)."""
        if self.share_unit is not None:
            return 0.0
        s, mu = float(self.prior_std), float(self.initial)
        lo = 0.0 if self.positive else self.lower
        mass = norm.cdf((self.upper - mu) / s) - norm.cdf((lo - mu) / s)
        return float(-math.log(max(mass, 1e-300)))

    def evidence_term(self, p: float) -> float:
        """The evidence term of this parameter beyond ½ log of its prior precision.

        A truncated normal: its normalizer; a release (κ, no Gaussian prior):
        log π_κ(κ) + ½ log 2π with π_κ(κ) = 1/(1 + κ)², the uniform fixity prior.
        """
        if self.share_unit is not None:
            u = float(self.share_unit)
            return -math.log(u) - 2.0 * math.log1p(max(float(p), 0.0) / u) + _HALF_LOG_2PI
        return self.log_prior_normalizer()

    def evidence_precision(self, p: float) -> float:
        """A share prior's width as a precision on p (0 for a normal prior).

        The uniform prior on ζ ∈ (0, 1) has variance 1/12; in p it is
        12 (dζ/dp)² = 12 / (u² (1 + p/u)⁴).  Added to the Laplace curvature, it
        keeps the Occam factor of a parameter the data do not constrain at
        the prior's width (a flat direction would otherwise look infinitely
        probable).
        """
        if self.share_unit is None:
            return 0.0
        u = float(self.share_unit)
        # (1 + p/u)^-4 through log1p: a run-away p (1e80) would overflow the power
        return 12.0 / (u * u) * math.exp(-4.0 * math.log1p(max(float(p), 0.0) / u))

    def trial_values(self, step: float, lift: float | None = None) -> list[float]:
        """Values of the parameter tried before its fit (a grid and the linearized step)."""
        if self.release is not None:
            q = max(float(step), 0.0)
            gam = [*_GRID_FIXITY, float(np.clip(1.0 / (1.0 + q), 0.05, 0.97))]
            return [g / (1.0 - g) for g in gam]
        if self.multiplier:
            hi = min(self.upper, 1.0) if np.isfinite(self.upper) else 1.6
            vals = [v for v in _GRID_MULT if v <= hi]
            return vals + [float(np.clip(self.zero + step, 0.05, min(0.98, hi)))]
        top = 5.0 * self.prior_std if self.share_unit is None else self.share_unit
        vals = [self.prior_std * v for v in _GRID_ADD] + [
            float(np.clip(self.zero + step, self.initial, top))]
        if self.share_unit is not None:  # a broad prior: stiff supports too
            vals += [self.share_unit * k for k in (0.003, 0.01, 0.03, 0.1, 0.3, 1.0)]
        if lift is not None and np.isfinite(lift) and lift > 0:
            vals += [lift * f for f in (0.7, 1.0, 1.4)]
        return vals

    def secant_values(self, step: float, lift: float | None = None) -> list[float]:
        """A few finite values of the parameter for the reduced-basis (secant) screen."""
        if self.release is not None:
            return [g / (1.0 - g) for g in (0.25, 0.5, 0.8)]
        if self.multiplier:
            return [0.3, 0.6, 0.85]
        base = float(step) if np.isfinite(step) and step > 0 else 0.3 * self.prior_std
        vals = [self.zero + base * f for f in (0.3, 1.0, 3.0)]
        if self.share_unit is not None:
            vals += [self.share_unit * k for k in (0.01, 0.1, 1.0, 4.0)]
        else:
            # and across the prior: a strongly non-linear effect (a missing member at a
            # quarter of a full one) has a first-order step far below its value
            vals += [self.zero + self.prior_std * k for k in (0.1, 0.3, 1.0)]
        if lift is not None and np.isfinite(lift) and lift > 0:
            # a lifted rigid-body mode must land within a few σ of its test frequency:
            # a fine grid about the first-order value (steps of 7 %)
            vals += [float(lift * f) for f in np.exp(np.linspace(-0.7, 0.7, 21))]
        return vals

    def out_of_bounds(self, p: float, std: float = math.nan) -> str:
        """Why the estimate ``p`` is outside the physical range ('' when it is inside)."""
        if not np.isfinite(p):
            return "the estimate is not finite"
        if self.release is not None:
            gam = p / (1.0 + p)
            if gam > RIGID_FIXITY:
                return (f"the joint wants to stay rigid (fixity {gam:.4f} > {RIGID_FIXITY}): "
                        "not a semi-rigid joint")
            return ""
        if p > self.upper * (1.0 + 1e-9):
            what = "stiffness" if self.kind == "stiffness_loss" else "rate"
            return (f"the estimate {p:.3g} × nominal {what} is above the range (0, "
                    f"{self.upper:g}]: a stiffening, not a loss — evidence for another effect")
        if p < self.lower:
            return (f"the estimate {p:.3g} is below the range [{self.lower:g}, ...): "
                    "evidence for another effect")
        if not self.multiplier and p < 1e-4 * self.prior_std:
            return "the estimate is at its lower bound 0: the data want no such effect"
        return ""

    def local_change(self, p: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The change of K and M at parameter value ``p``, on the DOFs it touches.

        Returns ``(rows, dK, dM)``: model DOF indices (on the DOF map the
        candidate was built on) and dense blocks.  Affine kinds:
        (p − zero) dK.  A release at κ = p, its coordinates condensed
        statically: ΔK = −Bᵀ(κ D + A)⁻¹B and, with s = −(κ D + A)⁻¹B u,
        ΔM = −(P G + GᵀPᵀ) + Gᵀ(C_eᵀM_eC_e)G, G = (κ D + A)⁻¹B, exact in
        stiffness and to first order in the release coordinates' inertia.
        """
        if self.release is None:
            blocks = self.__dict__.get("_blocks")
            if blocks is None:
                mats = [m for m in (self.dK, self.dM) if m is not None]
                rows = np.unique(np.concatenate([sp.coo_matrix(m).row for m in mats]))
                n = rows.size
                bk = self.dK[rows][:, rows].toarray() if self.dK is not None else np.zeros((n, n))
                bm = self.dM[rows][:, rows].toarray() if self.dM is not None else np.zeros((n, n))
                blocks = (rows, bk, bm)
                object.__setattr__(self, "_blocks", blocks)  # a cache, not state
            rows, bk, bm = blocks
            d = float(p) - self.zero
            return rows, d * bk, d * bm
        rows = np.unique(np.concatenate([part[0] for part in self.parts]))
        pos = {int(r): k for k, r in enumerate(rows)}
        dk = np.zeros((rows.size, rows.size))
        dm = np.zeros_like(dk)
        for r_e, B, A, kref, P, Mc in self.parts:
            G = np.linalg.solve(float(p) * np.diag(kref) + A, B)
            PG = P @ G
            ix = np.array([pos[int(r)] for r in r_e])
            dk[np.ix_(ix, ix)] -= B.T @ G
            dm[np.ix_(ix, ix)] += -(PG + PG.T) + G.T @ Mc @ G
        return rows, dk, dm

    # -------------------------------------------------------------- reporting
    def value(self, p: float) -> float:
        """Physical value: the multiplier, (p − zero) × scale, or a release's fixity γ."""
        if self.release is not None:
            return float(p) / (1.0 + float(p)) if np.isfinite(p) else math.nan
        return float(p) if self.multiplier else (float(p) - self.zero) * self.scale

    def interval(self, p: float, std: float) -> tuple[float, float]:
        """A 95 % interval of :meth:`value` from the parameter's posterior std."""
        if not (np.isfinite(p) and np.isfinite(std)):
            return math.nan, math.nan
        if self.release is not None:
            lo, hi = max(p - 1.96 * std, 0.0), p + 1.96 * std
            return lo / (1.0 + lo), hi / (1.0 + hi)
        half = 1.96 * float(std) * (1.0 if self.multiplier else self.scale)
        v = self.value(p)
        return v - half, v + half

    def describe(self, p: float, std: float | None = None) -> str:
        """The description with the estimated value (and a 95 % interval)."""
        v = self.value(p)
        if std is not None and np.isfinite(std):
            lo, hi = self.interval(p, std)
            interval = f" [{lo:.3g}, {hi:.3g}]"
        else:
            interval = ""
        if self.release is not None:
            k = ", ".join(f"{float(p) * kr:.3g}" for e in self.release.ends for kr in e.k_ref)
            return f"{self.description}: fixity {v:.3g}{interval} (spring rates {k})"
        if self.kind == "joint_spring":
            return f"{self.description}: rate at {v:.3g}{interval} × nominal"
        if self.kind == "stiffness_loss":
            return f"{self.description}: stiffness at {v:.3g}{interval} × nominal"
        if self.kind == "added_mass":
            share = f" ({100 * v / self.reference:.3g} % of the local mass)" if (
                np.isfinite(self.reference) and self.reference > 0) else ""
            return f"{self.description}: {v:.3g}{interval}{share}"
        if self.kind == "support_spring":
            return f"{self.description}: k = {v:.3g}{interval}"
        if self.kind == "missing_element":
            return f"{self.description}: {self.quantity} = {v:.3g}{interval}"
        return f"{self.description}: value {v:.3g}{interval}"


class EffectKind:
    """Base class of an effect kind: a name and one hook, :meth:`candidates`.

    Subclasses set ``name`` and implement :meth:`candidates`; register an
    instance with :func:`register_effect`.  A kind that ``simulate --hide``
    can put into a truth model also sets ``hide_syntax`` and implements
    :meth:`hide`.
    """

    name: str = ""
    #: ``simulate --hide`` syntax, ``"name:FIELD:..."`` ("" when it cannot be hidden).
    hide_syntax: str = ""

    def hide(self, model: ParametricModel, fields: list[str]):
        """The extra K and M of this effect in a truth model (``simulate --hide``).

        ``fields`` are the ``:``-separated fields after the name (as many as
        ``hide_syntax`` has).  Returns ``(extra_stiffness, extra_mass,
        description)``, the matrices csr (n_dof, n_dof) or None; raises
        :class:`EffectError` on a bad field.
        """
        raise NotImplementedError

    def candidates(self, model: ParametricModel, locations: Locations) -> list[Candidate]:
        """Candidate effects of this kind at (or next to) the given locations.

        Parameters
        ----------
        model : ParametricModel
            The current model (its geometry, if the kind needs elements).
        locations : Locations
            Suspicious nodes and elements, most suspicious first.

        Returns
        -------
        list of Candidate
        """
        raise NotImplementedError


#: The registry: effect kind name -> instance.
EFFECTS: dict[str, EffectKind] = {}


def register_effect(kind: EffectKind, *, replace: bool = False) -> EffectKind:
    """Add an effect kind to :data:`EFFECTS` (``replace`` to overwrite a name)."""
    if not isinstance(kind, EffectKind) or not kind.name:
        raise TypeError("register_effect needs an EffectKind instance with a name")
    if kind.name in EFFECTS and not replace:
        raise ValueError(f"effect kind {kind.name!r} is already registered")
    EFFECTS[kind.name] = kind
    return kind


def generate_candidates(model: ParametricModel, locations: Locations,
                        kinds: Sequence[str] | None = None) -> list[Candidate]:
    """Candidates of every requested kind (default: all registered) at the locations.

    Parameters
    ----------
    model : ParametricModel
    locations : Locations
    kinds : sequence of str, optional
        Names in :data:`EFFECTS`.

    Returns
    -------
    list of Candidate
        With unique names (a later duplicate is dropped).
    """
    names = list(EFFECTS) if kinds is None else list(kinds)
    unknown = [k for k in names if k not in EFFECTS]
    if unknown:
        raise EffectError(f"unknown effect kinds {unknown}; choose from {', '.join(EFFECTS)}")
    out: dict[str, Candidate] = {}
    taken = set(model.names)
    for k in names:
        for c in EFFECTS[k].candidates(model, locations):
            if c.name not in out and c.name not in taken:
                out[c.name] = c
    return list(out.values())
