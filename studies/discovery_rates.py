"""Study: does discovery find a hidden effect on structures it was not developed on.

Problem.  The discovery workflow (:func:`bayesupdate.discovery.discover.discover`) was
tuned on the LADDER frame (``studies/hidden_effect.py``).  Here it meets two
other structures, written by this study as NASTRAN bulk data and read by the
project's reader:

``grillage``
    a free–free plane grillage of one property: 6 × 5 grids at 150 mm, CBARs
    of a 60 × 20 mm steel flat bar (weak out of plane: I1 = 4.0·10⁴ mm⁴ out
    of plane, I2 = 3.6·10⁵ in plane, J = 1.26·10⁵, A = 1200 mm²), lumped
    mass; sensors uz at every grid (30); the 10 lowest test modes seen by
    them.  Updated: E of the MAT1 (prior COV 5 %).
``frame``
    a 3-D moment frame fixed at its base: 3 × 3 column lines at 300 mm (x)
    and 250 mm (y) — unequal bays, so that no two modes are repeated — three
    300 mm storeys, 20 × 16 mm steel columns and 12 × 20 mm (deep) beams (two
    PBARs), a 0.5 kg CONM2 at every floor grid; sensors ux, uy, uz at every
    floor grid (81); the 10 lowest modes.  Updated: E of the MAT1 (prior COV
    5 %).

Test data.  The truth is a second deck with one hidden effect written as
cards — never built by the effect library:

``joint_spring``
    a semi-rigid joint: one member end (at a grid where other members keep
    the grid's mass) moved to its own coincident GRID, tied to the grid by an
    RBE2 on five components and a CBUSH (PBUSH K) on the sixth, a rotation
    about an element axis of the member (grillage: the two in-plane axes, out
    of plane bending and torsion; frame: any of the three).
``support_spring``
    a CELAS2 to ground at a random grid and translational component
    (grillage: uz, which lifts a rigid-body mode of the free–free grillage to
    a test frequency: an unmatched test mode).
``added_mass``
    a CONM2 at a random grid.
``stiffness_loss``
    one member on its own MAT1 with E (and with it G) scaled by f < 1, mass
    unchanged.
``missing_element``
    one member the updating model lacks (its deck leaves the CBAR out); the
    truth has it, E and RHO of its own MAT1 scaled by f ≤ 1.

The size is a parameter of the truth deck (PBUSH K, CELAS2 K, CONM2 M, MAT1
E, MAT1 E and RHO), drawn per trial so that the largest change of the test
modes' frequencies that an update of E cannot absorb (truth against the
updating model at nominal, modes paired by MAC; ln f less its mean weighted
by ω², the uniform shift an E update makes — :func:`_effect`) is
s ~ U[1 %, 3 %] (bisection in log size; a spring's or mass's effect rises and
then falls as the mode it changes leaves the band, so the smallest such
size): the detectable range of the LADDER study (8–23 σ_ω of a 40 Hz mode).
An effect that is mostly a uniform shift is not detectable as a local one: E
takes it up and the fit test passes, as it did in 2 of 20 frame support-spring
trials when the size was set by the raw change.  The joint's fixity
γ = k/(k + k_ref) (k_ref = the member's own end stiffness in that direction)
is kept in [0.05, 0.95], a loss and a missing member's share in
[0.02, 0.98] and [0.02, 1]; a draw outside is redrawn at another place.
The truth's lowest test modes (10) at the sensors get the Appendix noise
(σ_ω² = 0.1140 (rad/s)², E[MAC] = 0.999; Alvin 1997).  Trials without an
effect use the updating deck itself as the truth.

Measured per structure and kind: the rate at which the first effect found
has the right kind and place (joint: the member end — element and grid;
support spring and mass: the grid; loss: the element; missing member: its
two grids), or a place the data cannot tell from it (the true candidate
within ``min_gain`` nats of the first pick, listed as not told apart — a ux
spring at either end of an axially rigid x beam; ``right_strict_rate``
counts the exact place only; ``right_or_tied_rate`` counts too a first pick
of another kind that the data cannot tell from the truth — a ux spring and a
thin brace to the fixed base beside it), the rate of the right component too
(joint: the released axis, alone or within ``456``; support: the component),
the gap shrink ratio
(largest frequency error at step 0 over that after the effects found, over
the modes paired at both steps: :func:`gap_shrink`), both (right and ratio ≥ 5),
the same ratio of the model's error alone — against the truth's noise-free
frequencies (``model_ratio``; the test's gap cannot fall below the noise,
which the truth itself leaves, ``noise_floor_pct``, so the test's ratio is
bounded near ``ratio_bound``, the gap before over that floor), both again
(right and model ratio ≥ 5), the rate of extra effects kept,
and the run time of each discovery; on clean data the false-alarm rate (any
effect reported).  With ``ladder_trials`` the LADDER's own rates are run
beside them (``studies/hidden_effect.py`` with the same options).

Run ``python studies/discovery_rates.py --trials 20 --null-trials 20`` (the
issue's counts); it prints a table and writes
``studies/results/discovery_rates.json``.  Parts of it may run side by side
(``--structures frame --out A.json``, ``--structures none --ladder-trials 20
--out B.json``; a trial's seed depends on its structure and kind, not on what
else runs) and be merged with ``--combine A.json B.json``.  One BLAS thread is used
(``OPENBLAS_NUM_THREADS=1``: on a shared machine the threaded BLAS slowed the
small dense eigen-solutions twentyfold).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from bayesupdate.discovery.discover import discover  # noqa: E402
from bayesupdate.discovery.gap import gap_summary  # noqa: E402
from bayesupdate.io.nastran import read_bdf_model  # noqa: E402
from bayesupdate.measured import draw_noisy_modes  # noqa: E402
from bayesupdate.measured.modes import TestModes  # noqa: E402
from bayesupdate.modal.correlation import mac as mac_matrix  # noqa: E402
from bayesupdate.modal.eigen import solve_modes  # noqa: E402

KINDS = ("joint_spring", "support_spring", "added_mass", "stiffness_loss", "missing_element")
STRUCTURES = ("grillage", "frame")
SIGMA_OMEGA = math.sqrt(0.1140)  # rad/s, Appendix
EXPECTED_MAC = 0.999
EFFECT_SIZE = (0.01, 0.03)
FIXITY = (0.05, 0.95)
E_STEEL, NU, RHO = 2.1e5, 0.3, 7.85e-9  # N/mm², -, t/mm³
PRIOR_COV = 0.05


def _num(x: float) -> str:
    """A real NASTRAN field (always with an exponent)."""
    return f"{float(x):.8E}"


# ------------------------------------------------------------- structures
@dataclass
class Structure:
    """A frame structure to be written as bulk data.

    Attributes
    ----------
    name : str
    grids : dict of int to (x, y, z)
    members : list of (eid, grid a, grid b, pid)
    sections : dict of pid to (A, I1, I2, J)
    orient : dict of eid to orientation vector (x1, x2, x3)
    fixed : tuple of int
        Grids with all six components constrained.
    masses : dict of int to float
        CONM2 masses (t).
    sensors : list of (grid, label)
    n_modes : int
    joint_axes : tuple of int
        Global rotation components a hidden joint may release (4, 5, 6).
    support_components : tuple of int
    """

    name: str
    grids: dict[int, tuple[float, float, float]]
    members: list[tuple[int, int, int, int]]
    sections: dict[int, tuple[float, float, float, float]]
    orient: dict[int, tuple[float, float, float]]
    fixed: tuple[int, ...] = ()
    masses: dict[int, float] = field(default_factory=dict)
    sensors: list[tuple[int, str]] = field(default_factory=list)
    n_modes: int = 10
    joint_axes: tuple[int, ...] = (4, 5, 6)
    support_components: tuple[int, ...] = (1, 2, 3)

    def free_grids(self) -> list[int]:
        """Grids not fixed."""
        return [g for g in sorted(self.grids) if g not in self.fixed]

    def members_at(self, grid: int) -> list[tuple[int, int, int, int]]:
        """Members with an end at ``grid``."""
        return [m for m in self.members if grid in (m[1], m[2])]


def grillage(nx: int = 6, ny: int = 5, spacing: float = 150.0) -> Structure:
    """The free–free one-property grillage of the module docstring."""
    grids = {1 + i + nx * j: (i * spacing, j * spacing, 0.0) for j in range(ny)
             for i in range(nx)}
    members, orient, eid = [], {}, 1
    for j in range(ny):
        for i in range(nx - 1):
            members.append((eid, 1 + i + nx * j, 2 + i + nx * j, 1))
            orient[eid] = (0.0, 0.0, 1.0)
            eid += 1
    for i in range(nx):
        for j in range(ny - 1):
            members.append((eid, 1 + i + nx * j, 1 + i + nx * (j + 1), 1))
            orient[eid] = (0.0, 0.0, 1.0)
            eid += 1
    return Structure("grillage", grids, members, {1: (1200.0, 4.0e4, 3.6e5, 1.26e5)}, orient,
                     sensors=[(g, "uz") for g in sorted(grids)], n_modes=10,
                     joint_axes=(4, 5), support_components=(3,))


def frame(nx: int = 3, ny: int = 3, levels: int = 4, bay: tuple[float, float] = (300.0, 250.0),
          storey: float = 300.0, floor_mass: float = 5e-4) -> Structure:
    """The 3-D moment frame of the module docstring (``levels`` grid levels, the first fixed)."""
    def gid(i, j, k):
        return 1 + i + nx * j + nx * ny * k

    grids = {gid(i, j, k): (i * bay[0], j * bay[1], k * storey) for k in range(levels)
             for j in range(ny) for i in range(nx)}
    members, orient, eid = [], {}, 1
    for k in range(levels - 1):
        for j in range(ny):
            for i in range(nx):
                members.append((eid, gid(i, j, k), gid(i, j, k + 1), 1))
                orient[eid] = (1.0, 0.0, 0.0)
                eid += 1
    for k in range(1, levels):
        for j in range(ny):
            for i in range(nx - 1):
                members.append((eid, gid(i, j, k), gid(i + 1, j, k), 2))
                orient[eid] = (0.0, 0.0, 1.0)
                eid += 1
        for i in range(nx):
            for j in range(ny - 1):
                members.append((eid, gid(i, j, k), gid(i, j + 1, k), 2))
                orient[eid] = (0.0, 0.0, 1.0)
                eid += 1
    fixed = tuple(gid(i, j, 0) for j in range(ny) for i in range(nx))
    masses = {g: floor_mass for g in grids if g not in fixed}
    sensors = [(g, lab) for g in sorted(grids) if g not in fixed for lab in ("ux", "uy", "uz")]
    def rect(w, t):  # A, I about the thin axis, I about the wide axis, St Venant J
        return (w * t, w * t**3 / 12, t * w**3 / 12,
                w * t**3 * (1 / 3 - 0.21 * t / w * (1 - t**4 / (12 * w**4))))

    col = rect(20.0, 16.0)
    a, i_thin, i_wide, j = rect(20.0, 12.0)
    sections = {1: col, 2: (a, i_wide, i_thin, j)}  # beams 20 deep: I1 is vertical bending
    return Structure("frame", grids, members, sections, orient, fixed, masses, sensors,
                     n_modes=10)


STRUCTURE_BUILDERS = {"grillage": grillage, "frame": frame}


# ------------------------------------------------------------------- decks
def write_deck(st: Structure, path: Path, hidden: dict | None = None,
               drop: int | None = None) -> Path:
    """The structure as bulk data, with one hidden effect written as cards (at size 1).

    ``hidden`` (see :func:`draw_place`) holds the cards' reference size; the
    size itself is a bulk-data parameter of the truth deck (:func:`truth_model`).
    ``drop`` leaves a member out (the updating deck of a missing member).
    """
    # the SPC1 set must be selected in case control, or NASTRAN (and the reader) ignore it
    lines = ["SOL 103", "CEND", *(["SPC = 1"] if st.fixed else []), "BEGIN BULK"]
    for g, (x, y, z) in sorted(st.grids.items()):
        lines.append(f"GRID,{g},,{x:.3f},{y:.3f},{z:.3f}")
    lines.append(f"MAT1,1,{_num(E_STEEL)},,{NU},{_num(RHO)}")
    for pid, (a, i1, i2, j) in st.sections.items():
        lines.append(f"PBAR,{pid},1,{_num(a)},{_num(i1)},{_num(i2)},{_num(j)}")
    h = hidden or {}
    kind = h.get("kind")
    for eid, a, b, pid in st.members:
        if eid == drop:
            continue
        v = st.orient[eid]
        if kind in ("stiffness_loss", "missing_element") and h["element"] == eid:
            mid = 10
            lines.append(f"MAT1,{mid},{_num(E_STEEL)},,{NU},{_num(RHO)}")
            sec = st.sections[pid]
            lines.append(f"PBAR,{mid},{mid},{','.join(_num(x) for x in sec)}")
            pid = mid
        if kind == "joint_spring" and h["element"] == eid:
            g, comp = h["grid"], h["component"]
            a, b = (900000, b) if a == g else (a, 900000)
            x, y, z = st.grids[g]
            lines.append(f"GRID,900000,,{x:.3f},{y:.3f},{z:.3f}")
            others = "".join(c for c in "123456" if c != str(comp))
            lines.append(f"RBE2,900001,{g},{others},900000")
            ks = ["" if c != str(comp) else _num(h["k_ref"]) for c in "123456"]
            lines.append(f"PBUSH,900,K,{','.join(ks)}")
            lines.append(f"CBUSH,900002,900,{g},900000,,,,0")
        lines.append(f"CBAR,{eid},{pid},{a},{b},{v[0]},{v[1]},{v[2]}")
    for k, (g, m) in enumerate(sorted(st.masses.items())):
        lines.append(f"CONM2,{800000 + k},{g},0,{_num(m)}")
    if kind == "support_spring":
        lines.append(f"CELAS2,900003,{_num(h['k_ref'])},{h['grid']},{h['component']}")
    if kind == "added_mass":
        lines.append(f"CONM2,900004,{h['grid']},0,{_num(h['m_ref'])}")
    if st.fixed:
        for g in st.fixed:
            lines.append(f"SPC1,1,123456,{g}")
    lines.append("ENDDATA")
    path.write_text("\n".join(lines) + "\n")
    return path


def _size_parameter(hidden: dict) -> list[tuple]:
    """The truth deck's bulk-data parameters that carry the hidden effect's size."""
    kind = hidden["kind"]
    if kind == "joint_spring":
        return [("size", "PBUSH", 900, f"K{hidden['component']}")]
    if kind == "support_spring":
        return [("size", "CELAS2", 900003, "K")]
    if kind == "added_mass":
        return [("size", "CONM2", 900004, "M")]
    if kind == "stiffness_loss":
        return [("size", "MAT1", 10, "E")]
    return [("size", "MAT1", 10, "E"), ("size_rho", "MAT1", 10, "RHO")]


def updating_model(st: Structure, workdir: Path, drop: int | None = None):
    """The updating model (E of MAT1 1 free, prior COV 5 %) from its deck."""
    deck = write_deck(st, workdir / f"model_{st.name}_{drop}.bdf", drop=drop)
    return read_bdf_model(deck, parameters=[("E", "MAT1", 1, "E", PRIOR_COV)]).assemble()


def truth_model(st: Structure, workdir: Path, hidden: dict | None):
    """The truth from its deck: E of MAT1 1 and the hidden effect's size as parameters."""
    deck = write_deck(st, workdir / f"truth_{st.name}.bdf", hidden)
    params = [("E", "MAT1", 1, "E")]
    if hidden is not None:
        params += _size_parameter(hidden)
    return read_bdf_model(deck, parameters=params).assemble()


