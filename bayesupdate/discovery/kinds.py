"""The built-in effect kinds (module :mod:`.effects` describes them), registered on import.

Each kind is an :class:`~.effects.EffectKind` with the hook ``candidates`` (and
``hide``, for ``simulate --hide``); importing
:mod:`bayesupdate.discovery` registers them in :data:`~.effects.EFFECTS`.
"""

from __future__ import annotations

import math

import numpy as np

from ..fem.dofs import DOF_LABELS
from ..fem.elements import Spring6
from ..fem.elements.spring import SPRING_RATES, ScalarSpring
from ..fem.parametric import ParametricModel
from .effects import (
    ADDITIVE_START,
    JOINT_PRIOR_COV,
    LOSS_PRIOR_COV,
    MASS_FRACTION,
    MIN_MEMBER_SHARE,
    MISSING_RADIUS,
    RELEASE_SETS,
    SUPPORT_FRACTION,
    Candidate,
    EffectKind,
    Locations,
    Release,
    element_matrix,
    local_mass,
    node_dof_matrix,
    place,
    register_effect,
    total_mass,
    translations,
)
from .hide import field_direction, field_id, field_number
from .matrices import (
    AXIS_NAMES,
    COMPONENT_WORDS,
    EffectError,
    elements_at,
    free_index,
    global_hint,
    has_stiffness,
    is_joint,
    is_member,
    release_end,
    require_geometry,
    scatter,
    screen_matrices,
)

__all__ = ["AddedMass", "ElementKind", "JointSpring", "MissingElement", "StiffnessLoss",
           "SupportSpring"]


class ElementKind(EffectKind):
    """An effect kind on the model's elements: no candidates on a model without them.

    A matrix case has no geometry, and a geometry may have nodes only;
    subclasses implement :meth:`element_candidates`, called with the
    elements' geometry when there is one.
    """

    def candidates(self, model: ParametricModel, locations: Locations) -> list[Candidate]:
        """Candidates of this kind at the locations (see :meth:`EffectKind.candidates`)."""
        geo = model.geometry
        if geo is None or not hasattr(geo, "elements"):
            return []
        return self.element_candidates(model, geo, locations)

    def element_candidates(self, model: ParametricModel, geo,
                           locations: Locations) -> list[Candidate]:
        """:meth:`candidates` on a model whose geometry ``geo`` has ``elements``."""
        raise NotImplementedError


