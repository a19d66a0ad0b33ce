"""Reading a large NASTRAN deck: wall time and peak memory of the own BDF reader.

A deck of ``GRID`` cards in small-field format (49 bytes a card; grids 1 mm
apart along x) and a few elements (four CBARs on the first grids, their PBAR
and MAT1, a CONM2) is written into a temporary folder at each of two or three
sizes (``--mb`` and its halves), and read by
:func:`bayesupdate.io.nastran.read_bdf_model` in a fresh process per size, so
that the peak resident set size (``ru_maxrss``) of each read is its own.  The
growth is linear when the time and memory per MB stay the same from size to
size.  Issue 30 found a 200 MB GRID-only deck at 7.1 GB and still parsing
after 120 s.

Measured (2 shared CPUs under load from other jobs, so the times are upper bounds;
the memory is not affected)::

    --mb 50:   12.5 MB    255102 GRIDs   67.3 s   peak RSS  225 MB
               25.0 MB    510204 GRIDs   53.4 s   peak RSS  400 MB
               50.0 MB   1020408 GRIDs   81.2 s   peak RSS  749 MB   (13.9 MB per deck MB)
    --mb 200 --sizes 2:
              100.0 MB   2040816 GRIDs  158.0 s   peak RSS 1462 MB   (14.1 MB per deck MB)
              200.0 MB   4081632 GRIDs  314.4 s   peak RSS 2890 MB   (14.2 MB per deck MB)

Time and memory grow linearly: about 1.6 s and 14 MB per MB of deck (about 700 bytes
per GRID: the card, its entry and the model's node), so a 200 MB deck reads in about
5 minutes in 2.9 GB (pyNastran: 7.1 GB, still parsing after 120 s).

Usage::

    python benchmarks/bench_bdf.py                 # 50, 100 and 200 MB
    python benchmarks/bench_bdf.py --mb 50         # 12.5, 25 and 50 MB
    python benchmarks/bench_bdf.py --mb 50 --sizes 2 --tracemalloc

``--tracemalloc`` adds the peak of Python's own allocations (slower: every
allocation is traced).  ``--json FILE`` writes the rows.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: One GRID card in small-field format: 8-character fields, 49 bytes with its newline.
GRID_BYTES = 49

HEADER = """\
BEGIN BULK
MAT1           1  2.07+5              .3 7.85-9
PBAR          10       1    100.   1000.   1000.   2000.
CBAR           1      10       1       2      0.      1.      0.
CBAR           2      10       2       3      0.      1.      0.
CBAR           3      10       3       4      0.      1.      0.
CBAR           4      10       4       5      0.      1.      0.
CONM2        100       5             .01
"""


def write_deck(path: Path, mb: float) -> int:
    """Write a GRID deck of about ``mb`` MB (10^6 bytes) at ``path``; the number of GRIDs."""
    n = max(5, int(mb * 1e6 / GRID_BYTES))
    with open(path, "w", encoding="ascii") as fh:
        fh.write(HEADER)
        chunk = 100_000
        for start in range(1, n + 1, chunk):
            fh.write("".join(f"GRID    {i:8d}        {1e-3 * (i - 1):8.3f}      0.      0.\n"
                             for i in range(start, min(n, start + chunk - 1) + 1)))
        fh.write("ENDDATA\n")
    return n


def peak_rss_mb() -> float:
    """Peak resident set size of this process in MB (Linux ru_maxrss is in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def read_once(path: Path, trace: bool) -> dict:
    """Read ``path`` with :func:`read_bdf_model` in this process; time and memory."""
    import tracemalloc

    from bayesupdate.io.nastran import read_bdf_model

    base = peak_rss_mb()
    if trace:
        tracemalloc.start()
    t0 = time.perf_counter()
    model = read_bdf_model(path)
    wall = time.perf_counter() - t0
    row = {"wall_s": wall, "peak_rss_mb": peak_rss_mb(), "rss_before_mb": base,
           "n_nodes": len(model.nodes), "n_elements": len(model.elements)}
    if trace:
        row["tracemalloc_peak_mb"] = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
    return row


def run(mb: float, sizes: int, trace: bool) -> list[dict]:
    """Write and read the decks (a fresh process each); one row per size.

    Parameters
    ----------
    mb : float
        The largest deck, MB (10^6 bytes).
    sizes : int
        How many sizes: ``mb``, ``mb / 2``, ``mb / 4`` (smallest first).
    trace : bool
        Also trace Python's allocations (``tracemalloc``).

    Returns
    -------
    list of dict
        ``mb`` (the file's size), ``n_grids``, ``wall_s``, ``peak_rss_mb`` (of the
        reading process, ``rss_before_mb`` after its imports), the per-MB figures
        ``s_per_mb`` and ``rss_per_mb`` (above ``rss_before_mb``), and the model's
        ``n_nodes``, ``n_elements``.
    """
    rows = []
    # the child reads with the bayesupdate this benchmark belongs to (its repository)
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (root, os.environ.get("PYTHONPATH")) if p)}
    with tempfile.TemporaryDirectory(prefix="bench_bdf_") as scratch:
        for k in reversed(range(sizes)):
            path = Path(scratch) / f"grids_{k}.bdf"
            n = write_deck(path, mb / 2**k)
            size = path.stat().st_size / 1e6
            cmd = [sys.executable, __file__, "--read", str(path)] + (
                ["--tracemalloc"] if trace else [])
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
            if proc.returncode:
                raise SystemExit(f"reading {size:.1f} MB failed:\n{proc.stderr}")
            out = proc.stdout
            row = {"mb": size, "n_grids": n, **json.loads(out.strip().splitlines()[-1])}
            row["s_per_mb"] = row["wall_s"] / size
            row["rss_per_mb"] = (row["peak_rss_mb"] - row["rss_before_mb"]) / size
            rows.append(row)
            path.unlink()
            print(f"{size:8.1f} MB  {n:9d} GRIDs  {row['wall_s']:8.2f} s  "
                  f"({row['s_per_mb']:.3f} s/MB)  peak RSS {row['peak_rss_mb']:8.0f} MB  "
                  f"({row['rss_per_mb']:.1f} MB per deck MB)"
                  + (f"  tracemalloc peak {row['tracemalloc_peak_mb']:.0f} MB" if trace else ""),
                  flush=True)
    return rows


def main(argv: list[str] | None = None) -> list[dict]:
    """The command line (module docstring); the rows."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=float, default=200.0, help="largest deck, MB (default 200)")
    ap.add_argument("--sizes", type=int, default=3, choices=(2, 3),
                    help="how many sizes, halving from --mb (default 3)")
    ap.add_argument("--tracemalloc", action="store_true", help="trace Python's allocations")
    ap.add_argument("--json", type=Path, default=None, help="write the rows to this file")
    ap.add_argument("--read", type=Path, default=None, help=argparse.SUPPRESS)  # the child
    args = ap.parse_args(argv)
    if args.read is not None:
        print(json.dumps(read_once(args.read, args.tracemalloc)))
        return []
    print(f"bayesupdate BDF reader, GRID decks up to {args.mb:g} MB (python "
          f"{sys.version.split()[0]}, {os.cpu_count()} CPUs)")
    rows = run(args.mb, args.sizes, args.tracemalloc)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