def _truth_p(truth, size: float) -> np.ndarray:
    return np.array([1.0] + [size] * (truth.n_params - 1))


def _visible_modes(model, p, st: Structure, n_modes: int):
    """Lowest flexible modes the sensors see: frequencies, shapes at the sensors.

    A mode is seen when its (mass-normalized) shape at the sensors is larger
    than 1 % of the largest among the modes computed: the grillage's in-plane
    modes, zero in uz, are not test modes.
    """
    idx = model.dofs.indices(st.sensors)
    sol = solve_modes(model.stiffness(p), model.mass(p), min(4 * n_modes, model.n_dof - 7))
    norms = np.linalg.norm(sol.shapes[idx], axis=0)
    keep = [k for k in range(sol.n_modes) if norms[k] > 0.01 * norms.max()]
    keep = keep[:n_modes]
    return sol.frequencies_hz[keep], sol.shapes[idx][:, keep]


def _effect(truth, size, st, f0, phi0) -> float:
    """The largest change of the frequencies that an update of E cannot absorb.

    Over the modes paired by MAC (≥ 0.8), d_i = ln(f_truth,i / f_model,i) less
    its mean weighted by ω_i²: E scales every frequency alike, and with σ_ω the
    same for every mode ln f_i is known to σ_ω/ω_i, so that mean is the shift
    an update of E makes.  Returns max_i |d_i − d̄|.
    """
    f, phi = _visible_modes(truth, _truth_p(truth, size), st, st.n_modes)
    mm = mac_matrix(phi, phi0)
    d, w = [], []
    for i in range(f.size):
        j = int(np.argmax(mm[i]))
        if mm[i, j] >= 0.8:
            d.append(math.log(f[i] / f0[j]))
            w.append(f0[j] ** 2)
    if not d:
        return 0.0
    d_arr = np.asarray(d)
    return float(np.max(np.abs(d_arr - np.average(d_arr, weights=w))))


