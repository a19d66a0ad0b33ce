"""The matrices of candidate effects: element and node matrices, member-end releases.

The building blocks of the effect kinds (:mod:`.kinds`) and of the hidden effects
of ``simulate --hide`` (:mod:`.hide`); the kinds and their candidates are described
in :mod:`.effects`.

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
``effects.Locations.fixed`` (default its initial value).  Other candidates already
added on the released member (a stiffness loss of it) keep acting on its
rigid connection: a documented approximation.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..fem.dofs import DOF_LABELS, DofMap
from ..fem.elements import Spring6
from ..fem.elements.spring import ScalarSpring
from ..fem.parametric import ParametricModel

if TYPE_CHECKING:
    from .effects import Candidate

__all__ = ["EffectError", "Release", "ReleaseEnd", "element_matrix", "local_mass",
           "node_dof_matrix", "place", "pseudo_owner", "total_mass", "translations"]


AXIS_NAMES = ("x", "y", "z")


class EffectError(InputError):
    """A candidate effect that cannot be built (one clear message)."""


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


# ------------------------------------------------------------------ matrices
def require_geometry(model: ParametricModel, what: str):
    geo = model.geometry
    if geo is None or not hasattr(geo, "elements"):
        raise EffectError(f"{what} needs the model's elements; this model has no geometry "
                          "(a matrix case): use added_mass or support_spring")
    return geo


def free_index(model: ParametricModel, node: int, label: str) -> int | None:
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


def scatter(model: ParametricModel, pairs: Sequence[tuple[int, str]],
             mat: np.ndarray) -> sp.csr_matrix:
    """A small matrix on (node, label) pairs placed in the model's free DOFs."""
    idx = [free_index(model, n, lab) for n, lab in pairs]
    keep = [k for k, i in enumerate(idx) if i is not None]
    rows = np.array([idx[k] for k in keep], dtype=int)
    sub = np.asarray(mat, dtype=float)[np.ix_(keep, keep)]
    n = model.n_dof
    out = sp.coo_matrix((sub.ravel(), (np.repeat(rows, rows.size), np.tile(rows, rows.size))),
                        shape=(n, n)).tocsr()
    out.sum_duplicates()
    out.eliminate_zeros()
    return out


def remap_dofs(mat: sp.csr_matrix | None, src: DofMap | None, dst: DofMap) -> sp.csr_matrix | None:
    """``mat`` written on the DOF map ``src`` placed on ``dst`` by (node, label)."""
    if mat is None or src is None or src is dst or src.free == dst.free:
        if mat is not None and mat.shape != (dst.n_dof, dst.n_dof):
            raise EffectError(f"a candidate matrix of shape {mat.shape} does not fit a model "
                              f"of {dst.n_dof} DOFs")
        return mat
    coo = sp.coo_matrix(mat)
    used = np.unique(np.concatenate([coo.row, coo.col]))
    new = np.full(src.n_dof, -1)
    for k in used.tolist():
        j = dst.find(src.free[k])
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
    geo = require_geometry(model, "an element matrix")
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
    return scatter(model, pairs, total)


def node_dof_matrix(model: ParametricModel, node: int, labels: Sequence[str],
                    value: float = 1.0) -> sp.csr_matrix:
    """``value`` on the diagonal at the given DOFs of one node, shape (n_dof, n_dof)."""
    idx = []
    for lab in labels:
        i = free_index(model, node, lab)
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
            if free_index(model, node, lab) is not None:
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


def elements_at(geo, node: int) -> list:
    return [e for e in geo.elements.values() if node in e.nodes]


def has_stiffness(el, geo) -> bool:
    stiffness, _ = el.terms(geo.coords(el.nodes))
    return bool(stiffness)


def is_joint(el) -> bool:
    return isinstance(el, (Spring6, ScalarSpring)) and len(el.nodes) == 2


def is_member(el) -> bool:
    """A two-node beam (a frame member whose end can be semi-rigid).

    Not a bar: an axial spring in series with a truss bar is a loss of its
    stiffness (``stiffness_loss``), not a different effect.
    """
    return len(el.nodes) == 2 and not is_joint(el) and el.kind in ("beam3d", "beam2d")


# ------------------------------------------------------- release machinery
def _member_axes(el, geo) -> np.ndarray:
    """Rows: the element axes x, y, z in global coordinates (global axes for a 2-D beam)."""
    xyz = geo.coords(el.nodes)
    if el.kind == "beam3d":
        from ..fem.elements.beam3d import beam_axes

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
            targets = geo.targets(spec)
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
        idx = np.array([-1 if (i := free_index(model, n, lab)) is None else i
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
        labels.append(("r" if rotational else "u") + AXIS_NAMES[axis])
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


def release_end(model: ParametricModel, el, geo, grid: int, components: str, cache, Mdiag):
    end = list(el.nodes).index(grid)
    Ke, Me, idx, C, dirs, k_ref, labels = _end_matrices(model, el, geo, end, components, cache)
    if any(model.dofs.has(-(2 * el.id + end + 1), lab) for lab in labels):
        raise EffectError(f"the end of member {el.id} at GRID {grid} is already released")
    if not _grid_keeps_mass(model, el, end, C, Me, idx, Mdiag):
        raise EffectError(f"GRID {grid} keeps no mass once member {el.id} is released")
    return ReleaseEnd(int(el.id), int(grid), end, dirs, k_ref, labels), (Ke, Me, idx, C)


def screen_matrices(n: int, parts) -> tuple[sp.csr_matrix, sp.csr_matrix, tuple]:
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


def extend_released(model: ParametricModel, cand: Candidate) -> ParametricModel:
    """The model with the candidate's member ends released (module docstring), exactly."""
    geo = require_geometry(model, "a released joint")
    rel = cand.release
    n = model.n_dof
    ends, blocks = [], []
    Mdiag = model.mass().diagonal()
    for e in rel.ends:
        el = geo.elements[e.element]
        end, mats = release_end(model, el, geo, e.grid, rel.components, None, Mdiag)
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


COMPONENT_WORDS = {
    "456": "all rotations", "4": "torsion (rotation about its axis)",
    "5": "bending about its element y axis", "6": "bending about its element z axis",
    "123": "all translations",
}


def global_hint(el, geo, components: str) -> str:
    """For an axis-aligned member: the global direction of a single released axis."""
    if len(components) != 1:
        return ""
    axes = _member_axes(el, geo)
    d = axes[(int(components) - 1) % 3]
    k = int(np.argmax(np.abs(d)))
    if abs(abs(d[k]) - 1.0) < 1e-9:
        return f", global {'r' if int(components) >= 4 else 'u'}{AXIS_NAMES[k]}"
    return ""
