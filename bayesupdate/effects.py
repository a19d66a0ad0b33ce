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
    A spring to ground on one DOF of a node: dK = k_s e_d e_dᵀ, with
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

Semi-rigid joints, exactly.  Let u_e = S_e u be the member's element DOFs and
s the r release coordinates (relative rotations or displacements along the
released element axes d_j).  The member sees u_e = S_e u + C_e s, C_e placing
d_j at the released slots of its end, and the springs store ½ Σ κ k_ref,j s_j².
The extended model on [u; s] adds, per parameter term of the member,
[[0, S_eᵀK_eC_e], [C_eᵀK_eS_e, C_eᵀK_eC_e]] (and the same with M_e), and
κ diag(k_ref) on s: exact, and the same model as a NASTRAN deck with the
member on its own grid, an RBE2 on the other components and a CBUSH.  The s
coordinates are appended after the model's DOFs, as DOFs of a pseudo node with
a negative id (:func:`pseudo_owner` names its member and grid), so measured
DOF indices stay valid.  For the score test the candidate is linearized in the
compliance q = 1/κ at q = 0 (rigid): condensing s, K(q) = K − q BᵀWB + O(q²),
B = C_eᵀK_eS_e, W = diag(1/k_ref), and M(q) = M − q (PWB + BᵀWPᵀ) + O(q²),
P = S_eᵀM_eC_e.  The member's parameter terms follow the model's parameters
by name; a parameter the model holds fixed is taken at the value in
``Locations.fixed`` (default its initial value).  Other candidates already
added on the released member (a stiffness loss of it) keep acting on its
rigid connection: a documented approximation.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.stats import norm

from .errors import InputError
from .fem.dofs import DOF_LABELS, DofMap
from .fem.elements import Spring6
from .fem.elements.spring import SPRING_RATES, ScalarSpring
from .fem.parametric import Parameter, ParametricModel

