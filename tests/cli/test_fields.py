"""Command-line options read from an options dataclass (bayesupdate.cli.fields)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

from bayesupdate.cli.fields import add_field_option, field_default, field_help
from bayesupdate.estimate.options import Options


@dataclass(frozen=True)
class _Toy(Options):
    level: float = field(default=0.05, metadata={"help": "the level (default {default})"})
    names: tuple = field(default_factory=tuple, metadata={"help": "one of {choices}"})


def test_a_field_gives_its_option_its_default_and_its_help():
    assert field_default(_Toy, "level") == 0.05 and field_default(_Toy, "names") == ()
    assert field_help(_Toy, "names", choices="a, b") == "one of a, b"
    p = argparse.ArgumentParser()
    add_field_option(p, "--level", _Toy, "level", type=float)
    add_field_option(p, "--count", _Toy, "level", type=int, required=True)
    assert p.parse_args(["--count", "2"]).level == 0.05
    (action,) = [a for a in p._actions if a.dest == "level"]
    assert action.help == "the level (default 0.05)"


def test_the_commands_read_their_defaults_from_the_options():
    from bayesupdate.cli.discover import add_subcommands as discover_commands
    from bayesupdate.cli.montecarlo import add_subcommands as montecarlo_commands
    from bayesupdate.discovery.discover import DiscoverOptions
    from bayesupdate.estimate.update import UpdateOptions

    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    discover_commands(sub)
    montecarlo_commands(sub)
    args = p.parse_args(["discover", "m", "--out", "o"])
    assert args.alpha == DiscoverOptions().alpha and args.kinds is None
    args = p.parse_args(["montecarlo", "c", "--replicates", "3", "--out", "o"])
    assert (args.method, args.weighting) == (UpdateOptions().method, UpdateOptions().weighting)
    assert args.workers is None
    assert p.parse_args(["simulate", "c", "--replicates", "1", "--out", "o"]
                        ).second_estimator is False
