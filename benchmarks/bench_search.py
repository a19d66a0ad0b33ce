"""What the global search costs (bayesupdate.estimate.search), side by side in one run.

Cases, each the default estimator from the nominal start on the shipped LADDER data in
one stage with all seven Table 3 parameters (``bayesupdate/data/ladder.*``):

* ``normal``: the paper's prior N(1, 1²) on the springs; the first optimum fails its χ²
  test, so ``search="auto"`` runs the search (against ``search="off"``);
* ``lognormal``: lognormal springs; the first optimum fits, so ``auto`` costs nothing
  beyond the first run (against ``search="always"``, what the search would cost).

Prints per case and mode the median CPU seconds over ``--repeats`` runs, J and χ², and
the ratio to the run without the search.  Usage::

    python benchmarks/bench_search.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from bayesupdate.estimate.update import update
from bayesupdate.io.casefile import read_case_file

DATA = Path(__file__).resolve().parents[1] / "bayesupdate" / "data"


def one_stage_spec(lognormal: bool):
    """The LADDER case in one stage of all seven parameters (as the demo's second run)."""
    tmp = Path(tempfile.mkdtemp())
    for name in ("ladder.bdf", "ladder_test.uff"):
        shutil.copy(DATA / name, tmp / name)
    text = (DATA / "ladder.toml").read_text()
    text = text[:text.index("[[stage]]")].replace('method = "gauss-newton"',
                                                  'method = "constrained"')
    text = text.replace("modes = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]",
                        "modes = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]")
    if lognormal:
        text = text.replace("prior_cov = 1.0\n", 'prior_cov = 1.0\nprior = "lognormal"\n')
    (tmp / "one.toml").write_text(text)
    spec = read_case_file(tmp / "one.toml")
    shutil.rmtree(tmp)
    return spec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"{'case':10s} {'search':7s} {'CPU-s (median)':>15s} {'ratio':>6s} "
          f"{'J':>11s} {'chi2':>10s} {'basins':>6s}")
    for case, modes in (("normal", ("off", "auto")), ("lognormal", ("auto", "always"))):
        spec = one_stage_spec(case == "lognormal")
        base = None
        for mode in modes:
            times, res = [], None
            for _ in range(args.repeats):
                t0 = time.process_time()
                res = update(spec.model, spec.test, search=mode)
                times.append(time.process_time() - t0)
            med = float(np.median(times))
            base = base or med
            print(f"{case:10s} {mode:7s} {med:15.1f} {med / base:6.2f} {res.objective:11.1f} "
                  f"{res.goodness_of_fit.chi2:10.1f} {len(res.basins or []):6d}")


if __name__ == "__main__":
    main()
