"""bayesupdate: finite element model updating by Bayesian minimization of dynamic residuals.

The method is K. Alvin, "Finite Element Model Update via Bayesian Estimation and
Minimization of Dynamic Residuals", AIAA Journal 35(5), 1997.

The names below are the public API, one import away (``import bayesupdate as
bu; bu.update(...)``).  They are loaded when first used, so that importing the
package stays cheap and the readers (NASTRAN bulk data, pyuff) load only when
called.  The folders follow the pipeline: ``fem`` → ``modal`` → ``measured`` →
``kernel`` → ``estimate`` → ``sampling`` / ``discovery`` / ``experiments`` (the
core), and ``io``, ``report``, ``cli`` at the edge.
"""

from __future__ import annotations

import importlib
from pathlib import Path

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_API = {
    # fem: models and their parameters
    "Model": "fem.model", "ParametricModel": "fem.parametric", "Parameter": "fem.parametric",
    "example": "fem.examples", "measured_dofs": "fem.examples",
    # modal: eigen-solution and correlation
    "solve_modes": "modal.eigen", "mac": "modal.correlation", "pair_modes": "modal.correlation",
    "correlation_table": "modal.correlation",
    # measured: the test-modes container, noise models, synthetic data, sensor units
    "TestModes": "measured.modes", "simulate": "measured.synthetic",
    "draw_noisy_modes": "measured.synthetic", "to_sensor_units": "measured.units",
    "SimulateOptions": "measured.synthetic",
    # kernel, estimate
    "ResidualProblem": "kernel.residual", "update": "estimate.update",
    "UpdateOptions": "estimate.update",
    "UpdateResult": "estimate.results", "sandwich_covariance": "estimate.calibrated",
    "SandwichOptions": "estimate.calibrated",
    # sampling
    "LogPosterior": "sampling.likelihood", "sample": "sampling.sample",
    "SampleOptions": "sampling.options",
    "laplace_approximation": "sampling.laplace", "compare": "sampling.compare",
    "compare_laplace_mcmc": "sampling.compare",
    "format_comparison_table": "sampling.compare",
    # discovery, experiments
    "discover": "discovery.discover", "localize": "discovery.localize",
    "run_montecarlo": "experiments.montecarlo",
    "DiscoverOptions": "discovery.discover", "MonteCarloOptions": "experiments.montecarlo",
    # io (the edge)
    "read_bdf_model": "io.nastran.read", "read_uff_modes": "io.uff",
    "write_uff_modes": "io.uff", "read_test_json": "io.jsonio", "write_test_json": "io.jsonio",
    "load_case_any": "io.casefile.read", "read_case_file": "io.casefile.read",
    "write_updated_bdf": "io.nastran.write",
}

__all__ = ["__version__", "data_dir", *sorted(_API)]


def data_dir() -> Path:
    """The shipped data: ``ladder.bdf``, ``ladder_test.uff`` and ``ladder.toml``."""
    return Path(__file__).parent / "data"


def __getattr__(name: str):
    """Load a public name from its module on first use (PEP 562)."""
    if name in _API:
        value = getattr(importlib.import_module(f".{_API[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'bayesupdate' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
