"""Model definition (nodes, elements, constraints, parameters) and sparse assembly.

:class:`Model` is the editable description of a structure; :meth:`Model.assemble`
turns it into a :class:`~bayesupdate.fem.parametric.ParametricModel`.

Parameters are dimensionless multipliers of nominal property values: a
parameter names a property (``E``, ``A``, ``I1``, ``I2``, ``J``, ``rho``,
``nsm``, a spring rate ``k_ux`` ... ``k_rz`` or ``k`` for all six (and the
rate ``k`` of a scalar spring), a lumped
``m`` or inertia ``Ixx``/``Iyy``/``Izz``) and a set of elements (ids, or a
group name).  A parameter on ``E`` scales the shear modulus ``G`` too (a
constant Poisson ratio), as NASTRAN's MAT1 does when G is derived from E.

Constraints: single-point constraints remove DOFs; rigid links (RBE2-like)
eliminate the DOFs of dependent nodes by the transformation
``u_dep = u_ind + theta_ind x (x_dep - x_ind)``, ``theta_dep = theta_ind``
(Cook et al., 4th ed., Sec. 9.3), and linear constraints (an MPC row: one
dependent DOF as a linear combination of others, as RBE3 gives) eliminate one
DOF each; both are applied as ``T^T K T`` to every term.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .dofs import DOF_LABELS, DofMap, ModelError, label_index
from .elements.base import Element
from .parametric import Parameter, ParametricModel

__all__ = ["LinearConstraint", "Model", "ParameterSpec", "RigidLink"]

# Property aliases: a parameter on the key scales every property in the value.
_ALIASES = {
    "E": ("E", "G"),
    # "k" is also the rate of a scalar spring (CELAS), so it keeps its own name.
    "k": ("k", "k_ux", "k_uy", "k_uz", "k_rx", "k_ry", "k_rz"),
    "k_u": ("k_ux", "k_uy", "k_uz"),
    "k_r": ("k_rx", "k_ry", "k_rz"),
    "inertia": ("Ixx", "Iyy", "Izz"),
}


@dataclass(frozen=True)
class ParameterSpec:
    """Where a parameter acts: a property of a set of elements.

    Parameters
    ----------
    prop : str
        The property it multiplies (see the module docstring for aliases).
    elements : tuple of int
        Element ids, or empty to use ``group``.
    group : str
        Element group name (used when ``elements`` is empty).
    name, initial, prior_cov, description
        As in :class:`~bayesupdate.fem.parametric.Parameter`.
    """

    name: str
    prop: str
    elements: tuple[int, ...] = ()
    group: str = ""
    initial: float = 1.0
    prior_cov: float | None = None
    description: str = ""

    def props(self) -> tuple[str, ...]:
        """Property names this parameter scales."""
        return _ALIASES.get(self.prop, (self.prop,))


@dataclass(frozen=True)
class RigidLink:
    """A rigid (RBE2-like) link: dependent nodes follow an independent node."""

    independent: int
    dependents: tuple[int, ...]
    labels: tuple[str, ...] = DOF_LABELS


@dataclass(frozen=True)
class LinearConstraint:
    """A dependent DOF as a linear combination of independent ones (an MPC row).

    ``u(dependent) = sum(coef * u(dof) for dof, coef in terms)``; the dependent
    DOF is eliminated like a rigid link's.
    """

    dependent: tuple[int, str]
    terms: tuple[tuple[tuple[int, str], float], ...]


@dataclass
class Model:
    """An editable finite element model.

    Attributes
    ----------
    nodes : dict of int to ndarray (3,)
        Node coordinates.
    elements : dict of int to Element
        Elements by id.
    spcs : dict of int to set of str
        Constrained DOF labels per node.
    rigid_links : list of RigidLink
    constraints : list of LinearConstraint
    parameters : list of ParameterSpec
    """

    name: str = ""
    nodes: dict[int, np.ndarray] = field(default_factory=dict)
    elements: dict[int, Element] = field(default_factory=dict)
    spcs: dict[int, set[str]] = field(default_factory=dict)
    rigid_links: list[RigidLink] = field(default_factory=list)
    constraints: list[LinearConstraint] = field(default_factory=list)
    parameters: list[ParameterSpec] = field(default_factory=list)

    # -------------------------------------------------------------- building
    def add_node(self, node_id: int, x: float, y: float = 0.0, z: float = 0.0) -> int:
        """Add a node; a duplicate id or a non-finite coordinate is refused."""
        node_id = int(node_id)
        if node_id in self.nodes:
            raise ModelError(f"duplicate node id {node_id}")
        xyz = np.array([x, y, z], dtype=float)
        if not np.all(np.isfinite(xyz)):
            raise ModelError(f"node {node_id} has a non-finite coordinate {xyz.tolist()}")
        self.nodes[node_id] = xyz
        return node_id

    def add(self, element: Element) -> Element:
        """Add an element; its nodes must exist and its id be new."""
        if element.id in self.elements:
            raise ModelError(f"duplicate element id {element.id}")
        for n in element.nodes:
            if n not in self.nodes:
                raise ModelError(f"{element.kind} element {element.id} refers to unknown node {n}")
        element.check(self.coords(element.nodes))  # geometry is checked now, not at assembly
        self.elements[element.id] = element
        return element

    def fix(self, node: int, labels: str | Iterable[str] = "all") -> None:
        """Constrain DOFs of a node (single-point constraint)."""
        if node not in self.nodes:
            raise ModelError(f"constraint on unknown node {node}")
        labs = DOF_LABELS if labels == "all" else labels
        if isinstance(labs, str):
            labs = [labs]
        self.spcs.setdefault(int(node), set()).update(DOF_LABELS[label_index(x)] for x in labs)

    def add_rigid_link(
        self, independent: int, dependents: Sequence[int], labels: Sequence[str] = DOF_LABELS
    ) -> RigidLink:
        """Make ``dependents`` follow ``independent`` rigidly (RBE2)."""
        for n in (independent, *dependents):
            if n not in self.nodes:
                raise ModelError(f"rigid link refers to unknown node {n}")
        if int(independent) in {int(d) for d in dependents}:
            raise ModelError(f"rigid link: node {independent} cannot depend on itself")
        link = RigidLink(int(independent), tuple(int(d) for d in dependents),
                         tuple(DOF_LABELS[label_index(x)] for x in labels))
        self.rigid_links.append(link)
        return link

    def add_constraint(self, dependent: tuple[int, str],
                       terms: Sequence[tuple[tuple[int, str], float]]) -> LinearConstraint:
        """Make DOF ``dependent`` = Σ coef · DOF (an MPC row; RBE3 gives one per component).

        Parameters
        ----------
        dependent : (node, label)
        terms : sequence of ((node, label), coef)
            The independent DOFs (free or constrained, not themselves dependent).
        """
        def key(pair) -> tuple[int, str]:
            node, label = pair
            if int(node) not in self.nodes:
                raise ModelError(f"linear constraint refers to unknown node {node}")
            return int(node), DOF_LABELS[label_index(label)]

        dep = key(dependent)
        rows = tuple((key(pair), float(coef)) for pair, coef in terms)
        if not rows or not all(np.isfinite(c) for _, c in rows):
            raise ModelError(f"linear constraint on DOF {dep[1]} of node {dep[0]}: give finite "
                             "coefficients of at least one independent DOF")
        if any(k == dep for k, _ in rows):
            raise ModelError(f"linear constraint: DOF {dep[1]} of node {dep[0]} cannot depend "
                             "on itself")
        con = LinearConstraint(dep, rows)
        self.constraints.append(con)
        return con

    def add_parameter(
        self,
        name: str,
        prop: str,
        elements: Sequence[int] = (),
        group: str = "",
        initial: float = 1.0,
        prior_cov: float | None = None,
        description: str = "",
    ) -> ParameterSpec:
        """Declare a parameter: ``prop`` of the given elements (or group) times p."""
        if any(q.name == name for q in self.parameters):
            raise ModelError(f"duplicate parameter name {name!r}")
        spec = ParameterSpec(name, prop, tuple(int(e) for e in elements), group, initial,
                             prior_cov, description)
        self.targets(spec)  # raises if it names no element or property
        self.parameters.append(spec)
        return spec

    def coords(self, node_ids: Sequence[int]) -> np.ndarray:
        """Coordinates of nodes, shape ``(len(node_ids), 3)``."""
        return np.array([self.nodes[n] for n in node_ids], dtype=float).reshape(-1, 3)

    def group(self, name: str) -> list[int]:
        """Ids of the elements in a group."""
        return [e.id for e in self.elements.values() if e.group == name]

    def targets(self, spec: ParameterSpec) -> list[int]:
        """Ids of the elements a parameter spec scales (raises if it names none)."""
        if spec.elements:
            unknown = [e for e in spec.elements if e not in self.elements]
            if unknown:
                raise ModelError(f"parameter {spec.name!r} names unknown elements {unknown}")
            ids = list(spec.elements)
        else:
            ids = self.group(spec.group)
            if not ids:
                raise ModelError(
                    f"parameter {spec.name!r} names no element (group {spec.group!r} is empty)"
                )
        props = set(spec.props())
        hit = [e for e in ids if props & self.elements[e].property_names()]
        if not hit:
            raise ModelError(
                f"parameter {spec.name!r}: none of its elements has property {spec.prop!r}"
            )
        # E and G scaled together keep E/G, so only G alone enters nonlinearly.
        linear_pair = {"G"} if {"E", "G"} <= props else set()
        for e in hit:
            bad = (props & self.elements[e].nonlinear_properties()) - linear_pair
            if bad:
                el = self.elements[e]
                verb = "enters" if len(bad) == 1 else "enter"
                raise ModelError(
                    f"parameter {spec.name!r}: {', '.join(sorted(bad))} of {el.kind} element "
                    f"{e} {verb} its stiffness nonlinearly (shear-flexible beam, "
                    "Φ = 12 E I / (k G A L²)); a parameter may scale E, J, rho or nsm there"
                )
        return hit

    # ------------------------------------------------------------- assembly
    def assemble(self) -> ParametricModel:
        """Assemble sparse K(p), M(p) terms over the free DOFs.

        Returns
        -------
        ParametricModel
        """
        if not self.elements:
            raise ModelError("the model has no elements")
        owner = self._owners()
        order = self._active_dofs()
        full_index = {key: k for k, key in enumerate(order)}
        n_full = len(order)
        k_coo, m_coo, element_full_dofs = self._element_terms(owner, full_index)
        k_full, m_full = _sparse_terms(k_coo, n_full), _sparse_terms(m_coo, n_full)
        T, free, dependent = self._transformation(order, full_index)
        Tt = T.T.tocsr()
        k_terms = {key: (Tt @ mat @ T).tocsr() for key, mat in k_full.items()}
        m_terms = {key: (Tt @ mat @ T).tocsr() for key, mat in m_full.items()}
        for terms in (k_terms, m_terms):
            for key, mat in terms.items():
                terms[key] = 0.5 * (mat + mat.T)

        constrained = frozenset((n, lab) for n, labs in self.spcs.items() for lab in labs
                                if (n, lab) in full_index)
        dofs = DofMap(tuple(free), constrained, dependent)
        params = []
        for spec in self.parameters:
            where = f"elements {list(spec.elements)}" if spec.elements else f"group {spec.group}"
            desc = spec.description or f"{spec.prop} of {where}"
            params.append(Parameter(spec.name, spec.initial, spec.prior_cov, desc))
        element_dofs = _free_element_dofs(T, element_full_dofs)
        return ParametricModel(dofs, tuple(params), k_terms, m_terms, name=self.name,
                               geometry=self, element_dofs=element_dofs)

    def _owners(self) -> dict[tuple[int, str], int]:
        """Which parameter (index) scales which (element id, property); one each at most."""
        owner: dict[tuple[int, str], int] = {}
        for j, spec in enumerate(self.parameters):
            for e in self.targets(spec):
                for prop in spec.props():
                    if prop in self.elements[e].property_names():
                        if (e, prop) in owner:
                            other = self.parameters[owner[(e, prop)]].name
                            raise ModelError(
                                f"parameters {other!r} and {spec.name!r} both scale {prop} "
                                f"of element {e}"
                            )
                        owner[(e, prop)] = j
        return owner

    def _active_dofs(self) -> list[tuple[int, str]]:
        """Every (node, label) touched by an element, in node order."""
        active = set()
        for el in self.elements.values():
            for n in el.nodes:
                for lab in el.dofs:
                    active.add((n, lab))
        return sorted(active, key=lambda t: (t[0], DOF_LABELS.index(t[1])))

    def _element_terms(self, owner: dict[tuple[int, str], int],
                       full_index: dict[tuple[int, str], int]) -> tuple[dict, dict, dict]:
        """Element matrices grouped by parameter key and element size, for :func:`_sparse_terms`.

        Returns
        -------
        k_coo, m_coo : dict
            ``(key, n) -> (list of DOF index arrays (n,), list of matrices (n, n))``
            for stiffness and mass; ``key`` is the sorted tuple of the parameters
            that scale a term (empty: constant).
        element_full_dofs : dict of int to ndarray
            Each element's DOFs in the full (unconstrained) numbering.
        """
        k_coo: dict[tuple[int, ...], list] = {}
        m_coo: dict[tuple[int, ...], list] = {}
        element_full_dofs: dict[int, np.ndarray] = {}
        for el in self.elements.values():
            idx = np.array([full_index[(n, lab)] for n in el.nodes for lab in el.dofs])
            element_full_dofs[el.id] = idx
            stiffness, mass = el.terms(self.coords(el.nodes))
            for terms, store in ((stiffness, k_coo), (mass, m_coo)):
                summed: dict[tuple[int, ...], np.ndarray] = {}  # terms with the same key
                for term in terms:
                    key = tuple(sorted({owner[(el.id, q)] for q in term.props
                                        if (el.id, q) in owner}))
                    mat = np.asarray(term.matrix, dtype=float)
                    if mat.shape != (idx.size, idx.size):
                        raise ModelError(f"element {el.id}: term of shape {mat.shape} "
                                         f"does not match its {idx.size} DOFs")
                    summed[key] = summed[key] + mat if key in summed else mat
                for key, mat in summed.items():
                    idxs, mats = store.setdefault((key, idx.size), ([], []))
                    idxs.append(idx)
                    mats.append(mat)
        return k_coo, m_coo, element_full_dofs

    def _transformation(self, order, full_index):
        """Sparse T (n_full, n_free) with u_full = T u_free, the free labels, dependents."""
        constrained = {(n, lab) for n, labs in self.spcs.items() for lab in labs}
        dependent: dict[tuple[int, str], int] = {}
        dep_rows: dict[tuple[int, str], list[tuple[tuple[int, str], float]]] = {}
        for link in self.rigid_links:
            xi = self.nodes[link.independent]
            for d in link.dependents:
                r = self.nodes[d] - xi
                for lab in link.labels:
                    key = (d, lab)
                    if key not in full_index:
                        continue
                    if key in dependent:
                        raise ModelError(f"DOF {lab} of node {d} is dependent in two rigid links")
                    if key in constrained:
                        raise ModelError(f"DOF {lab} of node {d} is both constrained (SPC) and "
                                         f"dependent in a rigid link to node {link.independent}")
                    a = DOF_LABELS.index(lab)
                    combo: list[tuple[tuple[int, str], float]] = [((link.independent, lab), 1.0)]
                    if a < 3:  # translation picks up theta x r
                        # (theta x r)_a for a = x, y, z
                        cross = {0: ((4, r[2]), (5, -r[1])), 1: ((5, r[0]), (3, -r[2])),
                                 2: ((3, r[1]), (4, -r[0]))}[a]
                        for rot, coef in cross:
                            if abs(coef) > 0:
                                combo.append(((link.independent, DOF_LABELS[rot]), coef))
                    dependent[key] = link.independent
                    dep_rows[key] = combo
        for con in self.constraints:
            key = con.dependent
            if key not in full_index:
                continue
            if key in dependent:
                raise ModelError(f"DOF {key[1]} of node {key[0]} is dependent twice (a rigid "
                                 "link or linear constraint each)")
            if key in constrained:
                raise ModelError(f"DOF {key[1]} of node {key[0]} is both constrained (SPC) and "
                                 "dependent in a linear constraint")
            dependent[key] = con.terms[0][0][0]
            dep_rows[key] = [(k, c) for k, c in con.terms if c != 0.0]
        free = [key for key in order if key not in constrained and key not in dependent]
        free_index = {key: k for k, key in enumerate(free)}
        rows, cols, vals = [], [], []
        for key in order:
            i = full_index[key]
            if key in free_index:
                rows.append(i)
                cols.append(free_index[key])
                vals.append(1.0)
            elif key in dep_rows:
                for ind_key, coef in dep_rows[key]:
                    if ind_key in free_index:
                        rows.append(i)
                        cols.append(free_index[ind_key])
                        vals.append(coef)
                    elif ind_key in dependent:
                        raise ModelError(
                            f"rigid links are chained: DOF {ind_key[1]} of node {ind_key[0]}, "
                            f"independent for node {key[0]}, is itself dependent on node "
                            f"{dependent[ind_key]}; link node {key[0]} to node "
                            f"{dependent[ind_key]} instead"
                        )
                    elif ind_key not in constrained:
                        raise ModelError(
                            f"rigid link: independent node {ind_key[0]} has no {ind_key[1]} DOF "
                            f"to carry dependent node {key[0]}"
                        )
        T = sp.coo_matrix((vals, (rows, cols)), shape=(len(order), len(free))).tocsr()
        return T, free, dependent


def _sparse_terms(store: dict, n_full: int) -> dict[tuple[int, ...], sp.csr_matrix]:
    """The full-DOF sparse matrix (n_full, n_full) of each parameter key.

    One vectorized COO build per (key, element size) of ``store`` (from
    :meth:`Model._element_terms`); a per-term meshgrid dominated assembly time
    for 10^4 elements.
    """
    itype = np.int32 if n_full < 2**31 - 1 else np.int64
    out: dict[tuple[int, ...], sp.csr_matrix] = {}
    for (key, n), (idxs, mats) in store.items():
        idx_arr = np.array(idxs, dtype=itype)  # (n_terms, n)
        r = np.repeat(idx_arr[:, :, None], n, axis=2).ravel()
        c = np.repeat(idx_arr[:, None, :], n, axis=1).ravel()
        mat = sp.coo_matrix((np.array(mats).ravel(), (r, c)),
                            shape=(n_full, n_full)).tocsr()
        out[key] = out[key] + mat if key in out else mat
    return out


def _free_element_dofs(T: sp.spmatrix, element_full_dofs: dict[int, np.ndarray]
                       ) -> dict[int, np.ndarray]:
    """Each element's DOFs in the free numbering (dependent DOFs map through T's sparsity).

    Parameters
    ----------
    T : sparse matrix, shape (n_full, n_free)
        u_full = T u_free.
    element_full_dofs : dict of int to ndarray
        Each element's DOFs in the full numbering.
    """
    T_csr = T.tocsr()
    row_nnz = np.diff(T_csr.indptr)
    simple = row_nnz <= 1  # free (one entry) or constrained (none): no slicing needed
    first = np.full(row_nnz.size, -1)
    first[row_nnz > 0] = T_csr.indices[T_csr.indptr[:-1][row_nnz > 0]]
    element_dofs = {}
    for eid, idx in element_full_dofs.items():
        if simple[idx].all():
            cols = first[idx]
            element_dofs[eid] = np.unique(cols[cols >= 0])
        else:
            element_dofs[eid] = np.unique(T_csr[idx].indices)
    return element_dofs
