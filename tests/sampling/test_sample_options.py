"""SampleOptions: the settings of sample() as one value, each field also a keyword."""

from __future__ import annotations

import argparse
from dataclasses import fields

import numpy as np
import pytest

import bayesupdate as bu
from bayesupdate.cli.sample import COMMAND_OPTIONS, add_subcommands
from bayesupdate.sampling import SampleOptions
from bayesupdate.sampling.options import AUTO_FIRST_STEPS, AUTO_MAX_STEPS
from bayesupdate.sampling.sample import sample
from tests.sampling.test_sample import Gauss

MEAN = np.array([1.0, 2.0])
COV = np.array([[0.04, 0.01], [0.01, 0.09]])


def test_sample_options_is_exported_where_the_api_is():
    assert bu.SampleOptions is SampleOptions
    assert bu.SampleOptions().seed == 1


def test_an_options_object_and_keywords_give_the_same_chain():
    g = Gauss(MEAN, COV)
    opts = SampleOptions(walkers=8, steps=60, seed=4, progress=False, vectorize=True)
    a = sample(g, opts, start_mean=MEAN, start_cov=COV)
    b = sample(g, start_mean=MEAN, start_cov=COV, walkers=8, steps=60, seed=4, progress=False,
               vectorize=True)
    c = sample(g, opts.with_changes({"seed": 0}), start_mean=MEAN, start_cov=COV, seed=4)
    np.testing.assert_array_equal(a.chain, b.chain)
    np.testing.assert_array_equal(a.chain, c.chain)
    assert opts.seed == 4  # the options object is not changed by a keyword beside it


def test_an_unknown_keyword_is_one_type_error_line():
    with pytest.raises(TypeError, match=r"^sample\(\) got unexpected keyword arguments "
                                        r"\['walker'\]; its options are \[") as err:
        sample(Gauss(MEAN, COV), start_mean=MEAN, start_cov=COV, walker=8)
    assert "\n" not in str(err.value)


def test_the_defaults_resolve_walkers_and_run_lengths():
    opts = SampleOptions()
    assert opts.n_walkers(2) == 12 and opts.n_walkers(9) == 18
    assert SampleOptions(walkers=7).n_walkers(2) == 7
    assert opts.run_lengths() == (AUTO_FIRST_STEPS, AUTO_MAX_STEPS)
    assert SampleOptions(max_steps=200).run_lengths() == (200, 200)
    assert SampleOptions(steps=50).run_lengths() == (50, None)
    assert SampleOptions(steps=50, max_steps=90).run_lengths() == (50, 90)


def test_the_command_reads_its_defaults_and_help_from_the_fields():
    ap = argparse.ArgumentParser(prog="bayesupdate")
    add_subcommands(ap.add_subparsers(dest="command"))
    parser = ap._subparsers._group_actions[0].choices["sample"]
    actions = {a.dest: a for a in parser._actions}
    documented = [f for f in fields(SampleOptions) if "help" in f.metadata]
    assert {f.name for f in documented} == {"walkers", "steps", "max_steps", "seed", "moves",
                                            "max_rhat", "min_ess"}
    for f in documented:
        assert actions[f.name].default == getattr(COMMAND_OPTIONS, f.name)
    assert actions["seed"].help == "seed of the walkers (default 1)"
    assert actions["min_ess"].help.startswith("converged needs every bulk ESS >= this "
                                              "(default 1000;")
    assert (COMMAND_OPTIONS.max_rhat, COMMAND_OPTIONS.min_ess) == (1.01, 1000.0)