def _first_crossing(fun, lo: float, hi: float, target: float, points: int = 10) -> float | None:
    """The smallest size in [lo, hi] with fun(size) = target, fun rising from lo.

    A support spring's or a mass's effect rises with its size and then falls: a
    stiff enough spring pushes the mode it stiffens out of the band, and the
    modes left change less.  A log grid of ``points`` sizes brackets the first
    crossing, and bisection finds it.
    """
    grid = np.geomspace(lo, hi, points)
    below = lo
    for size in grid[1:]:
        if fun(size) >= target:
            return _bisect(fun, below, float(size), target, increasing=True)
        below = float(size)
    return None


def _bisect(fun, lo: float, hi: float, target: float, increasing: bool) -> float | None:
    """Size in [lo, hi] with fun(size) = target (monotone), None if out of reach."""
    f_lo, f_hi = fun(lo), fun(hi)
    if increasing and not (f_lo <= target <= f_hi):
        return None
    if not increasing and not (f_hi <= target <= f_lo):
        return None
    a, b = math.log(lo), math.log(hi)
    for _ in range(22):
        mid = 0.5 * (a + b)
        above = fun(math.exp(mid)) >= target
        if above == increasing:
            b = mid
        else:
            a = mid
    return math.exp(0.5 * (a + b))


