"""``bayesupdate discover``: find, name and add the effect a model lacks.

The search is :func:`bayesupdate.discovery.discover.discover`; this module
reads the model and the test data, checks the options, and writes the files.
"""

from __future__ import annotations

import json
import math
import re
import sys

from ..discovery.discover import DiscoverOptions, discover, format_report
from ..discovery.effects import EFFECTS
from ..errors import InputError
from ..fem.dofs import ModelError
from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from ..measured.noise_rule import (
    APPENDIX_EXPECTED_MAC,
    APPENDIX_SIGMA_OMEGA,
    default_noise,
    state_noise,
)
from .fields import add_field_option
from .options import add_output_options

__all__ = ["add_subcommands", "cmd_discover"]


def _mode_list(text: str | None, n: int) -> list[int] | None:
    """1-based list "1,2,5-8" -> 0-based positions."""
    if not text:
        return None
    out: list[int] = []
    for part in text.split(","):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part.strip())
        if not m:
            raise InputError(f"--modes {text!r}: expected a list such as 1,2,5-8")
        lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
        if lo < 1 or hi < lo or hi > n:
            raise InputError(f"--modes {text!r}: mode numbers must lie in 1..{n}")
        out += list(range(lo - 1, hi))
    if len(set(out)) != len(out):
        raise InputError(f"--modes {text!r}: a mode is listed twice")
    return out


def _read_test(path: str, model: ParametricModel) -> TestModes:
    """A ``--test`` file, under the one noise rule of every command (measured.noise_rule)."""
    from pathlib import Path

    if Path(path).suffix.lower() in (".uff", ".unv"):
        from ..io.uff import read_uff_modes

        test = read_uff_modes(path, model.dofs)
    else:
        from ..io.jsonio import read_test_json

        test = read_test_json(path, model.dofs)  # sensors named by grid map through the model
    return default_noise(test)[0]


def _noise(args, test: TestModes) -> tuple[float, float]:
    """σ_ω and E[MAC] of the search: the options, else the test data's.

    Data without any noise model were given the Appendix's when read (the rule of every
    command); the search also weights the shapes, so frequency-only data (σ_ω alone)
    get the Appendix's E[MAC], and E[MAC] alone its σ_ω, each said in one line.
    """
    sigma = args.sigma_omega if args.sigma_omega is not None else test.sigma_omega
    emac = args.expected_mac if args.expected_mac is not None else test.expected_mac
    if sigma is None:
        sigma = APPENDIX_SIGMA_OMEGA
        print(f"note: the test data give no sigma_omega: discover uses the Appendix's "
              f"{sigma:.4g} rad/s (--sigma-omega to override)", file=sys.stderr)
    if emac is None or (args.expected_mac is None and emac >= 1):
        emac = APPENDIX_EXPECTED_MAC
        print(f"note: the test data give no expected_mac < 1: discover weights the shapes "
              f"with the Appendix's {emac} (--expected-mac to override)", file=sys.stderr)
    if not (math.isfinite(sigma) and sigma > 0):
        raise InputError(f"--sigma-omega {sigma}: must be a positive rad/s value")
    if not (0 < emac < 1):
        raise InputError(f"--expected-mac {emac}: must lie in (0, 1)")
    return sigma, emac


def cmd_discover(args) -> int:
    """``discover MODEL --test TEST --out OUT [...]``: discovery.json, report.md/.html, figures."""
    from ..io.loaders import load_model
    from ..io.outputs import check_output_dir, staged_output
    from ..report.document import markdown_page
    from ..report.plots_discover import plot_discovery

    check_output_dir(args.out, args.force)
    if str(args.model).lower().endswith(".toml"):
        from ..io.casefile import load_case_any

        # a case file: its parametric model (parameters, priors) and, without --test, its test
        spec = load_case_any(args.model)
        units = dict(spec.units or {})
        model = spec.model
        test = spec.test if args.test is None else _read_test(args.test, model)
        sources = (f"{args.model} ({spec.model_source})",
                   str(args.test) if args.test is not None
                   else f"{args.model} ({spec.test_source})")
    elif args.test is None:
        raise InputError(f"{args.model}: --test is needed (only a .toml case file brings "
                         "its own test data)")
    else:
        units = {}
        model = load_model(args.model)
        test = _read_test(args.test, model)
        sources = (str(args.model), str(args.test))
    test.check_against(model.n_dof)
    modes = _mode_list(args.modes, test.n_modes)
    if modes is not None:
        test = test.select(modes)
    state_noise(test, sources[1])
    sigma, emac = _noise(args, test)
    test = test.with_noise(sigma, emac)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()] if args.kinds else None
    fixed: dict[str, float | None] = {}
    for item in args.fix or ():
        name, sep, val = item.partition("=")
        try:
            fixed[name] = float(val) if sep else None  # None: held at its initial value
        except ValueError:
            raise InputError(f"--fix {item!r}: expected NAME or NAME=VALUE") from None
    try:
        fixed = model.held(fixed)
    except ModelError as err:
        raise InputError(f"--fix: {err}") from None
    result = discover(model, test, DiscoverOptions(kinds=kinds, alpha=args.alpha),
                      fixed=fixed or None)
    doc = result.as_dict()
    doc["model"], doc["test"] = sources
    doc["noise"] = {"sigma_omega": sigma, "expected_mac": emac}
    report = format_report(result, doc)
    with staged_output(args.out, force=args.force) as tmp:
        (tmp / "discovery.json").write_text(json.dumps(doc, indent=2))
        (tmp / "report.md").write_text(report)
        (tmp / "figures").mkdir()  # one figures/ folder for every command, as update's
        figures = plot_discovery(result, tmp / "figures", length_unit=units.get("length"))
        (tmp / "report.html").write_text(markdown_page(report, figures, tmp), encoding="utf-8")
    if not args.quiet:
        print(report)
        print(f"wrote {args.out}/discovery.json, report.md, report.html and figures/")
    return 0


def add_subcommands(sub) -> None:
    """Add the ``discover`` subcommand to an argparse subparsers action."""
    p = sub.add_parser("discover", help="find, name and add the effect a model lacks")
    p.add_argument("model", help="built-in example name, NASTRAN .bdf, matrix case dir, or "
                                 ".toml case file (its parameters and, without --test, its "
                                 "test data)")
    p.add_argument("--test", default=None, help="test.json or a universal file (.uff/.unv); "
                                                "required unless MODEL is a .toml case file")
    add_output_options(p, "discovery.json, report.md, report.html and the figures")
    p.add_argument("--sigma-omega", type=float, default=None,
                   help="frequency noise, rad/s (A1; default: the test file's, else the "
                        f"Appendix's {APPENDIX_SIGMA_OMEGA:.4f}, said in one line)")
    p.add_argument("--expected-mac", type=float, default=None,
                   help="shape noise as E[MAC] (A2; default: the test file's, else the "
                        f"Appendix's {APPENDIX_EXPECTED_MAC}, said in one line)")
    p.add_argument("--modes", default=None, help="test modes to use, 1-based (e.g. 1-8,10)")
    add_field_option(p, "--kinds", DiscoverOptions, "kinds",
                     help_values={"kinds": ", ".join(EFFECTS)})
    p.add_argument("--fix", nargs="*", metavar="NAME[=VALUE]", help="parameters held fixed")
    add_field_option(p, "--alpha", DiscoverOptions, "alpha", type=float)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_discover)
