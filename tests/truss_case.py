"""The planar truss written as a matrix case by ``bayesupdate export-case``, for the CLI tests."""

from __future__ import annotations

from pathlib import Path

from bayesupdate.cli import main


def export_truss_case(path: Path, truth: tuple[str, ...] = ("E1=0.6", "E2=1.4"), *,
                      sigma_omega: str | None = None, expected_mac: str | None = None,
                      seed: str | None = None) -> Path:
    """Run ``bayesupdate export-case planar-truss PATH --truth ... --quiet``; return ``path``.

    An empty ``truth`` gives no ``--truth`` (the example's own values);
    ``sigma_omega``, ``expected_mac`` and ``seed`` add ``--sigma-omega``,
    ``--expected-mac`` and ``--seed`` (noise-free test data without them).
    The command must succeed (exit status 0).
    """
    args = ["export-case", "planar-truss", str(path)] + (["--truth", *truth] if truth else [])
    for option, value in (("--sigma-omega", sigma_omega), ("--expected-mac", expected_mac),
                          ("--seed", seed)):
        if value is not None:
            args += [option, value]
    assert main([*args, "--quiet"]) == 0
    return path