__all__ = [
    "EFFECTS",
    "Candidate",
    "EffectError",
    "EffectKind",
    "Locations",
    "Release",
    "ReleaseEnd",
    "JointSpring",
    "AddedMass",
    "SupportSpring",
    "StiffnessLoss",
    "MissingElement",
    "register_effect",
    "generate_candidates",
    "element_matrix",
    "node_dof_matrix",
    "total_mass",
    "local_mass",
    "translations",
    "parse_hide",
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
#: Fixity above which a release is taken as wanting to stay rigid (out of bounds).
RIGID_FIXITY = 0.995
#: Component sets of a member-end release, in element axes (NASTRAN pin flags).
RELEASE_SETS = ("456", "4", "5", "6", "123")

_AXIS = ("x", "y", "z")
_GRID_MULT = (0.03, 0.1, 0.25, 0.5, 0.8, 0.95)
_GRID_ADD = (1e-3, 0.01, 0.05, 0.2, 0.6, 2.0)
_GRID_FIXITY = (0.05, 0.15, 0.3, 0.5, 0.7, 0.85, 0.95)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


class EffectError(InputError):
    """A candidate effect that cannot be built (one clear message)."""


@dataclass(frozen=True)
class Locations:
    """Where to look: node ids and element ids, most suspicious first.

    ``fixed`` holds the values of geometry parameters the model holds fixed
    (for the member terms of a released joint; default: their initial values).
    """

    nodes: tuple[int, ...] = ()
    elements: tuple[int, ...] = ()
    fixed: Mapping[str, float] = field(default_factory=dict)


def place(model: ParametricModel, node: int | None) -> str:
    """Words for a location: "GRID 12" on a model with geometry, "DOF 7" on a matrix case."""
    if node is None:
        return "the model"
    geo = model.geometry
    if geo is not None and hasattr(geo, "nodes"):
        return f"GRID {int(node)}"
    return f"DOF {int(node)}"


# ------------------------------------------------------------------ releases
@dataclass(frozen=True)
class ReleaseEnd:
    """One released member end.

    Attributes
    ----------
    element, grid, end : int
        The member, its grid and the grid's position (0, 1) in its nodes.
    directions : tuple of (bool, tuple of 3 float)
        Per release coordinate: rotational?, and its direction in global axes
        (an element axis).
    k_ref : tuple of float
        The member's own end stiffness in each direction (at nominal).
    labels : tuple of str
        DOF labels of the coordinates (``rx`` .. for element axes x, y, z).
    """

    element: int
    grid: int
    end: int
    directions: tuple
    k_ref: tuple[float, ...]
    labels: tuple[str, ...]

    @property
    def pseudo(self) -> int:
        """The pseudo node id carrying the release coordinates (negative)."""
        return -(2 * int(self.element) + int(self.end) + 1)


@dataclass(frozen=True)
class Release:
    """A semi-rigid joint: member ends released into springs of one relative stiffness κ."""

    ends: tuple[ReleaseEnd, ...]
    components: str
    grid: int


def pseudo_owner(model: ParametricModel, node: int) -> tuple[int, int] | None:
    """(element, grid) of a release pseudo node (negative id), None for a real node."""
    node = int(node)
    if node >= 0 or model.geometry is None:
        return None
    k = -node - 1
    eid, end = k // 2, k % 2
    el = getattr(model.geometry, "elements", {}).get(eid)
    if el is None:
        return None
    return eid, int(el.nodes[end])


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
            return _extend(model, self)
        dK = _remap(self.dK, self.dofs, model.dofs)
        dM = _remap(self.dM, self.dofs, model.dofs)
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
            vals += [self.share_unit * k for k in (0.01, 0.1, 1.0)]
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
            return f"the estimate {p:.3g} is below the range ({self.lower:g}, ...)"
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
    instance with :func:`register_effect`.
    """

    name: str = ""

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


# ------------------------------------------------------------------ matrices
def _geometry(model: ParametricModel, what: str):
    geo = model.geometry
    if geo is None or not hasattr(geo, "elements"):
        raise EffectError(f"{what} needs the model's elements; this model has no geometry "
                          "(a matrix case): use added_mass or support_spring")
    return geo


def _free_index(model: ParametricModel, node: int, label: str) -> int | None:
    """Global index of a DOF, None if constrained or absent; EffectError if rigid-link dependent."""
    key = (int(node), label)
    if key in model.dofs.constrained:
        return None
    if key in model.dofs.dependent:
        raise EffectError(f"DOF {label} of node {node} is eliminated by a rigid link; "
                          "candidates on it are not supported")
    try:
        return model.dofs.index(node, label)
    except InputError:
        return None


def _scatter(model: ParametricModel, pairs: Sequence[tuple[int, str]],
             mat: np.ndarray) -> sp.csr_matrix:
    """A small matrix on (node, label) pairs placed in the model's free DOFs."""
    idx = [_free_index(model, n, lab) for n, lab in pairs]
    keep = [k for k, i in enumerate(idx) if i is not None]
    rows = np.array([idx[k] for k in keep], dtype=int)
    sub = np.asarray(mat, dtype=float)[np.ix_(keep, keep)]
    n = model.n_dof
    out = sp.coo_matrix((sub.ravel(), (np.repeat(rows, rows.size), np.tile(rows, rows.size))),
                        shape=(n, n)).tocsr()
    out.sum_duplicates()
    out.eliminate_zeros()
    return out


def _remap(mat: sp.csr_matrix | None, src: DofMap | None, dst: DofMap) -> sp.csr_matrix | None:
    """``mat`` written on the DOF map ``src`` placed on ``dst`` by (node, label)."""
    if mat is None or src is None or src is dst or src.free == dst.free:
        if mat is not None and mat.shape != (dst.n_dof, dst.n_dof):
            raise EffectError(f"a candidate matrix of shape {mat.shape} does not fit a model "
                              f"of {dst.n_dof} DOFs")
        return mat
    coo = sp.coo_matrix(mat)
    used = np.unique(np.concatenate([coo.row, coo.col]))
    new = np.full(src.n_dof, -1)
    index = dst._index  # type: ignore[attr-defined]
    for k in used.tolist():
        j = index.get(src.free[k])
        if j is None:
            raise EffectError(f"DOF {src.free[k][1]} of node {src.free[k][0]} of a candidate "
                              "is not in the model (an effect it relies on was removed)")
        new[k] = j
    return sp.csr_matrix((coo.data, (new[coo.row], new[coo.col])),
                         shape=(dst.n_dof, dst.n_dof))


def element_matrix(model: ParametricModel, element_id: int, props: Iterable[str] | None = None,
                   *, which: str = "stiffness") -> sp.csr_matrix:
    """Nominal stiffness (or mass) of one element in the model's free DOFs.

    Parameters
    ----------
    model : ParametricModel
        With geometry (the :class:`~bayesupdate.fem.model.Model`).
    element_id : int
    props : iterable of str, optional
        Keep only the terms naming one of these properties (e.g. ``("k_rz",)``
        for one rate of a spring); all terms by default.
    which : {"stiffness", "mass"}

    Returns
    -------
    csr_matrix, shape (n_dof, n_dof)
        At the nominal property values (parameters at 1), constrained DOFs
        dropped.
    """
    geo = _geometry(model, "an element matrix")
    if element_id not in geo.elements:
        raise EffectError(f"the model has no element {element_id}")
    el = geo.elements[element_id]
    stiffness, mass = el.terms(geo.coords(el.nodes))
    terms = stiffness if which == "stiffness" else mass
    wanted = None if props is None else set(props)
    n_e = len(el.nodes) * len(el.dofs)
    total = np.zeros((n_e, n_e))
    for term in terms:
        if wanted is None or wanted & set(term.props):
            total += term.matrix
    pairs = [(n, lab) for n in el.nodes for lab in el.dofs]
    return _scatter(model, pairs, total)


def node_dof_matrix(model: ParametricModel, node: int, labels: Sequence[str],
                    value: float = 1.0) -> sp.csr_matrix:
    """``value`` on the diagonal at the given DOFs of one node, shape (n_dof, n_dof)."""
    idx = []
    for lab in labels:
        i = _free_index(model, node, lab)
        if i is not None:
            idx.append(i)
    if not idx:
        raise EffectError(f"{place(model, node)} has no free DOF among {list(labels)}")
    n = model.n_dof
    return sp.csr_matrix((np.full(len(idx), float(value)), (idx, idx)), shape=(n, n))


def translations(model: ParametricModel, node: int) -> list[str]:
    """The free translational DOF labels of a node (``ux uy uz`` when all are free)."""
    out = []
    if int(node) < 0:  # a release pseudo node: relative coordinates, not a place
        return out
    for lab in DOF_LABELS[:3]:
        try:
            if _free_index(model, node, lab) is not None:
                out.append(lab)
        except EffectError:
            continue
    return out


def _real(model: ParametricModel) -> np.ndarray:
    """Mask of the DOFs of real nodes (not release coordinates)."""
    return model.dofs.nodes() >= 0


def total_mass(model: ParametricModel, p: np.ndarray | None = None) -> float:
    """Total mass: the mean over x, y, z of e_dᵀ M e_d (e_d a rigid translation)."""
    M = model.mass(p)
    labels = np.array(model.dofs.labels())
    real = _real(model)
    values = []
    for lab in DOF_LABELS[:3]:
        e = ((labels == lab) & real).astype(float)
        if e.any():
            values.append(float(e @ (M @ e)))
    return float(np.mean(values)) if values else float(M.diagonal().sum())


def local_mass(model: ParametricModel, node: int, p: np.ndarray | None = None) -> float:
    """Mass attached to a node: row sum of M at its x DOF over all x DOFs (lumped view)."""
    labs = translations(model, node)
    if not labs:
        return float("nan")
    M = model.mass(p).tocsr()
    labels = np.array(model.dofs.labels())
    lab = labs[0]
    e = ((labels == lab) & _real(model)).astype(float)
    return float((M[model.dofs.index(node, lab)] @ e)[0])


def _elements_at(geo, node: int) -> list:
    return [e for e in geo.elements.values() if node in e.nodes]


def _has_stiffness(el, geo) -> bool:
    stiffness, _ = el.terms(geo.coords(el.nodes))
    return bool(stiffness)


def _is_joint(el) -> bool:
    return isinstance(el, (Spring6, ScalarSpring)) and len(el.nodes) == 2


def _is_member(el) -> bool:
    """A two-node beam (a frame member whose end can be semi-rigid).

    Not a bar: an axial spring in series with a truss bar is a loss of its
    stiffness (``stiffness_loss``), not a different effect.
    """
    return len(el.nodes) == 2 and not _is_joint(el) and el.kind in ("beam3d", "beam2d")


# ------------------------------------------------------- release machinery
def _member_axes(el, geo) -> np.ndarray:
    """Rows: the element axes x, y, z in global coordinates (global axes for a 2-D beam)."""
    xyz = geo.coords(el.nodes)
    if el.kind == "beam3d":
        from .fem.elements.beam3d import beam_axes

        return beam_axes(xyz, np.asarray(el.v, dtype=float))
    x = xyz[1] - xyz[0]
    x = x / np.linalg.norm(x)
    if el.kind == "bar":
        helper = np.eye(3)[int(np.argmin(np.abs(x)))]
        z = np.cross(x, helper)
        z /= np.linalg.norm(z)
        return np.vstack([x, np.cross(z, x), z])
    return np.eye(3)


def _member_terms(el, geo, model: ParametricModel, fixed: Mapping[str, float]):
    """The member's stiffness and mass terms keyed by the model's parameter indices.

    Returns ``(k_terms, m_terms)``, each ``{key: matrix (n_e, n_e)}`` with the
    coefficients of parameters the model holds fixed folded in.
    """
    stiffness, mass = el.terms(geo.coords(el.nodes))
    owner: dict[str, object] = {}
    for spec in getattr(geo, "parameters", ()):
        try:
            targets = geo._targets(spec)
        except Exception:  # noqa: BLE001 - a spec naming nothing here is irrelevant
            continue
        if el.id in targets:
            for prop in spec.props():
                owner.setdefault(prop, spec)
    names = model.names

    def keyed(terms):
        out: dict[tuple[int, ...], np.ndarray] = {}
        for term in terms:
            coef, key = 1.0, set()
            for prop in term.props:
                spec = owner.get(prop)
                if spec is None:
                    continue
                if spec.name in names:
                    key.add(names.index(spec.name))
                else:
                    coef *= float(fixed.get(spec.name, spec.initial))
            k = tuple(sorted(key))
            mat = coef * np.asarray(term.matrix, dtype=float)
            out[k] = out[k] + mat if k in out else mat
        return out

    return keyed(stiffness), keyed(mass)


def _slots(el, end: int, rotational: bool) -> list[int]:
    """Element DOF positions of the end's rotations (or translations), in x, y, z order."""
    labs = el.dofs
    base = end * len(labs)
    want = ("rx", "ry", "rz") if rotational else ("ux", "uy", "uz")
    return [base + labs.index(w) if w in labs else -1 for w in want]


def _end_matrices(model: ParametricModel, el, geo, end: int, components: str,
                  cache: dict | None = None):
    """Nominal K_e, M_e, the element-to-model index map and C_e of one member-end release.

    Returns ``(Ke, Me, idx, C, dirs, k_ref, labels)`` or raises EffectError.
    """
    key = el.id
    if cache is not None and key in cache:
        Ke, Me, idx = cache[key]
    else:
        stiffness, mass = el.terms(geo.coords(el.nodes))
        n_e = len(el.nodes) * len(el.dofs)
        Ke = sum((t.matrix for t in stiffness), np.zeros((n_e, n_e)))
        Me = sum((t.matrix for t in mass), np.zeros((n_e, n_e)))
        pairs = [(n, lab) for n in el.nodes for lab in el.dofs]
        idx = np.array([-1 if (i := _free_index(model, n, lab)) is None else i
                        for n, lab in pairs])
        if cache is not None:
            cache[key] = (Ke, Me, idx)
    axes = _member_axes(el, geo)
    dirs, labels, cols = [], [], []
    for comp in components:
        c = int(comp)
        rotational = c >= 4
        axis = (c - 1) % 3
        slots = _slots(el, end, rotational)
        d = axes[axis]
        col = np.zeros(Ke.shape[0])
        for s, dv in zip(slots, d):
            if s >= 0:
                col[s] = dv
        if not np.any(col):
            continue
        kr = float(col @ Ke @ col)
        if not kr > 1e-12 * max(1.0, float(np.abs(Ke).max())):
            continue  # the member has no stiffness in that direction (a bar's shear)
        dirs.append((rotational, tuple(float(v) for v in d)))
        labels.append(("r" if rotational else "u") + _AXIS[axis])
        cols.append(col)
    if not cols:
        raise EffectError(f"member {el.id} has no stiffness in components {components}")
    C = np.column_stack(cols)
    k_ref = tuple(float(C[:, j] @ Ke @ C[:, j]) for j in range(C.shape[1]))
    return Ke, Me, idx, C, tuple(dirs), k_ref, tuple(labels)


def _grid_keeps_mass(model: ParametricModel, el, end: int, C: np.ndarray, Me: np.ndarray,
                     idx: np.ndarray, Mdiag: np.ndarray) -> bool:
    """Whether the grid keeps mass in every released direction once the member is released.

    A released direction with no other mass at the grid (a free member end
    with nothing else attached) would leave the grid's mass to the member's
    own end; that is refused.  A direction that is massless in the model
    already (NASTRAN's lumped CBAR mass has no rotary inertia) stays massless
    at both ends of the spring, which the eigen-solutions handle by static
    condensation (:mod:`bayesupdate.modal.massless`); it is offered.  A
    constrained grid component is fine (the release is then a spring to
    ground).
    """
    for j in range(C.shape[1]):
        col = C[:, j]
        slots = np.flatnonzero(col)
        rows = idx[slots]
        if np.all(rows < 0):
            continue  # constrained: a spring to ground
        if np.any(rows < 0):
            return False  # partly constrained direction: not offered
        d = col[slots]
        grid = float(d @ (Mdiag[rows] * d))
        own = float(d @ (np.diag(Me)[slots] * d))
        if grid == 0.0 and own == 0.0:
            continue  # massless in the model already
        if not grid - own > 1e-9 * max(grid, 1e-300):
            return False
    return True


def _release_end(model: ParametricModel, el, geo, grid: int, components: str, cache, Mdiag):
    end = list(el.nodes).index(grid)
    Ke, Me, idx, C, dirs, k_ref, labels = _end_matrices(model, el, geo, end, components, cache)
    if any((-(2 * el.id + end + 1), lab) in model.dofs._index for lab in labels):  # type: ignore
        raise EffectError(f"the end of member {el.id} at GRID {grid} is already released")
    if not _grid_keeps_mass(model, el, end, C, Me, idx, Mdiag):
        raise EffectError(f"GRID {grid} keeps no mass once member {el.id} is released")
    return ReleaseEnd(int(el.id), int(grid), end, dirs, k_ref, labels), (Ke, Me, idx, C)


def _screen_matrices(n: int, parts) -> tuple[sp.csr_matrix, sp.csr_matrix, tuple]:
    """K and M linearized in the compliance q at rigid: −BᵀWB, −(PWB + BᵀWPᵀ); the blocks."""
    dK = sp.csr_matrix((n, n))
    dM = sp.csr_matrix((n, n))
    blocks = []
    for end, (Ke, Me, idx, C) in parts:
        keep = idx >= 0
        rows = idx[keep]
        w = 1.0 / np.asarray(end.k_ref)
        B = (C.T @ Ke)[:, keep]                # r × n_keep
        P = (Me @ C)[keep, :]                  # n_keep × r
        kb = -(B.T * w) @ B
        mb = -((P * w) @ B)
        mb = mb + mb.T
        shape = (n, n)
        rr = np.repeat(rows, rows.size)
        cc = np.tile(rows, rows.size)
        dK = dK + sp.csr_matrix((kb.ravel(), (rr, cc)), shape=shape)
        dM = dM + sp.csr_matrix((mb.ravel(), (rr, cc)), shape=shape)
        blocks.append((rows, B, C.T @ Ke @ C, np.asarray(end.k_ref), P, C.T @ Me @ C))
    return dK.tocsr(), dM.tocsr(), tuple(blocks)


def _padded(mat: sp.csr_matrix, n_new: int) -> sp.csr_matrix:
    coo = sp.coo_matrix(mat)
    return sp.csr_matrix((coo.data, (coo.row, coo.col)), shape=(n_new, n_new))


def _extend(model: ParametricModel, cand: Candidate) -> ParametricModel:
    """The model with the candidate's member ends released (module docstring), exactly."""
    geo = _geometry(model, "a released joint")
    rel = cand.release
    n = model.n_dof
    ends, blocks = [], []
    Mdiag = model.mass().diagonal()
    for e in rel.ends:
        el = geo.elements[e.element]
        end, mats = _release_end(model, el, geo, e.grid, rel.components, None, Mdiag)
        ends.append(end)
        blocks.append((el, mats))
    r_total = sum(len(e.labels) for e in ends)
    n_new = n + r_total
    free = model.dofs.free + tuple((e.pseudo, lab) for e in ends for lab in e.labels)
    dofs = DofMap(free, model.dofs.constrained, dict(model.dofs.dependent))
    k_terms = {key: _padded(m, n_new) for key, m in model.stiffness_terms.items()}
    m_terms = {key: _padded(m, n_new) for key, m in model.mass_terms.items()}
    j_new = model.n_params
    spring_rows, spring_vals = [], []
    offset = n
    for e, (el, (_ke, _me, idx, C)) in zip(ends, blocks):
        r = C.shape[1]
        cols = np.arange(offset, offset + r)
        keep = idx >= 0
        rows = idx[keep]
        kt, mt = _member_terms(el, geo, model, cand.fixed)
        for terms, store in ((kt, k_terms), (mt, m_terms)):
            for key, mat in terms.items():
                cross = (mat @ C)[keep, :]          # n_keep × r
                blk = C.T @ mat @ C                 # r × r
                rr = np.concatenate([np.repeat(rows, r), np.tile(cols, rows.size),
                                     np.repeat(cols, r)])
                cc = np.concatenate([np.tile(cols, rows.size), np.repeat(rows, r),
                                     np.tile(cols, r)])
                vals = np.concatenate([cross.ravel(), cross.ravel(), blk.ravel()])
                add = sp.csr_matrix((vals, (rr, cc)), shape=(n_new, n_new))
                store[key] = store[key] + add if key in store else add
        spring_rows += cols.tolist()
        spring_vals += list(e.k_ref)
        offset += r
    spring = sp.csr_matrix((spring_vals, (spring_rows, spring_rows)), shape=(n_new, n_new))
    k_terms[(j_new,)] = spring
    return ParametricModel(dofs, model.parameters + (cand.parameter(),), k_terms, m_terms,
                           model.name, model.geometry, model.element_dofs)


def _groups_text(geo, node: int) -> str:
    groups = sorted({e.group or e.kind for e in _elements_at(geo, node)})
    return ", ".join(groups)


_COMPONENT_WORDS = {
    "456": "all rotations", "4": "torsion (rotation about its axis)",
    "5": "bending about its element y axis", "6": "bending about its element z axis",
    "123": "all translations",
}


def _global_hint(el, geo, components: str) -> str:
    """For an axis-aligned member: the global direction of a single released axis."""
    if len(components) != 1:
        return ""
    axes = _member_axes(el, geo)
    d = axes[(int(components) - 1) % 3]
    k = int(np.argmax(np.abs(d)))
    if abs(abs(d[k]) - 1.0) < 1e-9:
        return f", global {'r' if int(components) >= 4 else 'u'}{_AXIS[k]}"
    return ""


# --------------------------------------------------------------------- kinds
class JointSpring(EffectKind):
    """A connection is more compliant than modelled (see the module docstring)."""

    name = "joint_spring"

    def candidates(self, model: ParametricModel, locations: Locations) -> list[Candidate]:
        """Candidates of this kind at the locations (see :meth:`EffectKind.candidates`)."""
        if model.geometry is None or not hasattr(model.geometry, "elements"):
            return []
        geo = model.geometry
        out: list[Candidate] = []
        seen: set[tuple] = set()
        cache: dict = {}
        Mdiag = None
        at: dict[int, list] = {}
        for el in geo.elements.values():
            for nd in el.nodes:
                at.setdefault(nd, []).append(el)
        for node in dict.fromkeys(locations.nodes):
            if node not in geo.nodes:
                continue
            els = at.get(node, [])
            for el in els:
                if _is_joint(el):
                    out += self._spring(model, geo, node, el, seen)
            members = [e for e in els if _is_member(e)]
            if not members:
                continue
            if Mdiag is None:
                Mdiag = model.mass().diagonal()
            out += self._releases(model, geo, node, members, cache, Mdiag, locations.fixed)
        return out

    def _spring(self, model, geo, node, el, seen) -> list[Candidate]:
        out = []
        if isinstance(el, ScalarSpring):
            rates = [("k", el.label)]
        else:
            rates = [(r, DOF_LABELS[SPRING_RATES.index(r)]) for r in SPRING_RATES
                     if el.props.get(r, 0.0) > 0]
        other = [n for n in el.nodes if n != node][0]
        for prop, label in rates:
            if (el.id, label) in seen:
                continue
            try:
                dK = element_matrix(model, el.id, (prop,))
            except EffectError:
                continue
            if dK.nnz == 0:
                continue
            seen.add((el.id, label))
            axis = _AXIS[DOF_LABELS.index(label) % 3]
            what = "rotational" if label.startswith("r") else "translational"
            prep = "about" if label.startswith("r") else "along"
            axes_note = ""
            if isinstance(el, Spring6) and not np.allclose(el.axes, np.eye(3)):
                vec = el.axes[DOF_LABELS.index(label) % 3]
                axes_note = f", joint axis {axis} = global ({', '.join(f'{v:.3g}' for v in vec)})"
            desc = (f"a {what} joint spring {prep} {axis} at node {node} is missing (joint "
                    f"stiffness {prop} of element {el.id} between nodes {node} and {other} "
                    f"reduced{axes_note})")
            out.append(Candidate(
                kind=self.name, name=f"joint_spring:e{el.id}:{label}", description=desc,
                dK=dK, dM=None, initial=1.0, prior_std=JOINT_PRIOR_COV, zero=1.0,
                node=int(node), element=int(el.id), dof=label, nodes=tuple(el.nodes),
                reference=float(el.props.get(prop, np.nan)), lower=0.0, upper=1.0,
                dofs=model.dofs))
        return out

    def _releases(self, model, geo, node, members, cache, Mdiag, fixed) -> list[Candidate]:
        out = []
        n = model.n_dof
        for el in members:
            sets = [s for s in RELEASE_SETS if el.kind == "beam3d" or s in ("123", "6")]
            for comps in sets:
                try:
                    end, mats = _release_end(model, el, geo, node, comps, cache, Mdiag)
                except EffectError:
                    continue
                if comps != "456" and comps != "123" and len(end.labels) != 1:
                    continue
                dK, dM, blocks = _screen_matrices(n, [(end, mats)])
                words = _COMPONENT_WORDS.get(comps, comps)
                hint = _global_hint(el, geo, comps)
                desc = (f"a semi-rigid joint: the end of {el.kind} member {el.id} at GRID "
                        f"{node} is released in {words} (components {comps} in element axes"
                        f"{hint}) into a spring")
                out.append(Candidate(
                    kind=self.name, name=f"joint_spring:e{el.id}@{node}:{comps}",
                    description=desc, dK=dK, dM=dM, initial=0.0, prior_std=1.0, zero=0.0,
                    quantity="fixity factor", node=int(node), element=int(el.id), dof=comps,
                    nodes=(int(node),), reference=float(np.mean(end.k_ref)), lower=0.0,
                    upper=math.inf, release=Release((end,), comps, int(node)), dofs=model.dofs,
                    fixed=dict(fixed), parts=blocks, share_unit=1.0))
        if len(members) >= 3:
            out += self._whole(model, geo, node, members, cache, Mdiag, fixed)
        return out

    def _whole(self, model, geo, node, members, cache, Mdiag, fixed) -> list[Candidate]:
        out = []
        n = model.n_dof
        for comps in ("456", "123"):
            parts = []
            for el in members:
                try:
                    parts.append(_release_end(model, el, geo, node, comps, cache, Mdiag))
                except EffectError:
                    continue
            if len(parts) < 2:
                continue
            # the stiffest member carries the grid; the others are released relative to it
            parts.sort(key=lambda t: (-float(np.sum(t[0].k_ref)), t[0].element))
            free_parts = parts[1:]
            kept = parts[0][0].element
            dK, dM, blocks = _screen_matrices(n, free_parts)
            ids = ", ".join(str(p[0].element) for p in free_parts)
            desc = (f"a semi-rigid joint at GRID {node}: members {ids} are released in "
                    f"{_COMPONENT_WORDS[comps]} relative to member {kept} (the whole joint)")
            out.append(Candidate(
                kind=self.name, name=f"joint_spring:{node}:{comps}", description=desc,
                dK=dK, dM=dM, initial=0.0, prior_std=1.0, zero=0.0, quantity="fixity factor",
                node=int(node), element=None, dof=comps, nodes=(int(node),),
                reference=float(np.mean([k for p in free_parts for k in p[0].k_ref])),
                lower=0.0, upper=math.inf,
                release=Release(tuple(p[0] for p in free_parts), comps, int(node)),
                dofs=model.dofs, fixed=dict(fixed), parts=blocks, share_unit=1.0))
        return out


class AddedMass(EffectKind):
    """An unmodelled point mass at a node (translations)."""

    name = "added_mass"

    def candidates(self, model: ParametricModel, locations: Locations) -> list[Candidate]:
        """Candidates of this kind at the locations (see :meth:`EffectKind.candidates`)."""
        if not locations.nodes:
            return []
        m_s = MASS_FRACTION * total_mass(model)
        out = []
        for node in dict.fromkeys(locations.nodes):
            labs = translations(model, node)
            if not labs:
                continue
            dM = node_dof_matrix(model, node, labs, m_s)
            where = place(model, node)
            comps = "".join(str(DOF_LABELS.index(lab) + 1) for lab in labs)
            desc = (f"an unmodelled mass at {where}" + (f" (components {comps})"
                                                        if model.geometry is not None else ""))
            out.append(Candidate(
                kind=self.name, name=f"added_mass:{node}",
                description=desc, dK=None, dM=dM,
                initial=ADDITIVE_START, prior_std=1.0, zero=0.0, scale=m_s, quantity="mass",
                node=int(node), nodes=(int(node),), reference=local_mass(model, node),
                dofs=model.dofs))
        return out


class SupportSpring(EffectKind):
    """A spring to ground on one DOF of a node."""

    name = "support_spring"

    def candidates(self, model: ParametricModel, locations: Locations) -> list[Candidate]:
        """Candidates of this kind at the locations (see :meth:`EffectKind.candidates`)."""
        if not locations.nodes:
            return []
        diag = model.stiffness().diagonal()
        geo = model.geometry is not None
        out = []
        for node in dict.fromkeys(locations.nodes):
            if int(node) < 0:
                continue
            for lab in DOF_LABELS:
                try:
                    i = _free_index(model, node, lab)
                except EffectError:
                    continue
                if i is None or diag[i] <= 0:
                    continue
                k_s = SUPPORT_FRACTION * float(diag[i])
                comp = f" (component {DOF_LABELS.index(lab) + 1})" if geo else ""
                where = (f"in {lab}{comp} at {place(model, node)}" if geo
                         else f"at {place(model, node)}")
                out.append(Candidate(
                    kind=self.name, name=f"support_spring:{node}:{lab}",
                    description=f"a support spring {where}",
                    dK=node_dof_matrix(model, node, (lab,), k_s), dM=None,
                    initial=ADDITIVE_START, prior_std=1.0, zero=0.0, scale=k_s,
                    quantity="stiffness", node=int(node), dof=lab, nodes=(int(node),),
                    reference=float(diag[i]), dofs=model.dofs,
                    share_unit=1.0 / SUPPORT_FRACTION))
        return out


class StiffnessLoss(EffectKind):
    """A local stiffness loss of one element (not a two-node joint spring)."""

    name = "stiffness_loss"

    def candidates(self, model: ParametricModel, locations: Locations) -> list[Candidate]:
        """Candidates of this kind at the locations (see :meth:`EffectKind.candidates`)."""
        if model.geometry is None or not hasattr(model.geometry, "elements"):
            return []
        geo = model.geometry
        ids = list(locations.elements)
        wanted = set(locations.nodes)
        if wanted:
            ids += [e.id for e in geo.elements.values() if wanted & set(e.nodes)]
        out = []
        for eid in dict.fromkeys(ids):
            el = geo.elements.get(eid)
            if el is None or _is_joint(el) or not _has_stiffness(el, geo):
                continue
            try:
                dK = element_matrix(model, eid)
            except EffectError:
                continue
            if dK.nnz == 0:
                continue
            where = " to ".join(str(n) for n in el.nodes)
            group = f" ({el.group})" if el.group else ""
            out.append(Candidate(
                kind=self.name, name=f"stiffness_loss:e{eid}",
                description=f"a local stiffness loss of {el.kind} element {eid}{group} at GRIDs "
                            f"{where}", dK=dK, dM=None, initial=1.0,
                prior_std=LOSS_PRIOR_COV, zero=1.0, element=int(eid), nodes=tuple(el.nodes),
                lower=0.0, upper=1.0, dofs=model.dofs))
        return out


class MissingElement(EffectKind):
    """A member the model lacks between two nearby unconnected nodes."""

    name = "missing_element"

    def candidates(self, model: ParametricModel, locations: Locations) -> list[Candidate]:
        """Candidates of this kind at the locations (see :meth:`EffectKind.candidates`)."""
        if model.geometry is None or not locations.nodes or not hasattr(
                model.geometry, "elements"):
            return []
        geo = model.geometry
        lengths, ea = [], []
        connected: set[frozenset] = set()
        beams = []
        for el in geo.elements.values():
            if len(el.nodes) == 2:
                connected.add(frozenset(el.nodes))
                d = float(np.linalg.norm(geo.nodes[el.nodes[1]] - geo.nodes[el.nodes[0]]))
                if d > 0:
                    lengths.append(d)
                    if el.kind == "beam3d":
                        beams.append(el)
            if "E" in el.props and "A" in el.props:
                ea.append(el.props["E"] * el.props["A"])
        if not lengths or not ea:
            return []
        radius = MISSING_RADIUS * float(np.median(lengths))
        ea_s = float(np.median(ea))
        ids = np.array(sorted(geo.nodes))
        xyz = np.array([geo.nodes[n] for n in ids])
        tol = 1e-9 * max(1.0, float(np.abs(xyz).max()))
        out: list[Candidate] = []
        seen: set[frozenset] = set()
        for a in dict.fromkeys(locations.nodes):
            if a not in geo.nodes:
                continue
            dist = np.linalg.norm(xyz - geo.nodes[a], axis=1)
            for b, d in zip(ids.tolist(), dist):
                pair = frozenset((a, b))
                if d <= tol or d > radius or pair in connected or pair in seen:
                    continue
                cand = (self._beam(model, geo, a, b, d, beams) if beams
                        else self._bar(model, geo, a, b, d, ea_s))
                if cand is not None:
                    seen.add(pair)
                    out.append(cand)
        return out

    def _beam(self, model, geo, a, b, length, beams) -> Candidate | None:
        """A beam of the section of the most nearly parallel member (its share p of it)."""
        from .fem.elements import Beam3D

        e = (geo.nodes[b] - geo.nodes[a]) / length
        best = max(beams, key=lambda el: (abs(float(np.dot(
            (geo.nodes[el.nodes[1]] - geo.nodes[el.nodes[0]])
            / np.linalg.norm(geo.nodes[el.nodes[1]] - geo.nodes[el.nodes[0]]), e))), -el.id))
        v = np.asarray(best.v, dtype=float)
        if np.linalg.norm(np.cross(e, v)) < 1e-6 * np.linalg.norm(v):
            v = np.eye(3)[int(np.argmin(np.abs(e)))]
        lo, hi = sorted((int(a), int(b)))
        try:
            tmp = Beam3D(-1, (lo, hi), dict(best.props), v=tuple(v),
                         lumped=getattr(best, "lumped", False))
            stiffness, mass = tmp.terms(geo.coords((lo, hi)))
        except Exception:  # noqa: BLE001 - an impossible geometry is no candidate
            return None
        Ke = sum(t.matrix for t in stiffness)
        Me = sum(t.matrix for t in mass) if mass else np.zeros_like(Ke)
        pairs = [(n, lab) for n in (lo, hi) for lab in tmp.dofs]
        try:
            dK, dM = _scatter(model, pairs, Ke), _scatter(model, pairs, Me)
        except EffectError:
            return None
        if dK.nnz == 0:
            return None
        return Candidate(
            kind=self.name, name=f"missing_element:{lo}-{hi}",
            description=(f"a missing member between GRIDs {lo} and {hi} (length {length:.3g}, "
                         f"section of member {best.id})"),
            dK=dK, dM=dM if dM.nnz else None, initial=ADDITIVE_START, prior_std=1.0, zero=0.0,
            scale=1.0, quantity=f"share of member {best.id}'s section", node=int(a),
            nodes=(lo, hi), reference=1.0, dofs=model.dofs)

    def _bar(self, model, geo, a, b, length, ea_s) -> Candidate | None:
        e = (geo.nodes[b] - geo.nodes[a]) / length
        ee = np.outer(e, e)
        block = ea_s / length * np.block([[ee, -ee], [-ee, ee]])
        pairs = [(a, lab) for lab in DOF_LABELS[:3]] + [(b, lab) for lab in DOF_LABELS[:3]]
        try:
            dK = _scatter(model, pairs, block)
        except EffectError:
            return None
        if dK.nnz == 0:
            return None
        lo, hi = sorted((int(a), int(b)))
        return Candidate(
            kind=self.name, name=f"missing_element:{lo}-{hi}",
            description=f"a missing bar between GRIDs {lo} and {hi} (length {length:.3g})",
            dK=dK, dM=None, initial=ADDITIVE_START, prior_std=1.0, zero=0.0, scale=ea_s,
            quantity="EA", node=int(a), nodes=(lo, hi), reference=ea_s, dofs=model.dofs)


for _kind in (JointSpring(), AddedMass(), SupportSpring(), StiffnessLoss(), MissingElement()):
    register_effect(_kind)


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


# ------------------------------------------------------------ hidden effects
_HIDE_SYNTAX = ("joint_spring:NODE|eELEMENT:DIR:FACTOR, added_mass:NODE:MASS, "
                "support_spring:NODE:DIR:K, stiffness_loss:[e]ELEMENT:FACTOR, "
                "missing_element:A-B:EA")
_HIDE_FIELDS = {"joint_spring": 4, "added_mass": 3, "support_spring": 4, "stiffness_loss": 3,
                "missing_element": 3}


def _number(text: str, spec: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"--hide {spec!r}: {what} {text!r} is not a number") from None
    if not np.isfinite(v) or v < 0:
        raise InputError(f"--hide {spec!r}: {what} must be finite and non-negative")
    return v


def _ident(text: str, spec: str, what: str) -> int:
    t = text.strip()
    t = t[1:] if t[:1].lower() == "e" else t
    if not t.lstrip("+-").isdigit():
        raise InputError(f"--hide {spec!r}: {what} {text!r} is not an integer id")
    return int(t)


def _direction(text: str, spec: str) -> str:
    from .fem.dofs import label_index

    try:
        return DOF_LABELS[label_index(text)]
    except InputError:
        raise InputError(f"--hide {spec!r}: unknown direction {text!r}; use one of "
                         f"{', '.join(DOF_LABELS)}") from None


def _hidden_joint(model: ParametricModel, loc: str, label: str, spec: str) -> Candidate:
    geo = model.geometry
    if geo is None or not hasattr(geo, "elements"):
        raise InputError(f"--hide {spec!r}: a joint spring needs a model with elements")
    if loc.strip()[:1].lower() == "e":
        eid = _ident(loc, spec, "element")
        els = [geo.elements[eid]] if eid in geo.elements and _is_joint(geo.elements[eid]) else []
    else:
        node = _ident(loc, spec, "node")
        els = [e for e in _elements_at(geo, node) if _is_joint(e)]
    cands = [c for e in els for c in JointSpring()._spring(model, geo, e.nodes[0], e, set())
             if c.dof == label]
    if len(cands) != 1:
        what = "no" if not cands else f"{len(cands)} ({', '.join(c.name for c in cands)}:)"
        raise InputError(f"--hide {spec!r}: {what} two-node joint spring with a {label} rate "
                         f"at {loc}")
    return cands[0]


def parse_hide(text: str, model: ParametricModel) -> tuple[sp.csr_matrix | None,
                                                        sp.csr_matrix | None, str]:
    """Build a hidden effect from ``KIND:LOCATION:VALUE`` for ``simulate``.

    Syntax (ids are the model's GRID and element ids — on a matrix case,
    without geometry, NODE is a 0-based DOF index and the effect acts on that
    DOF only; DIR is one of
    ``ux uy uz rx ry rz``, or an alias such as ``x``, ``tz`` or NASTRAN 1..6):

    ``joint_spring:NODE:DIR:FACTOR`` or ``joint_spring:eELEMENT:DIR:FACTOR``
        The DIR rate (in the joint's axes) of the two-node joint spring at NODE
        (or of the spring ELEMENT) becomes FACTOR × nominal (FACTOR ≥ 0):
        extra K = (FACTOR − 1) × that rate's nominal term.  E.g.
        ``joint_spring:1002:rz:0.1``; a node in two joints is ambiguous (use
        ``eELEMENT``).
    ``added_mass:NODE:MASS``
        MASS (model mass units, ≥ 0) on the free ux, uy, uz of NODE: extra M.
        E.g. ``added_mass:1006:1e-4``.
    ``support_spring:NODE:DIR:K``
        A spring of rate K (≥ 0) from DOF DIR of NODE to ground: extra K.
        E.g. ``support_spring:1005:uz:100``.
    ``stiffness_loss:ELEMENT:FACTOR`` (ELEMENT may be written ``eELEMENT``)
        The element's stiffness becomes FACTOR × nominal: extra K =
        (FACTOR − 1) K_e.
    ``missing_element:A-B:EA``
        A bar of axial stiffness EA (≥ 0) between nodes A and B: extra K.

    Parameters
    ----------
    text : str
    model : ParametricModel
        The truth model at nominal values (its geometry for element kinds).

    Returns
    -------
    extra_stiffness, extra_mass : csr_matrix (n_dof, n_dof) or None
        For :func:`bayesupdate.testdata.simulate`; add them up for several effects.
    description : str
        The hidden effect in words.

    Raises
    ------
    InputError
        On a malformed field, an unknown kind, id or direction.
    """
    spec = str(text).strip()
    parts = [x.strip() for x in spec.split(":")]
    kind = parts[0].lower()
    if kind not in _HIDE_FIELDS:
        raise InputError(f"--hide {spec!r}: unknown kind {parts[0]!r}; use {_HIDE_SYNTAX}")
    if len(parts) != _HIDE_FIELDS[kind]:
        raise InputError(f"--hide {spec!r}: expected {_HIDE_FIELDS[kind]} fields separated by "
                         f"':' ({_HIDE_SYNTAX})")
    try:
        if kind == "joint_spring":
            label = _direction(parts[2], spec)
            c = _hidden_joint(model, parts[1], label, spec)
            f = _number(parts[3], spec, "FACTOR")
            return ((f - 1.0) * c.dK).tocsr(), None, (
                f"the {label} rate of joint spring {c.element} (nodes {c.nodes[0]}-"
                f"{c.nodes[1]}) at {f:g} × nominal")
        if kind == "added_mass":
            node = _ident(parts[1], spec, "node")
            m = _number(parts[2], spec, "MASS")
            labs = translations(model, node)
            if not labs:
                raise InputError(f"--hide {spec!r}: {place(model, node)} has no free translational "
                                 "DOF")
            if model.geometry is None:
                where = f"DOF {node}"
            else:
                comps = ", ".join(str(DOF_LABELS.index(lab) + 1) for lab in labs)
                where = f"GRID {node} (components {comps})"
            return None, node_dof_matrix(model, node, labs, m), f"a mass of {m:g} at {where}"
        if kind == "support_spring":
            node = _ident(parts[1], spec, "node")
            label = _direction(parts[2], spec)
            k = _number(parts[3], spec, "K")
            where = (f"DOF {node}" if model.geometry is None else
                     f"GRID {node} component {DOF_LABELS.index(label) + 1} ({label})")
            return node_dof_matrix(model, node, (label,), k), None, (
                f"a support spring of {k:g} at {where}")
        if kind == "stiffness_loss":
            eid = _ident(parts[1], spec, "element")
            f = _number(parts[2], spec, "FACTOR")
            return ((f - 1.0) * element_matrix(model, eid)).tocsr(), None, (
                f"the stiffness of element {eid} at {f:g} × nominal")
        a_txt, sep, b_txt = parts[1].partition("-")
        if not sep:
            raise InputError(f"--hide {spec!r}: the LOCATION of a missing element is A-B")
        a, b = _ident(a_txt, spec, "node"), _ident(b_txt, spec, "node")
        ea = _number(parts[2], spec, "EA")
        geo = _geometry(model, "a missing element")
        if a not in geo.nodes or b not in geo.nodes or a == b:
            raise InputError(f"--hide {spec!r}: nodes {a} and {b} must be two distinct nodes")
        length = float(np.linalg.norm(geo.nodes[b] - geo.nodes[a]))
        cand = MissingElement()._bar(model, geo, a, b, length, 1.0) if length > 0 else None
        if cand is None:
            raise InputError(f"--hide {spec!r}: no bar can join nodes {a} and {b}")
        return (ea * cand.dK).tocsr(), None, f"a bar of EA {ea:g} between nodes {a} and {b}"
    except EffectError as exc:
        raise InputError(f"--hide {spec!r}: {exc}") from None
