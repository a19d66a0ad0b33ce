"""Command-line options that several subcommands share, each added by one function.

* :func:`add_output_options` — ``--out`` and ``--force``, the output rule of
  :mod:`bayesupdate.io.outputs` (a non-empty directory is refused unless
  ``--force``);
* :func:`add_noise_options` — ``--sigma-omega``, ``--expected-mac`` (Eqs. A1,
  A2) and ``--seed`` of ``export-case``, ``simulate`` and ``montecarlo``.
"""

from __future__ import annotations

import argparse

__all__ = ["add_noise_options", "add_output_options"]


def add_output_options(p: argparse.ArgumentParser, contents: str, *, default: str | None = None,
                       replaces: str = "the files", unless: str = "--force") -> None:
    """Add ``--out`` (the output directory) and ``--force`` to a subcommand's parser.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    contents : str
        What the directory receives, for the help text.
    default : str, optional
        The directory without ``--out``, relative to the working directory;
        ``None`` makes ``--out`` required.
    replaces : str
        What ``--force`` replaces in a non-empty ``--out``, for the help text.
    unless : str
        The options under which a non-empty ``--out`` is not refused, for the help text.
    """
    refusal = f"refused if non-empty, unless {unless}"
    if default is None:
        p.add_argument("--out", required=True,
                       help=f"output directory for {contents} ({refusal})")
    else:
        p.add_argument("--out", default=default,
                       help=f"output directory ({contents}; default ./{default}; {refusal})")
    p.add_argument("--force", action="store_true",
                   help=f"replace {replaces} of a non-empty --out")


def add_noise_options(p: argparse.ArgumentParser, *, default: str = "the case's",
                      seed: str = "root seed; replicate r uses SeedSequence(seed).spawn(N)[r]"
                      ) -> None:
    """Add the noise and seed options of ``export-case``, ``simulate`` and ``montecarlo``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser; gets ``--sigma-omega`` (A1), ``--expected-mac``
        (A2), both ``None`` by default, and ``--seed`` (0 by default).
    default : str
        Where the noise comes from without the option, for the help text.
    seed : str
        What the seed seeds, for the help text.
    """
    p.add_argument("--sigma-omega", type=float, default=None,
                   help=f"frequency noise, rad/s, >= 0 (Eq. A1; default: {default})")
    p.add_argument("--expected-mac", type=float, default=None,
                   help=f"shape noise as E[MAC] in (0, 1] (Eq. A2; default: {default})")
    p.add_argument("--seed", type=int, default=0, help=f"{seed} (default 0)")