# ------------------------------------------------------------ hidden effects
def _member_axes(st: Structure, eid: int) -> np.ndarray:
    _, a, b, _ = next(m for m in st.members if m[0] == eid)
    x = np.subtract(st.grids[b], st.grids[a])
    x = x / np.linalg.norm(x)
    z = np.cross(x, st.orient[eid])
    z /= np.linalg.norm(z)
    return np.vstack([x, np.cross(z, x), z])


def draw_place(kind: str, st: Structure, rng: np.random.Generator) -> dict:
    """A random place (and the cards' reference size) of a hidden effect."""
    free = st.free_grids()
    if kind == "joint_spring":
        while True:
            eid, a, b, pid = st.members[int(rng.integers(len(st.members)))]
            g = int(rng.choice([a, b]))
            if g in st.fixed or len(st.members_at(g)) < 2:
                continue
            comp = int(rng.choice(st.joint_axes))
            axes = _member_axes(st, eid)
            e_axis = int(np.argmax(np.abs(axes[:, comp - 4])))  # element axis along it
            area, i1, i2, j = st.sections[pid]
            length = float(np.linalg.norm(np.subtract(st.grids[b], st.grids[a])))
            g_mod = E_STEEL / (2 * (1 + NU))
            k_ref = (g_mod * j / length if e_axis == 0 else
                     4 * E_STEEL * (i2 if e_axis == 1 else i1) / length)
            return {"kind": kind, "element": eid, "grid": g, "component": comp,
                    "element_component": str(4 + e_axis), "k_ref": k_ref}
    if kind == "support_spring":
        g = int(rng.choice(free))
        comp = int(rng.choice(st.support_components))
        return {"kind": kind, "grid": g, "component": comp, "k_ref": 1.0,
                "label": ("ux", "uy", "uz")[comp - 1]}
    if kind == "added_mass":
        return {"kind": kind, "grid": int(rng.choice(free)), "m_ref": 1e-3}
    if kind in ("stiffness_loss", "missing_element"):
        while True:
            eid, a, b, _ = st.members[int(rng.integers(len(st.members)))]
            if kind == "missing_element":
                # the updating model must keep every grid on two members (no free end)
                if any(len(st.members_at(g)) < 3 and g not in st.fixed for g in (a, b)):
                    continue
            return {"kind": kind, "element": eid, "grids": tuple(sorted((a, b)))}
    raise ValueError(f"unknown hidden kind {kind!r}; use one of {KINDS}")


class UndrawableEffect(RuntimeError):
    """No place and size of the kind changes the test frequencies by the detectable range."""