# --------------------------------------------------------------------- kinds
class JointSpring(ElementKind):
    """A connection is more compliant than modelled (see the module docstring)."""

    name = "joint_spring"
    def element_candidates(self, model: ParametricModel, geo,
                           locations: Locations) -> list[Candidate]:
        """Candidates of this kind at the locations (see :meth:`ElementKind.element_candidates`)."""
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
                if is_joint(el):
                    out += self.spring(model, geo, node, el, seen)
            members = [e for e in els if is_member(e)]
            if not members:
                continue
            if Mdiag is None:
                Mdiag = model.mass().diagonal()
            out += self._releases(model, geo, node, members, cache, Mdiag, locations.fixed)
        return out

    def spring(self, model, geo, node, el, seen) -> list[Candidate]:
        """The joint-spring candidates of element ``el`` at ``node`` (``seen`` labels skipped)."""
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
            axis = AXIS_NAMES[DOF_LABELS.index(label) % 3]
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
                    end, mats = release_end(model, el, geo, node, comps, cache, Mdiag)
                except EffectError:
                    continue
                if comps != "456" and comps != "123" and len(end.labels) != 1:
                    continue
                dK, dM, blocks = screen_matrices(n, [(end, mats)])
                words = COMPONENT_WORDS.get(comps, comps)
                hint = global_hint(el, geo, comps)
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
                    parts.append(release_end(model, el, geo, node, comps, cache, Mdiag))
                except EffectError:
                    continue
            if len(parts) < 2:
                continue
            # the stiffest member carries the grid; the others are released relative to it
            parts.sort(key=lambda t: (-float(np.sum(t[0].k_ref)), t[0].element))
            free_parts = parts[1:]
            kept = parts[0][0].element
            dK, dM, blocks = screen_matrices(n, free_parts)
            ids = ", ".join(str(p[0].element) for p in free_parts)
            desc = (f"a semi-rigid joint at GRID {node}: members {ids} are released in "
                    f"{COMPONENT_WORDS[comps]} relative to member {kept} (the whole joint)")
            out.append(Candidate(
                kind=self.name, name=f"joint_spring:{node}:{comps}", description=desc,
                dK=dK, dM=dM, initial=0.0, prior_std=1.0, zero=0.0, quantity="fixity factor",
                node=int(node), element=None, dof=comps, nodes=(int(node),),
                reference=float(np.mean([k for p in free_parts for k in p[0].k_ref])),
                lower=0.0, upper=math.inf,
                release=Release(tuple(p[0] for p in free_parts), comps, int(node)),
                dofs=model.dofs, fixed=dict(fixed), parts=blocks, share_unit=1.0))
        return out

    hide_syntax = "joint_spring:NODE|eELEMENT:DIR:FACTOR"

    def hide(self, model: ParametricModel, fields: list[str]):
        """The DIR rate of the two-node joint spring at NODE (or ELEMENT) at FACTOR × nominal."""
        label = field_direction(fields[1])
        c = self._hidden(model, fields[0], label)
        f = field_number(fields[2], "FACTOR")
        return ((f - 1.0) * c.dK).tocsr(), None, (
            f"the {label} rate of joint spring {c.element} (nodes {c.nodes[0]}-"
            f"{c.nodes[1]}) at {f:g} × nominal")

    def _hidden(self, model: ParametricModel, loc: str, label: str) -> Candidate:
        geo = model.geometry
        if geo is None or not hasattr(geo, "elements"):
            raise EffectError("a joint spring needs a model with elements")
        if loc.strip()[:1].lower() == "e":
            eid = field_id(loc, "element")
            els = ([geo.elements[eid]] if eid in geo.elements and is_joint(geo.elements[eid])
                   else [])
        else:
            node = field_id(loc, "node")
            els = [e for e in elements_at(geo, node) if is_joint(e)]
        cands = [c for e in els for c in self.spring(model, geo, e.nodes[0], e, set())
                 if c.dof == label]
        if len(cands) != 1:
            what = "no" if not cands else f"{len(cands)} ({', '.join(c.name for c in cands)}:)"
            raise EffectError(f"{what} two-node joint spring with a {label} rate at {loc}")
        return cands[0]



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

    hide_syntax = "added_mass:NODE:MASS"

    def hide(self, model: ParametricModel, fields: list[str]):
        """MASS on the free translations of NODE."""
        node = field_id(fields[0], "node")
        m = field_number(fields[1], "MASS")
        labs = translations(model, node)
        if not labs:
            raise EffectError(f"{place(model, node)} has no free translational DOF")
        if model.geometry is None:
            where = f"DOF {node}"
        else:
            comps = ", ".join(str(DOF_LABELS.index(lab) + 1) for lab in labs)
            where = f"GRID {node} (components {comps})"
        return None, node_dof_matrix(model, node, labs, m), f"a mass of {m:g} at {where}"



class SupportSpring(EffectKind):
    """A spring to ground on one DOF of a node.

    Translations at every node; rotations only at a support (a grid with a
    constrained component: a semi-rigid base), where a moment connection to
    ground exists.  On a matrix case (no geometry) every DOF.
    """

    name = "support_spring"
    def candidates(self, model: ParametricModel, locations: Locations) -> list[Candidate]:
        """Candidates of this kind at the locations (see :meth:`EffectKind.candidates`)."""
        if not locations.nodes:
            return []
        diag = model.stiffness().diagonal()
        geo = model.geometry is not None
        supports = {n for n, _ in model.dofs.constrained}
        out = []
        for node in dict.fromkeys(locations.nodes):
            if int(node) < 0:
                continue
            # a rotational restraint to ground needs a moment connection: offered at a
            # support (a grid with a constrained component), not at a free grid
            labels = DOF_LABELS if not geo or node in supports else DOF_LABELS[:3]
            for lab in labels:
                try:
                    i = free_index(model, node, lab)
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

    hide_syntax = "support_spring:NODE:DIR:K"

    def hide(self, model: ParametricModel, fields: list[str]):
        """A spring of rate K from DOF DIR of NODE to ground."""
        node = field_id(fields[0], "node")
        label = field_direction(fields[1])
        k = field_number(fields[2], "K")
        where = (f"DOF {node}" if model.geometry is None else
                 f"GRID {node} component {DOF_LABELS.index(label) + 1} ({label})")
        return node_dof_matrix(model, node, (label,), k), None, (
            f"a support spring of {k:g} at {where}")



