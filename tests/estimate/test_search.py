"""When the default update searches from other starts (estimate/search.py, needs_search)."""

from __future__ import annotations

from types import SimpleNamespace

from bayesupdate.estimate.search import needs_search


def _result(converged=True, reason="converged: step small", p=0.5, names=("a", "b")):
    gof = None if p is None else SimpleNamespace(p_value=p)
    return SimpleNamespace(converged=converged, reason=reason, goodness_of_fit=gof,
                           names=list(names))


def test_a_fitting_converged_estimate_is_kept():
    assert not needs_search(_result())


def test_a_rejected_fit_and_a_stop_on_a_non_smooth_objective_search_again():
    assert needs_search(_result(p=1e-5))
    # issue 28: a stop where no damped step decreases J is not an answer: start elsewhere
    stop = "stopped: no damped step decreases J although the gradient is not small"
    assert needs_search(_result(converged=False, reason=stop, p=0.3))
    # the iteration limit is not a stop of that kind (more iterations, not other starts)
    assert not needs_search(_result(converged=False, reason="reached the iteration limit"))


def test_frequency_only_data_with_several_parameters_search():
    test = SimpleNamespace(frequency_only=True)
    assert needs_search(_result(), test)
    assert not needs_search(_result(names=("a",)), test)