def draw_hidden(kind: str, st: Structure, rng: np.random.Generator, workdir: Path,
                f0_cache: dict) -> tuple[dict, object, object, float]:
    """Place and size of a hidden effect: (hidden, truth model, updating model, size)."""
    for _ in range(50):
        hidden = draw_place(kind, st, rng)
        drop = hidden["element"] if kind == "missing_element" else None
        if drop not in f0_cache:
            model = updating_model(st, workdir, drop)
            f0_cache[drop] = (model, *_visible_modes(model, model.initial, st, st.n_modes))
        model, f0, phi0 = f0_cache[drop]
        truth = truth_model(st, workdir, hidden)
        target = float(rng.uniform(*EFFECT_SIZE))

        def effect(size, truth=truth, f0=f0, phi0=phi0):
            try:
                return _effect(truth, size, st, f0, phi0)
            except Exception:  # noqa: BLE001 - a size the model cannot solve is out of range
                return math.inf

        if kind == "joint_spring":  # the CBUSH rate k = size · k_ref, fixity k/(k + k_ref)
            lo, hi = FIXITY[0] / (1 - FIXITY[0]), FIXITY[1] / (1 - FIXITY[1])
            size = _bisect(effect, lo, hi, target, increasing=False)
        elif kind == "support_spring":
            size = _first_crossing(effect, 1e-2, 1e7, target)
        elif kind == "added_mass":
            size = _first_crossing(effect, 1e-2, 1e3, target)
        elif kind == "stiffness_loss":
            size = _bisect(effect, 0.02, 0.98, target, increasing=False)
        else:  # the missing member's share of the section (E and RHO scaled together)
            size = _bisect(effect, 0.02, 1.0, target, increasing=True)
        if size is not None:
            hidden["size"] = size
            hidden["target_effect"] = target
            return hidden, truth, model, size
    raise UndrawableEffect(f"no {kind} of the detectable size found on {st.name} in 50 draws")


def make_test(st: Structure, truth, p, model, rng: np.random.Generator) -> TestModes:
    """The truth's lowest test modes at the sensors, with the Appendix noise."""
    f, phi = _visible_modes(truth, p, st, st.n_modes)
    noisy = draw_noisy_modes(f, phi, sigma_omega=SIGMA_OMEGA, expected_mac=EXPECTED_MAC,
                             rng=rng)[0]
    dofs = model.dofs.indices(st.sensors)
    return TestModes(noisy[0], noisy[1], dofs, SIGMA_OMEGA, EXPECTED_MAC,
                     meta={"frequencies_hz_true": f})


# ------------------------------------------------------------------ trials
def _true_names(hidden: dict) -> list[str]:
    """Candidate names of the hidden effect (any component set of a released member end)."""
    kind = hidden["kind"]
    if kind == "joint_spring":
        return [f"joint_spring:e{hidden['element']}@{hidden['grid']}:{c}"
                for c in ("456", "4", "5", "6")]
    if kind == "support_spring":
        return [f"support_spring:{hidden['grid']}:{hidden['label']}"]
    if kind == "added_mass":
        return [f"added_mass:{hidden['grid']}"]
    if kind == "stiffness_loss":
        return [f"stiffness_loss:e{hidden['element']}"]
    lo, hi = hidden["grids"]
    return [f"missing_element:{lo}-{hi}"]


def _right(hidden: dict, cand) -> tuple[bool, bool]:
    """(right kind and place, right component) of the first candidate found.

    The component is judged apart from the place, so that a pick the data cannot
    tell from the truth's place (a spring at the other end of a rigid beam) is
    judged on its component too.
    """
    kind = hidden["kind"]
    if cand.kind != kind:
        return False, False
    if kind == "joint_spring":
        place = cand.element == hidden["element"] and cand.node == hidden["grid"]
        comp = cand.dof is not None and (
            hidden["element_component"] in cand.dof and set(cand.dof) <= set("456"))
        return place, comp
    if kind == "support_spring":
        return cand.node == hidden["grid"], cand.dof == hidden["label"]
    if kind == "added_mass":
        return cand.node == hidden["grid"], True
    if kind == "stiffness_loss":
        return cand.element == hidden["element"], True
    return tuple(sorted(cand.nodes)) == tuple(hidden["grids"]), True