class StiffnessLoss(ElementKind):
    """A local stiffness loss of one element (not a two-node joint spring)."""

    name = "stiffness_loss"
    def element_candidates(self, model: ParametricModel, geo,
                           locations: Locations) -> list[Candidate]:
        """Candidates of this kind at the locations (see :meth:`ElementKind.element_candidates`)."""
        ids = list(locations.elements)
        wanted = set(locations.nodes)
        if wanted:
            ids += [e.id for e in geo.elements.values() if wanted & set(e.nodes)]
        out = []
        for eid in dict.fromkeys(ids):
            el = geo.elements.get(eid)
            if el is None or is_joint(el) or not has_stiffness(el, geo):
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

    hide_syntax = "stiffness_loss:[e]ELEMENT:FACTOR"

    def hide(self, model: ParametricModel, fields: list[str]):
        """The element's stiffness at FACTOR × nominal."""
        eid = field_id(fields[0], "element")
        f = field_number(fields[1], "FACTOR")
        return ((f - 1.0) * element_matrix(model, eid)).tocsr(), None, (
            f"the stiffness of element {eid} at {f:g} × nominal")



class MissingElement(ElementKind):
    """A member the model lacks between two nearby unconnected nodes."""

    name = "missing_element"
    def element_candidates(self, model: ParametricModel, geo,
                           locations: Locations) -> list[Candidate]:
        """Candidates of this kind at the locations (see :meth:`ElementKind.element_candidates`)."""
        if not locations.nodes:
            return []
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
                        else self.bar(model, geo, a, b, d, ea_s))
                if cand is not None:
                    seen.add(pair)
                    out.append(cand)
        return out

    def _beam(self, model, geo, a, b, length, beams) -> Candidate | None:
        """A beam of the section of the most nearly parallel member (its share p of it)."""
        from ..fem.elements import Beam3D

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
            dK, dM = scatter(model, pairs, Ke), scatter(model, pairs, Me)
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
            nodes=(lo, hi), reference=1.0, lower=MIN_MEMBER_SHARE, dofs=model.dofs)

    def bar(self, model, geo, a, b, length, ea_s) -> Candidate | None:
        """The bar candidate of stiffness scale ``ea_s`` from node ``a`` to ``b`` (or None)."""
        e = (geo.nodes[b] - geo.nodes[a]) / length
        ee = np.outer(e, e)
        block = ea_s / length * np.block([[ee, -ee], [-ee, ee]])
        pairs = [(a, lab) for lab in DOF_LABELS[:3]] + [(b, lab) for lab in DOF_LABELS[:3]]
        try:
            dK = scatter(model, pairs, block)
        except EffectError:
            return None
        if dK.nnz == 0:
            return None
        lo, hi = sorted((int(a), int(b)))
        return Candidate(
            kind=self.name, name=f"missing_element:{lo}-{hi}",
            description=f"a missing bar between GRIDs {lo} and {hi} (length {length:.3g})",
            dK=dK, dM=None, initial=ADDITIVE_START, prior_std=1.0, zero=0.0, scale=ea_s,
            quantity="EA", node=int(a), nodes=(lo, hi), reference=ea_s,
            lower=MIN_MEMBER_SHARE, dofs=model.dofs)

    hide_syntax = "missing_element:A-B:EA"

    def hide(self, model: ParametricModel, fields: list[str]):
        """A bar of axial stiffness EA between nodes A and B."""
        a_txt, sep, b_txt = fields[0].partition("-")
        if not sep:
            raise EffectError("the LOCATION of a missing element is A-B")
        a, b = field_id(a_txt, "node"), field_id(b_txt, "node")
        ea = field_number(fields[1], "EA")
        geo = require_geometry(model, "a missing element")
        if a not in geo.nodes or b not in geo.nodes or a == b:
            raise EffectError(f"nodes {a} and {b} must be two distinct nodes")
        length = float(np.linalg.norm(geo.nodes[b] - geo.nodes[a]))
        cand = self.bar(model, geo, a, b, length, 1.0) if length > 0 else None
        if cand is None:
            raise EffectError(f"no bar can join nodes {a} and {b}")
        return (ea * cand.dK).tocsr(), None, f"a bar of EA {ea:g} between nodes {a} and {b}"


for _kind in (JointSpring(), AddedMass(), SupportSpring(), StiffnessLoss(), MissingElement()):
    register_effect(_kind)
