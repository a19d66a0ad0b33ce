"""Built-in example models and their standard measured DOF sets.

Each builder returns an unassembled :class:`~bayesupdate.fem.model.Model`
(call :meth:`~bayesupdate.fem.model.Model.assemble` for K(p), M(p)):

* ``"planar-truss"`` — a free–free 10-bay Pratt truss, 22 nodes, 44 DOFs, two
  moduli parameters (the paper's Sec. V.A example; its geometry is not given
  there, so this one is ours).  SI units (N, m, kg, s).
* ``"ladder-frame"`` — a synthetic version of the paper's LADDER (Sec. V.B,
  Tables 3–6): steel-tube rails and rungs as Beam3D, welded joints as 6-DOF
  springs with the Table 3 rates, accelerometer masses at 16 sensor locations
  (96 sensor DOFs), nine parameters.  Units N, mm, t, s.
* ``"shear-building"`` — an n-storey shear building, one ``ux`` DOF per floor,
  one stiffness multiplier per storey.  SI units.
* ``"frame-tower"`` — a clamped 4 × 3-column space-frame tower of Beam3D
  elements, 72 DOFs per storey (``levels`` storeys: 10^3 to 10^5 DOFs), nine
  parameters (E of the columns, x- and y-beams in its lower, middle and upper
  thirds, prior COV 30 %), 96 sensor DOFs (three translations at the four
  corners of eight levels).  Units N, mm, t, s.  The scale benchmark's model.

``measured_dofs(name)`` gives the standard sensor set of each as a list of
``(node, label)`` pairs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .dofs import DOF_LABELS, ModelError
from .elements import Bar, Beam3D, LumpedMass, ScalarSpring, Spring6
from .model import Model

__all__ = [
    "EXAMPLES", "example", "measured_dofs", "planar_truss", "ladder_frame", "shear_building",
    "frame_tower", "space_frame", "space_frame_node", "tube_section",
]

# ------------------------------------------------------------------ planar truss
TRUSS_BAYS = 10
TRUSS_BAY = 1.0  # m
TRUSS_HEIGHT = 1.0  # m
TRUSS_STEEL = {"E": 2.0e11, "rho": 7850.0}  # Pa, kg/m^3
TRUSS_AREAS = {"bottom": 1.0e-3, "top": 1.0e-3, "vertical": 5.0e-4, "diagonal": 5.0e-4}  # m^2


def planar_truss() -> Model:
    """Free–free planar Pratt truss of 10 bays in the x–y plane (44 DOFs).

    Bottom chord nodes 1..11 at ``(i, 0)``, top chord nodes 12..22 at ``(i, 1)``
    (m); 41 bars in the groups ``bottom``, ``top``, ``vertical`` and
    ``diagonal`` (diagonals slope down towards mid-span, Pratt pattern), steel
    with consistent mass.  Statically determinate: 41 bars + 3 rigid-body
    modes = 44 DOFs.  Lowest flexible frequencies about 55.8, 116.6, 171.5,
    203.7, 238.9 Hz.

    Parameters ``E1`` (modulus multiplier of the bottom chord) and ``E2`` (of
    the diagonals), initial 1.0, no prior.

    Returns
    -------
    Model
    """
    model = Model(name="planar-truss")
    n = TRUSS_BAYS + 1
    for i in range(n):
        model.add_node(1 + i, i * TRUSS_BAY, 0.0)
        model.add_node(1 + n + i, i * TRUSS_BAY, TRUSS_HEIGHT)
    members: list[tuple[int, int, str]] = []
    members += [(1 + i, 2 + i, "bottom") for i in range(TRUSS_BAYS)]
    members += [(1 + n + i, 2 + n + i, "top") for i in range(TRUSS_BAYS)]
    members += [(1 + i, 1 + n + i, "vertical") for i in range(n)]
    half = TRUSS_BAYS // 2
    members += [(1 + n + i, 2 + i, "diagonal") if i < half else (1 + i, 2 + n + i, "diagonal")
                for i in range(TRUSS_BAYS)]
    for eid, (a, b, group) in enumerate(members, start=1):
        props = {"E": TRUSS_STEEL["E"], "A": TRUSS_AREAS[group], "rho": TRUSS_STEEL["rho"]}
        model.add(Bar(eid, (a, b), props, group=group, dim=2))
    model.add_parameter("E1", "E", group="bottom", description="modulus of the bottom chord")
    model.add_parameter("E2", "E", group="diagonal", description="modulus of the diagonals")
    return model


# Seven DOFs on both chords, picked so that the off-diagonal auto-MAC of the five
# lowest flexible modes at these DOFs stays below 0.05 (the modes stay distinct).
TRUSS_MEASURED: list[tuple[int, str]] = [
    (2, "ux"), (7, "uy"), (10, "ux"), (12, "uy"), (16, "uy"), (17, "uy"), (22, "uy"),
]

# ------------------------------------------------------------------ ladder frame
INCH = 25.4  # mm
LADDER_TUBE = (3.0 * INCH, 2.0 * INCH, 0.125 * INCH)  # width b, depth h, wall t (mm)
LADDER_STEEL = {"E": 2.0e5, "nu": 0.3, "rho": 7.85e-9}  # N/mm^2, -, t/mm^3
LADDER_RAIL = 1600.0  # rail length along x (mm)
LADDER_RUNG = 600.0  # rung length along y, between rail centre lines (mm)
LADDER_INSET = 200.0  # rung position from each rail end (mm)
LADDER_ELEMENT = 100.0  # element length (mm)
LADDER_SENSOR_MASS = 3.0e-5  # t per location: six 5 g accelerometers
LADDER_RAIL_SENSORS = (0.0, 300.0, 600.0, 1000.0, 1300.0, 1600.0)  # x on each rail (mm)
LADDER_RUNG_SENSORS = (200.0, 400.0)  # y on each rung (mm)
# Table 3 initial joint rates: N/mm for translations, N·mm/rad for rotations
LADDER_JOINT = {"k_ux": 6.01e6, "k_uy": 6.01e6, "k_uz": 6.01e6,
                "k_rx": 2.53e8, "k_ry": 1.96e8, "k_rz": 4.80e8}
# Table 3 parameters: (name, property, group, prior COV)
LADDER_PARAMETERS = (
    ("K_ux", "k_ux", "joint", 1.0), ("K_uy", "k_uy", "joint", 1.0),
    ("K_uz", "k_uz", "joint", 1.0), ("K_thx", "k_rx", "joint", 1.0),
    ("K_thy", "k_ry", "joint", 1.0), ("K_thz", "k_rz", "joint", 1.0),
    ("I1", "I1", "tube", 0.03), ("I2", "I2", "tube", 0.03), ("J", "J", "tube", 0.03),
)
_RAILS = {1000: 0.0, 2000: LADDER_RUNG}  # first node id: y of the rail
_RUNGS = {3000: LADDER_INSET, 4000: LADDER_RAIL - LADDER_INSET}  # first node id: x


def tube_section(b: float, h: float, t: float) -> dict[str, float]:
    """Section properties of a thin-wall rectangular tube (sharp corners).

    Parameters
    ----------
    b, h : float
        Outer width (along local z) and depth (along local y), mm.
    t : float
        Wall thickness, mm.

    Returns
    -------
    dict
        ``A`` (mm^2), ``I1`` (about local z, depth ``h`` bending: the weak axis
        when ``h < b``), ``I2`` (about local y), ``J`` (Bredt–Batho thin-wall
        ``4 A_m^2 t / s`` with the mid-line area ``A_m`` and perimeter ``s``), mm^4.
    """
    if not 0 < 2 * t < min(b, h):
        raise ModelError(f"tube wall t = {t} does not fit in a {b} x {h} section")
    bi, hi = b - 2 * t, h - 2 * t
    bm, hm = b - t, h - t
    return {
        "A": b * h - bi * hi,
        "I1": (b * h**3 - bi * hi**3) / 12.0,
        "I2": (h * b**3 - hi * bi**3) / 12.0,
        "J": 4.0 * (bm * hm) ** 2 * t / (2.0 * (bm + hm)),
    }


def ladder_frame() -> Model:
    """Synthetic LADDER frame of the paper's Sec. V.B (free–free, 288 DOFs).

    Geometry (mm): two rails along x (length 1600, at y = 0 and y = 600) and
    two rungs along y at x = 200 and x = 1400, in the plane z = 0, meshed
    with 100 mm Beam3D elements (rail nodes 1000+i and 2000+i, rung nodes
    3000+j and 4000+j).  Section: 3 in × 2 in × 0.125 in steel tube lying
    flat (3 in across in the ladder plane, 2 in deep out of plane); v = global
    z for every member, so plane 1 is the vertical plane and ``I1`` (weak,
    3.21e5 mm^4 from the sharp-corner geometry; Table 3 gives 3.11e5) governs
    out-of-plane bending, ``I2`` (6.11e5; Table 3 5.89e5) in-plane bending,
    ``J`` (Bredt, 6.37e5; Table 3 6.15e5) torsion; torsional inertia from
    ``Ip = I1 + I2``.  Steel E = 2.0e5 N/mm², ν = 0.3, ρ = 7.85e-9 t/mm³.

    Joints: each rung end is a node coincident with a rail node, joined by a
    Spring6 with the Table 3 rates in joint axes x along the rung (pointing
    away from the rail), z = global z (out of plane), y = z × x (along the
    rail).  So ``K_thx`` resists rung torsion relative to the rail, ``K_thy``
    out-of-plane and ``K_thz`` in-plane bending of the rung at the weld.

    Sensors: 16 locations, 6 per rail at x = 0, 300, 600, 1000, 1300, 1600 and
    2 per rung at y = 200, 400, each a 30 g LumpedMass (six 5 g
    accelerometers) and 6 measured DOFs (96 in all, :func:`measured_dofs`).
    First flexible mode about 75 Hz (the paper's test: 78.97 Hz).

    Parameters (Table 3), each a multiplier on all four joints or on all tube
    elements: ``K_ux K_uy K_uz K_thx K_thy K_thz`` (prior COV 1.0) and ``I1 I2
    J`` (prior COV 0.03).

    Returns
    -------
    Model
    """
    model = Model(name="ladder-frame")
    tube = {**LADDER_STEEL, **tube_section(*LADDER_TUBE)}
    eid = 0

    def member(first: int, points: np.ndarray) -> None:
        nonlocal eid
        for i, xyz in enumerate(points):
            model.add_node(first + i, *xyz)
        for i in range(len(points) - 1):
            eid += 1
            model.add(Beam3D(eid, (first + i, first + i + 1), dict(tube), group="tube",
                             v=(0.0, 0.0, 1.0)))

    n_rail = round(LADDER_RAIL / LADDER_ELEMENT)
    n_rung = round(LADDER_RUNG / LADDER_ELEMENT)
    xs = np.linspace(0.0, LADDER_RAIL, n_rail + 1)
    ys = np.linspace(0.0, LADDER_RUNG, n_rung + 1)
    for first, y in _RAILS.items():
        member(first, np.column_stack([xs, np.full_like(xs, y), np.zeros_like(xs)]))
    for first, x in _RUNGS.items():
        member(first, np.column_stack([np.full_like(ys, x), ys, np.zeros_like(ys)]))

    z = np.array([0.0, 0.0, 1.0])
    for first, x in _RUNGS.items():
        i_rail = round(x / LADDER_ELEMENT)
        for rail, rung_end, sign in ((1000, first, 1.0), (2000, first + n_rung, -1.0)):
            ax = np.array([0.0, sign, 0.0])
            eid += 1
            model.add(Spring6(eid, (rail + i_rail, rung_end), dict(LADDER_JOINT), group="joint",
                              axes=np.array([ax, np.cross(z, ax), z])))

    for node in _ladder_sensor_nodes():
        eid += 1
        model.add(LumpedMass(eid, (node,), {"m": LADDER_SENSOR_MASS}, group="sensor"))

    for name, prop, group, cov in LADDER_PARAMETERS:
        model.add_parameter(name, prop, group=group, prior_cov=cov)
    return model


def _ladder_sensor_nodes() -> list[int]:
    nodes = [first + round(x / LADDER_ELEMENT) for first in _RAILS for x in LADDER_RAIL_SENSORS]
    nodes += [first + round(y / LADDER_ELEMENT) for first in _RUNGS for y in LADDER_RUNG_SENSORS]
    return nodes


# ---------------------------------------------------------------- shear building
STOREY_MASS = 2.0e5  # kg per floor
STOREY_STIFFNESS = 4.0e8  # N/m per storey
STOREY_HEIGHT = 3.0  # m (geometry for plots only)


def shear_building(n_stories: int = 5) -> Model:
    """An ``n_stories`` shear building: one ``ux`` DOF per floor.

    Floor ``i`` (node ``i``, at height ``3 i`` m) carries a LumpedMass of
    2.0e5 kg on ``ux`` only; storey ``i`` is a ScalarSpring of 4.0e8 N/m on
    ``ux`` between floors ``i - 1`` and ``i`` (storey 1 to ground).
    Parameters ``k1 .. kn`` multiply the storey stiffnesses, no prior.

    Parameters
    ----------
    n_stories : int
        Number of storeys (≥ 1).

    Returns
    -------
    Model
    """
    if int(n_stories) < 1:
        raise ModelError(f"a shear building needs at least one storey, got {n_stories}")
    n = int(n_stories)
    model = Model(name=f"shear-building-{n}")
    for i in range(1, n + 1):
        model.add_node(i, 0.0, 0.0, i * STOREY_HEIGHT)
    for i in range(1, n + 1):
        nodes = (i,) if i == 1 else (i - 1, i)
        model.add(ScalarSpring(i, nodes, {"k": STOREY_STIFFNESS}, group=f"storey{i}",
                               label="ux"))
        model.add(LumpedMass(n + i, (i,), {"m": STOREY_MASS}, group="floor", dim=1))
    for i in range(1, n + 1):
        model.add_parameter(f"k{i}", "k", elements=(i,), description=f"stiffness of storey {i}")
    return model


# ------------------------------------------------------------------ frame tower
# Sections in N-mm-t-s: columns stiffer about one axis so that x- and y-sway separate.
TOWER_COLUMN = {"E": 2.0e5, "A": 1.16e4, "I1": 1.6e8, "I2": 0.9e8, "J": 2.0e8, "rho": 7.85e-9}
TOWER_BEAM = {"E": 2.0e5, "A": 8.0e3, "I1": 1.2e8, "I2": 0.5e8, "J": 1.0e8, "rho": 7.85e-9}
TOWER_NX, TOWER_NY = 4, 3  # footprint nodes
TOWER_BAY = 3000.0  # mm, bay width and storey height
TOWER_SENSOR_LEVELS = 8
TOWER_PRIOR_COV = 0.3


def _tower_node(i: int, j: int, k: int) -> int:
    return 1 + i + TOWER_NX * (j + TOWER_NY * k)


def frame_tower(levels: int = 12) -> Model:
    """A clamped 4 × 3-node space-frame tower of ``levels`` storeys, 9 E parameters.

    Columns (Beam3D, ``TOWER_COLUMN``) run up from a clamped 3 × 2-bay footprint
    of 3 m bays; x- and y-beams (``TOWER_BEAM``) tie every floor.  The tower has
    72 free DOFs per storey and banded matrices, so its size is set by its height.
    Parameters ``E_col0..2``, ``E_bx0..2``, ``E_by0..2`` scale E of the columns,
    x-beams and y-beams of the lower, middle and upper thirds (prior COV 30 %).

    Parameters
    ----------
    levels : int
        Storeys (≥ 8, so that each sensor level is a distinct floor).

    Returns
    -------
    Model
    """
    levels = int(levels)
    if levels < TOWER_SENSOR_LEVELS:
        raise ModelError(f"a frame tower needs at least {TOWER_SENSOR_LEVELS} storeys, "
                         f"got {levels}")
    model = Model(name=f"frame-tower-{TOWER_NX}x{TOWER_NY}x{levels}")
    nid = _tower_node

    def zone(k):  # lower, middle, upper third
        return min(3 * k // levels, 2)

    for k in range(levels + 1):
        for j in range(TOWER_NY):
            for i in range(TOWER_NX):
                model.add_node(nid(i, j, k), i * TOWER_BAY, j * TOWER_BAY, k * TOWER_BAY)
    eid = 0
    for k in range(levels + 1):
        for j in range(TOWER_NY):
            for i in range(TOWER_NX):
                a = nid(i, j, k)
                if k < levels:
                    eid += 1
                    model.add(Beam3D(eid, (a, nid(i, j, k + 1)), dict(TOWER_COLUMN),
                                     group=f"col{zone(k)}", v=(1.0, 0.0, 0.0)))
                if k == 0:
                    continue
                if i + 1 < TOWER_NX:
                    eid += 1
                    model.add(Beam3D(eid, (a, nid(i + 1, j, k)), dict(TOWER_BEAM),
                                     group=f"bx{zone(k - 1)}", v=(0.0, 0.0, 1.0)))
                if j + 1 < TOWER_NY:
                    eid += 1
                    model.add(Beam3D(eid, (a, nid(i, j + 1, k)), dict(TOWER_BEAM),
                                     group=f"by{zone(k - 1)}", v=(0.0, 0.0, 1.0)))
    for j in range(TOWER_NY):
        for i in range(TOWER_NX):
            model.fix(nid(i, j, 0))
    for part, words in (("col", "columns"), ("bx", "x-beams"), ("by", "y-beams")):
        for z, where in enumerate(("lower", "middle", "upper")):
            model.add_parameter(f"E_{part}{z}", "E", group=f"{part}{z}",
                                prior_cov=TOWER_PRIOR_COV,
                                description=f"E of the {where}-third {words}")
    return model


def _tower_sensor_dofs(levels: int) -> list[tuple[int, str]]:
    ks = np.unique(np.round(np.linspace(levels / TOWER_SENSOR_LEVELS, levels,
                                        TOWER_SENSOR_LEVELS)))
    corners = [(0, 0), (TOWER_NX - 1, 0), (0, TOWER_NY - 1), (TOWER_NX - 1, TOWER_NY - 1)]
    return [(_tower_node(i, j, int(k)), lab)
            for k in ks for i, j in corners for lab in ("ux", "uy", "uz")]


# ------------------------------------------------------------------ space frame
def space_frame_node(i: int, j: int, k: int, nx: int, ny: int) -> int:
    """Node number of grid point ``(i, j, k)`` of an ``nx × ny × nz`` :func:`space_frame`."""
    return 1 + i + nx * (j + ny * k)


def space_frame(nx: int, ny: int, nz: int, section: dict[str, float], *,
                group: Callable[[str, int, int, int], str], bay: float = 3000.0) -> Model:
    """A rectangular space frame of ``nx × ny × nz`` nodes, Beam3D along x, y, z, base clamped.

    The scale benchmarks' long low frames (``benchmarks/bench_assembly.py``,
    ``benchmarks/bench_kernel.py``).  Node ``(i, j, k)`` is
    :func:`space_frame_node` at ``(i, j, k) × bay``; from each node in turn
    (``k`` outermost, then ``j``, then ``i``) a beam runs to its +x, +y and +z
    neighbour, in that order, numbered from 1: x- and y-beams with
    ``v = (0, 0, 1)``, columns (+z) with ``v = (1, 0, 0)``.  The nodes of level
    ``k = 0`` are clamped.  No parameters are added.

    Parameters
    ----------
    nx, ny, nz : int
        Nodes along x, y and z.
    section : dict
        Beam3D properties of every member (copied per element).
    group : callable
        ``group(axis, i, j, k)``: the group of the member from node
        ``(i, j, k)`` along ``axis`` (``"x"``, ``"y"`` or ``"z"``).
    bay : float
        Node spacing in x, y and z (mm for the N-mm-t-s sections).

    Returns
    -------
    Model
        Named ``"frame {nx}x{ny}x{nz}"``.
    """
    model = Model(name=f"frame {nx}x{ny}x{nz}")

    def nid(i, j, k):
        return space_frame_node(i, j, k, nx, ny)

    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                model.add_node(nid(i, j, k), i * bay, j * bay, k * bay)
    eid = 0
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                for di, dj, dk, v, axis in ((1, 0, 0, (0, 0, 1), "x"), (0, 1, 0, (0, 0, 1), "y"),
                                            (0, 0, 1, (1, 0, 0), "z")):
                    if i + di < nx and j + dj < ny and k + dk < nz:
                        eid += 1
                        model.add(Beam3D(eid, (nid(i, j, k), nid(i + di, j + dj, k + dk)),
                                         dict(section), group=group(axis, i, j, k), v=v))
    for j in range(ny):
        for i in range(nx):
            model.fix(nid(i, j, 0))
    return model


# ----------------------------------------------------------------------- registry
EXAMPLES: dict[str, Callable[..., Model]] = {
    "planar-truss": planar_truss,
    "ladder-frame": ladder_frame,
    "shear-building": shear_building,
    "frame-tower": frame_tower,
}


def _check_name(name: str) -> None:
    if name not in EXAMPLES:
        raise ModelError(f"unknown example {name!r}; choose one of {', '.join(EXAMPLES)}")


def example(name: str, **kwargs) -> Model:
    """Build the example model ``name`` (see :data:`EXAMPLES`).

    Parameters
    ----------
    name : str
        ``"planar-truss"``, ``"ladder-frame"``, ``"shear-building"`` or ``"frame-tower"``.
    **kwargs
        Passed to the builder (``n_stories`` for the shear building, ``levels``
        for the frame tower).

    Returns
    -------
    Model
    """
    _check_name(name)
    return EXAMPLES[name](**kwargs)


def measured_dofs(name: str, **kwargs) -> list[tuple[int, str]]:
    """Standard measured DOF set of an example, as ``(node, label)`` pairs.

    Parameters
    ----------
    name : str
        Example name.
    **kwargs
        ``n_stories`` for the shear building (default 5), ``levels`` for the
        frame tower (default 12).

    Returns
    -------
    list of (int, str)
        Planar truss: 7 DOFs spread over both chords; ladder frame: the 96 DOFs
        of the 16 sensor locations; shear building: ``ux`` at floors 1, the
        middle floor and the roof; frame tower: ux, uy, uz at the four corners
        of eight evenly spaced levels (96 DOFs).
    """
    _check_name(name)
    if name == "planar-truss":
        return list(TRUSS_MEASURED)
    if name == "ladder-frame":
        return [(node, lab) for node in _ladder_sensor_nodes() for lab in DOF_LABELS]
    if name == "frame-tower":
        return _tower_sensor_dofs(int(kwargs.get("levels", 12)))
    n = int(kwargs.get("n_stories", 5))
    return [(i, "ux") for i in sorted({1, (n + 1) // 2, n})]