def _ratio(a: float, b: float) -> float:
    """a / b: ∞ for b = 0, NaN when either is NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return a / b if b > 0 else math.inf


def gap_shrink(res, test: TestModes) -> dict:
    """How far the effects found close the gap, on the modes paired before and after.

    Two measures, each the largest |frequency error| (%) over the same modes at
    the step-0 model and at the final one, and their ratio:

    * against the noisy test (``max_err_*``, ``ratio``): the discovery's own gap.
      It cannot fall below the noise, and the truth itself leaves
      ``noise_floor_pct`` (largest |f_test − f_true| / f_test over those modes),
      so ``ratio`` is bounded near ``ratio_bound`` = gap before over that floor.
    * against the truth's noise-free frequencies (``model_err_*``,
      ``model_ratio``): the model's own error, which the right effect takes to
      the estimate's uncertainty.

    The modes compared are those paired (MAC ≥ 0.5) at both steps, against the
    test and against the truth: a test mode without a model partner at step 0 —
    a rigid-body mode of the model lifted to a test frequency, say — has no
    frequency error before, and comparing the gap over nine modes before with
    one over ten after would not measure a shrink.  Such modes, paired after,
    are counted in ``resolved_unmatched``.  ``ratio_each_paired`` is the ratio
    of each step's own largest error (the gap table's), for comparison.
    """
    f_true = np.asarray(test.meta["frequencies_hz_true"], dtype=float)
    truth = replace(test, frequencies_hz=f_true)
    vs_test = [np.asarray(g.diff_pct, dtype=float) for g in (res.gaps[0], res.gaps[-1])]
    vs_true = [np.asarray(gap_summary(s.model, s.estimate, truth).diff_pct, dtype=float)
               for s in (res.states[0], res.states[-1])]
    both = np.all(np.isfinite(np.vstack(vs_test + vs_true)), axis=0)

    def largest(x: np.ndarray) -> float:  # NaN when no mode is paired at both steps
        return float(np.max(np.abs(x[both]))) if both.any() else math.nan

    before, after = (largest(d) for d in vs_test)
    m_before, m_after = (largest(d) for d in vs_true)
    f_test = test.frequencies_hz
    floor = 100 * largest((f_test - f_true) / f_test)
    each = [res.gaps[0].max_freq_err_pct, res.gaps[-1].max_freq_err_pct]
    return {"modes_compared": [int(i) + 1 for i in np.flatnonzero(both)],
            "resolved_unmatched": [int(i) + 1 for i in
                                   np.flatnonzero(~np.isfinite(vs_test[0])
                                                  & np.isfinite(vs_test[1]))],
            "max_err_before": before, "max_err_after": after,
            "ratio": _ratio(before, after), "ratio_each_paired": _ratio(*each),
            "noise_floor_pct": floor, "ratio_bound": _ratio(before, floor),
            "model_err_before": m_before, "model_err_after": m_after,
            "model_ratio": _ratio(m_before, m_after),
            "diff_test_pct": [d.tolist() for d in vs_test],
            "diff_true_pct": [d.tolist() for d in vs_true]}


def run_trial(st: Structure, kind: str | None, rng: np.random.Generator, workdir: Path,
              cache: dict, **options) -> dict:
    """One trial: draw, write the truth deck, simulate, discover; the outcome as a flat dict."""
    if kind is None:
        if None not in cache:
            model = updating_model(st, workdir)
            cache[None] = (model, *_visible_modes(model, model.initial, st, st.n_modes))
        model = cache[None][0]
        hidden, truth, p = None, model, model.initial
    else:
        hidden, truth, model, size = draw_hidden(kind, st, rng, workdir, cache)
        p = _truth_p(truth, size)
    test = make_test(st, truth, p, model, rng)
    t0, c0 = time.perf_counter(), time.process_time()
    res = discover(model, test, **options)
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {"hidden": hidden, "elapsed_s": elapsed, "cpu_s": cpu, "n_found": len(res.found),
           "found": [s.candidate.name for s in res.found], "stop_reason": res.stop_reason,
           "pvalue_step0": res.states[0].test.pvalue,
           "unmatched_step0": [i for i, _ in res.gaps[0].unmatched],
           "agrees": bool(res.verdict.get("agrees")),
           "pruned": [p.step.candidate.name for p in res.pruned]}
    out.update(gap_shrink(res, test))
    if hidden is not None:
        if res.found:
            first = res.found[0]
            place, comp = _right(hidden, first.candidate)
            # the data cannot tell the first pick from the truth (within min_gain):
            # the place is right up to an equivalent one (a spring at either end of an
            # axially rigid member, say) — counted apart
            tied = bool(set(_true_names(hidden)) & {r.candidate.name for r in first.alternatives})
            right = place or (tied and first.candidate.kind == kind)
            out.update(kind_ok=first.candidate.kind == kind, right_strict=place,
                       right=right, right_or_tied=place or tied,
                       component_ok=right and comp, value=first.as_dict()["value"],
                       first_alternatives=[r.candidate.name for r in first.alternatives])
        else:
            out.update(kind_ok=False, right=False, right_strict=False, right_or_tied=False,
                       component_ok=False,
                       value=None, first_alternatives=[])
    return out


def _rate(flags: Sequence[bool]) -> float:
    return float(np.mean(flags)) if len(flags) else math.nan


def summarize_kind(rows: list[dict]) -> dict:
    """Rates and ratios of one hidden kind on one structure."""
    ratio = np.array([r["ratio"] for r in rows], dtype=float)
    right = [r["right"] for r in rows]
    ok5 = [bool(x >= 5.0) for x in ratio]
    model_ok5 = [bool(r["model_ratio"] >= 5.0) for r in rows]
    found_ratio = ratio[np.array(right, dtype=bool)] if any(right) else np.array([])
    return {
        "trials": len(rows),
        "right_kind_and_place": int(sum(right)),
        "right_rate": _rate(right),
        "right_strict_rate": _rate([r["right_strict"] for r in rows]),
        "right_or_tied_rate": _rate([r["right_or_tied"] for r in rows]),
        "kind_rate": _rate([r["kind_ok"] for r in rows]),
        "component_rate": _rate([r["component_ok"] for r in rows]),
        "ratio_ge5_rate": _rate(ok5),
        "success_rate": _rate([a and b for a, b in zip(right, ok5)]),
        "model_ratio_ge5_rate": _rate(model_ok5),
        "model_success_rate": _rate([a and b for a, b in zip(right, model_ok5)]),
        "model_ratio_median": float(np.median([r["model_ratio"] for r in rows])),
        "model_ratio_ge5_when_found_rate": _rate([r["model_ratio"] >= 5.0
                                                  for r in rows if r["right"]]),
        "ratio_bound_median": float(np.median([r["ratio_bound"] for r in rows])),
        "ratio_bound_below5_rate": _rate([r["ratio_bound"] < 5.0 for r in rows]),
        "resolved_unmatched_rate": _rate([bool(r["resolved_unmatched"]) for r in rows]),
        "noise_floor_median_pct": float(np.median([r["noise_floor_pct"] for r in rows])),
        "ratio_median": float(np.median(ratio)) if ratio.size else math.nan,
        "ratio_median_when_found": float(np.median(found_ratio)) if found_ratio.size
        else math.nan,
        "ratio_ge5_when_found_rate": _rate([x >= 5.0 for x in found_ratio]),
        "extra_effects_rate": _rate([r["n_found"] > 1 for r in rows]),
        "unmatched_step0_rate": _rate([bool(r["unmatched_step0"]) for r in rows]),
        "agrees_after_rate": _rate([r["agrees"] for r in rows]),
        "max_err_before_median_pct": float(np.median([r["max_err_before"] for r in rows])),
        "max_err_after_median_pct": float(np.median([r["max_err_after"] for r in rows])),
        "size_range": [float(min(r["hidden"]["size"] for r in rows)),
                       float(max(r["hidden"]["size"] for r in rows))],
        "elapsed_median_s": float(np.median([r["elapsed_s"] for r in rows])),
        "elapsed_max_s": float(np.max([r["elapsed_s"] for r in rows])),
        "cpu_median_s": float(np.median([r["cpu_s"] for r in rows])),
        "misses": [{"hidden": {k: v for k, v in r["hidden"].items() if k != "k_ref"},
                    "found": r["found"], "ratio": r["ratio"], "model_ratio": r["model_ratio"],
                    "ratio_bound": r["ratio_bound"], "ratio_each_paired": r["ratio_each_paired"],
                    "noise_floor_pct": r["noise_floor_pct"],
                    "stop": r["stop_reason"]}
                   for r in rows
                   if not (r["right"] and r["ratio"] >= 5.0 and r["model_ratio"] >= 5.0)],
    }


def main(trials: int = 20, null_trials: int | None = None,
         structures: Sequence[str] = STRUCTURES, kinds: Sequence[str] = KINDS, seed: int = 0,
         ladder_trials: int = 0, ladder_null_trials: int | None = None,
         progress: bool = False, **options) -> dict:
    """Run the study (module docstring) and return its numbers.

    Parameters
    ----------
    trials, null_trials : int
        Trials per hidden kind and structure, and with nothing hidden per
        structure (default ``trials``).
    structures, kinds : sequence of str
    ladder_trials, ladder_null_trials : int
        Trials per kind of ``studies/hidden_effect.py`` run beside (0: none),
        and its clean trials.
    seed, progress, **options
        As in ``studies/hidden_effect.py``'s ``main``.

    Returns
    -------
    dict
        ``structures`` → {``kinds`` → {kind: summary}, ``null`` → {...}},
        ``ladder`` (when run), ``settings``, ``elapsed_s``.
    """
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise ValueError(f"unknown hidden kinds {unknown}; use {KINDS}")
    t0 = time.perf_counter()
    n_null = trials if null_trials is None else int(null_trials)
    root = np.random.SeedSequence(seed)
    out: dict = {"structures": {}, "settings": {
        "trials": trials, "null_trials": n_null, "seed": seed, "kinds": list(kinds),
        "sigma_omega": SIGMA_OMEGA, "expected_mac": EXPECTED_MAC,
        "effect_size": list(EFFECT_SIZE), "fixity": list(FIXITY), "prior_cov": PRIOR_COV,
        "options": options}}
    with tempfile.TemporaryDirectory(prefix="discovery_rates_") as tmp:
        workdir = Path(tmp)
        structure_seeds = root.spawn(len(STRUCTURES))
        for s_name in structures:
            st = STRUCTURE_BUILDERS[s_name]()
            cache: dict = {}
            # seeds by name, not by position: a run of one structure or kind draws the
            # same trials as the full run
            s_seed = structure_seeds[STRUCTURES.index(s_name)]
            all_seeds = s_seed.spawn(len(KINDS) + 1)
            seeds = [all_seeds[KINDS.index(k)] for k in kinds] + [all_seeds[-1]]
            res: dict = {"kinds": {}, "grids": len(st.grids), "members": len(st.members),
                         "sensors": len(st.sensors), "n_modes": st.n_modes}
            for kind, ss in zip(kinds, seeds):
                rows = []
                undrawn = 0
                for k, s in enumerate(ss.spawn(trials)):
                    try:
                        rows.append(run_trial(st, kind, np.random.default_rng(s), workdir,
                                              cache, **options))
                    except UndrawableEffect as exc:  # counted, not fatal: the run goes on
                        undrawn += 1
                        if progress:
                            print(f"{s_name} {kind} {k}: skipped ({exc})", file=sys.stderr)
                        continue
                    if progress:
                        r = rows[-1]
                        print(f"{s_name} {kind} {k}: right={r['right']} found={r['found']} "
                              f"ratio={r['ratio']:.1f} (bound {r['ratio_bound']:.1f}) "
                              f"model ratio={r['model_ratio']:.1f} "
                              f"{r['elapsed_s']:.1f}s", file=sys.stderr)
                res["kinds"][kind] = summarize_kind(rows) if rows else {}
                res["kinds"][kind]["undrawn"] = undrawn
            null_rows = []
            for k, s in enumerate(seeds[-1].spawn(n_null)):
                null_rows.append(run_trial(st, None, np.random.default_rng(s), workdir, cache,
                                           **options))
                if progress:
                    r = null_rows[-1]
                    print(f"{s_name} clean {k}: found={r['found']} {r['elapsed_s']:.1f}s",
                          file=sys.stderr)
            alarms = [r["n_found"] > 0 for r in null_rows]
            res["null"] = {"trials": n_null, "false_alarms": int(sum(alarms)),
                           "false_alarm_rate": _rate(alarms),
                           "test_rejections_rate": _rate([r["pvalue_step0"] < 0.01
                                                          for r in null_rows]),
                           "found": [f for r in null_rows for f in r["found"]],
                           "elapsed_median_s": float(np.median([r["elapsed_s"]
                                                                for r in null_rows]))
                           if null_rows else math.nan,
                           "cpu_median_s": float(np.median([r["cpu_s"] for r in null_rows]))
                           if null_rows else math.nan}
            out["structures"][s_name] = res
    if ladder_trials:
        import importlib.util

        spec = importlib.util.spec_from_file_location(
            "hidden_effect", Path(__file__).resolve().parent / "hidden_effect.py")
        he = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(he)
        lad = he.main(trials=ladder_trials, seed=seed, null_trials=ladder_null_trials,
                      progress=progress, **options)
        out["ladder"] = {"kinds": {k: {key: v for key, v in s.items() if key != "misses"}
                                   for k, s in lad["kinds"].items()},
                         "null": {k: v for k, v in lad["null"].items() if k != "pvalues_step0"},
                         "misses": {k: s["misses"] for k, s in lad["kinds"].items()}}
    out["elapsed_s"] = time.perf_counter() - t0
    return out


def format_table(out: dict) -> str:
    """A plain-text summary: per structure and kind, and the LADDER beside."""
    head = (f"{'structure':<10}{'hidden kind':<17}{'trials':>7}{'right':>7}{'comp':>6}"
            f"{'ratio>=5':>9}{'both':>6}{'ratio med':>10}{'model>=5':>9}{'both':>6}"
            f"{'extra':>6}{'CPU-s':>8}")
    lines = [head]
    for s_name, res in out["structures"].items():
        for kind, s in res["kinds"].items():
            if "trials" not in s:
                lines.append(f"{s_name:<10}{kind:<17}      0  (none drawn: {s['undrawn']} "
                             "places without a detectable size)")
                continue
            lines.append(f"{s_name:<10}{kind:<17}{s['trials']:>7}{s['right_rate']:>7.2f}"
                         f"{s['component_rate']:>6.2f}{s['ratio_ge5_rate']:>9.2f}"
                         f"{s['success_rate']:>6.2f}{s['ratio_median']:>10.1f}"
                         f"{s.get('model_ratio_ge5_rate', math.nan):>9.2f}"
                         f"{s.get('model_success_rate', math.nan):>6.2f}"
                         f"{s['extra_effects_rate']:>6.2f}{s.get('cpu_median_s', math.nan):>8.1f}")
        n = res["null"]
        lines.append(f"{s_name:<10}{'nothing hidden':<17}{n['trials']:>7}  false alarms "
                     f"{n['false_alarms']}/{n['trials']} ({n['false_alarm_rate']:.2f}); "
                     f"{n.get('cpu_median_s', math.nan):.1f} CPU-s/trial")
    if "ladder" in out:
        for kind, s in out["ladder"]["kinds"].items():
            lines.append(f"{'ladder':<10}{kind:<17}{s['trials']:>7}{s['right_rate']:>7.2f}"
                         f"{s['direction_rate']:>6.2f}{s['ratio_ge5_rate']:>9.2f}"
                         f"{s['success_rate']:>6.2f}{s['ratio_median']:>10.1f}"
                         f"{'':>9}{'':>6}"
                         f"{s['extra_effects_rate']:>6.2f}{s.get('cpu_median_s', math.nan):>8.1f}")
        n = out["ladder"]["null"]
        lines.append(f"{'ladder':<10}{'nothing hidden':<17}{n['trials']:>7}  false alarms "
                     f"{n['trials'] - n['nothing_missing']}/{n['trials']} "
                     f"({n['false_alarm_rate']:.2f})")
    lines.append(f"{out['elapsed_s']:.0f} s in all")
    return "\n".join(lines)


def combine(parts: Sequence[dict]) -> dict:
    """One result from runs of parts of the study (other structures, kinds or the LADDER).

    Parameters
    ----------
    parts : sequence of dict
        Results of :func:`main`; a structure's kinds and clean trials may come from
        different parts, and their settings (but for the kinds and the number of
        clean trials) must agree.

    Returns
    -------
    dict
        As :func:`main`, ``elapsed_s`` the sum of the parts'.
    """
    def core(st: dict) -> dict:  # a part runs its own kinds and clean trials
        return {k: v for k, v in st.items() if k not in ("kinds", "null_trials")}

    out: dict = {"structures": {}, "settings": dict(parts[0]["settings"]), "elapsed_s": 0.0}
    kinds: list[str] = []
    for part in parts:
        if core(part["settings"]) != core(out["settings"]):
            raise ValueError("the parts were run with different settings: "
                             f"{core(part['settings'])} against {core(out['settings'])}")
        for s_name, res in part["structures"].items():
            into = out["structures"].setdefault(s_name, {**res, "kinds": {}})
            into["kinds"].update(res["kinds"])
            if "null" in res and res["null"]["trials"]:
                into["null"] = res["null"]
        if "ladder" in part:
            out["ladder"] = part["ladder"]
        kinds += [k for k in part["settings"]["kinds"] if k not in kinds]
        out["settings"]["null_trials"] = max(out["settings"]["null_trials"],
                                             part["settings"]["null_trials"])
        out["elapsed_s"] += part["elapsed_s"]
    out["settings"]["kinds"] = kinds
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--null-trials", type=int, default=None)
    ap.add_argument("--structures", default=",".join(STRUCTURES))
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--ladder-trials", type=int, default=0)
    ap.add_argument("--ladder-null-trials", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results"
                                         / "discovery_rates.json"))
    ap.add_argument("--combine", nargs="+", metavar="JSON",
                    help="merge the results of runs of parts of the study and print the table")
    a = ap.parse_args()
    if a.combine:
        result = combine([json.loads(Path(f).read_text()) for f in a.combine])
    else:
        structures = [s for s in a.structures.split(",") if s and s != "none"]
        result = main(a.trials, a.null_trials, structures, a.kinds.split(","),
                      a.seed, a.ladder_trials, a.ladder_null_trials, progress=True)
    print(format_table(result))
    target = Path(a.out)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(result, indent=1, default=float))
    print(f"wrote {target}", file=sys.stderr)
