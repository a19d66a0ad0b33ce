"""Run time of one discovery: the LADDER (288 DOFs) and a 100-grid 3-D frame (480 DOFs).

LADDER: I1, I2, J updated, a hidden mass ``added_mass:3004:4e-4``, the 14
test modes above half the first frequency, Appendix noise (seed 0), discover
with n_refine=2, max_iter=10 (the settings of tests/discovery/test_discover.py).  Frame:
``studies/discovery_rates.frame(5, 4, 5)`` (100 grids, the 20 base grids
fixed), E updated, a hidden 10 g CONM2 at grid 60 written in the truth deck,
its 10 lowest modes at 240 sensors, Appendix noise, default settings.

Run ``OPENBLAS_NUM_THREADS=1 python benchmarks/bench_discover.py [ladder|frame]``
from the repository root (PYTHONPATH=. for this tree); it prints seconds (wall
and CPU) per discovery and what was found.
"""

from __future__ import annotations

import importlib.util
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bayesupdate.discovery.discover import (
    APPENDIX_EXPECTED_MAC,
    APPENDIX_SIGMA_OMEGA,
    discover,
    parse_hide,
)
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.measured import simulate
from bayesupdate.modal.eigen import solve_modes


def ladder() -> tuple[float, float, list[str]]:
    """Seconds (wall, CPU) of one LADDER discovery and the effects found."""
    full = example("ladder-frame").assemble()
    model = full.fixed({n: 1.0 for n in full.names if n not in ("I1", "I2", "J")})
    dofs = model.dofs.indices(measured_dofs("ladder-frame"))
    band = 0.5 * solve_modes(model.stiffness(), model.mass(), 1).frequencies_hz[0]
    dk, dm = parse_hide("added_mass:3004:4e-4", model)[:2]
    sim = simulate(model, dofs, 20, sigma_omega=APPENDIX_SIGMA_OMEGA,
                   expected_mac=APPENDIX_EXPECTED_MAC, rng=np.random.default_rng(0),
                   extra_stiffness=dk, extra_mass=dm)[0]
    f = sim.meta["frequencies_hz_true"]
    test = sim.select([i for i in range(f.size) if f[i] >= band][:14])
    t0, c0 = time.perf_counter(), time.process_time()
    res = discover(model, test, n_refine=2, max_iter=10)
    return (time.perf_counter() - t0, time.process_time() - c0,
            [s.candidate.name for s in res.found])


def frame() -> tuple[float, float, list[str]]:
    """Seconds (wall, CPU) of one discovery on the 100-grid frame and the effects found."""
    spec = importlib.util.spec_from_file_location(
        "discovery_rates", Path(__file__).resolve().parents[1] / "studies" / "discovery_rates.py")
    dr = importlib.util.module_from_spec(spec)
    sys.modules["discovery_rates"] = dr
    spec.loader.exec_module(dr)
    st = dr.frame(5, 4, 5)
    work = Path(tempfile.mkdtemp())
    model = dr.updating_model(st, work)
    hidden = {"kind": "added_mass", "grid": 60, "m_ref": 1e-3}
    truth = dr.truth_model(st, work, hidden)
    test = dr.make_test(st, truth, np.array([1.0, 10.0]), model, np.random.default_rng(0))
    t0, c0 = time.perf_counter(), time.process_time()
    res = discover(model, test)
    return (time.perf_counter() - t0, time.process_time() - c0,
            [s.candidate.name for s in res.found])


if __name__ == "__main__":
    for name in sys.argv[1:] or ("ladder", "frame"):
        seconds, cpu, found = {"ladder": ladder, "frame": frame}[name]()
        print(f"{name}: {seconds:.1f} s ({cpu:.1f} CPU-s) per discovery, found {found}")
