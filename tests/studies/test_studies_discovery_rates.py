"""Smoke test of studies/discovery_rates.py: a tiny run returns the documented numbers.

One hidden semi-rigid joint and one clean data set on the grillage (the
structure and its truth written as NASTRAN decks by the study); the full
study (20 trials per kind and structure) is run by
``python studies/discovery_rates.py``.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

from tests._scripts import load_script


@pytest.fixture(scope="module")
def study():
    return load_script("studies/discovery_rates.py", "discovery_rates", register=True)


def test_small_run(study):
    out = study.main(trials=1, kinds=("joint_spring",), structures=("grillage",),
                     null_trials=1, seed=1)
    assert set(out) == {"structures", "settings", "elapsed_s"}
    res = out["structures"]["grillage"]
    s = res["kinds"]["joint_spring"]
    for key in ("trials", "right_rate", "right_strict_rate", "component_rate",
                "ratio_ge5_rate", "success_rate", "ratio_median", "extra_effects_rate",
                "elapsed_median_s", "size_range", "misses", "right_or_tied_rate",
                "model_ratio_ge5_rate", "model_success_rate", "noise_floor_median_pct"):
        assert key in s
    # the test's gap after the right effect is the noise's; the model's own error is smaller
    assert 0.0 < s["noise_floor_median_pct"] < 1.0
    assert s["model_ratio_median"] >= s["ratio_median"]
    assert s["trials"] == 1 and s["right_rate"] == 1.0 and s["ratio_median"] >= 5.0
    lo, hi = s["size_range"]  # κ = k/k_ref with the fixity in [0.05, 0.95]
    assert 0.05 / 0.95 <= lo <= hi <= 0.95 / 0.05
    n = res["null"]
    assert n["trials"] == 1 and n["false_alarms"] == 0 and n["false_alarm_rate"] == 0.0
    assert out["settings"]["sigma_omega"] == pytest.approx(math.sqrt(0.1140))
    assert "grillage" in study.format_table(out)


def test_the_shrink_compares_the_same_modes_before_and_after(study, monkeypatch):
    """A test mode unmatched at step 0 (a lifted rigid-body mode) is left out of both steps.

    Numbers of grillage support-spring trial 16: mode 1 has no partner before
    and, after, the spring is fitted to its noisy frequency (0.30 % from the
    truth's).  Over modes 2–3 the model's error falls 1.337 → 0.009 %; the
    gap over each step's own paired modes would give 1.337 / 0.298 = 4.5.
    """
    from types import SimpleNamespace as NS

    nan = math.nan
    f_true = np.array([22.434, 102.403, 113.988])
    f_test = np.array([22.496, 102.365, 114.004])
    test = study.TestModes(frequencies_hz=f_test, shapes=np.eye(3), dofs=np.arange(3),
                           meta={"frequencies_hz_true": f_true.tolist()})
    res = NS(gaps=[NS(diff_pct=(nan, 0.141, -1.351), max_freq_err_pct=1.351),
                   NS(diff_pct=(0.021, 0.037, -0.005), max_freq_err_pct=0.037)],
             states=[NS(model="m0", estimate=0), NS(model="m1", estimate=1)])
    on_truth = {"m0": (nan, 0.104, -1.337), "m1": (0.298, 0.0, 0.009)}
    monkeypatch.setattr(study, "gap_summary",
                        lambda model, p, truth: NS(diff_pct=on_truth[model]))
    out = study.gap_shrink(res, test)
    assert out["modes_compared"] == [2, 3] and out["resolved_unmatched"] == [1]
    assert out["max_err_before"] == 1.351 and out["max_err_after"] == 0.037
    assert out["model_ratio"] == pytest.approx(1.337 / 0.009)
    assert out["ratio_each_paired"] == pytest.approx(1.351 / 0.037)
    floor = 100 * max(abs(f_test - f_true)[1:] / f_test[1:])  # modes 2-3 only
    assert out["noise_floor_pct"] == pytest.approx(floor)
    assert out["ratio_bound"] == pytest.approx(1.351 / floor)


def test_decks_and_sizes(study):
    """The truth deck's effect at size 0 is the updating model; sizes are bisected to s."""
    st = study.grillage()
    work = Path(tempfile.mkdtemp())
    model = study.updating_model(st, work)
    f0, phi0 = study._visible_modes(model, model.initial, st, st.n_modes)
    assert f0.size == st.n_modes and np.all(np.diff(f0) >= 0)
    hidden = {"kind": "added_mass", "grid": 8, "m_ref": 1e-3}
    truth = study.truth_model(st, work, hidden)
    assert truth.names == ["E", "size"]
    assert study._effect(truth, 1e-9, st, f0, phi0) < 1e-6
    size = study._bisect(lambda v: study._effect(truth, v, st, f0, phi0), 1e-2, 1e3, 0.02,
                         increasing=True)
    assert study._effect(truth, size, st, f0, phi0) == pytest.approx(0.02, rel=1e-3)
    with pytest.raises(ValueError, match="unknown hidden kinds"):
        study.main(trials=1, kinds=("gremlin",), null_trials=0)


def test_parts_combine(study):
    """Parts run side by side merge into one result; parts of other settings are refused."""
    settings = {"trials": 2, "null_trials": 2, "seed": 0, "kinds": ["added_mass"]}
    a = {"structures": {"frame": {"grids": 27, "kinds": {"added_mass": {"trials": 2}},
                                  "null": {"trials": 0}}},
         "settings": {**settings, "null_trials": 0}, "elapsed_s": 1.0}
    b = {"structures": {"frame": {"grids": 27, "kinds": {"joint_spring": {"trials": 2}},
                                  "null": {"trials": 2, "false_alarms": 0}}},
         "settings": {**settings, "kinds": ["joint_spring"]}, "elapsed_s": 2.0}
    out = study.combine([a, b])
    frame = out["structures"]["frame"]
    assert set(frame["kinds"]) == {"added_mass", "joint_spring"}
    assert frame["null"]["trials"] == 2 and out["elapsed_s"] == 3.0
    assert out["settings"]["kinds"] == ["added_mass", "joint_spring"]
    assert out["settings"]["null_trials"] == 2
    with pytest.raises(ValueError, match="different settings"):
        study.combine([a, {**b, "settings": {**settings, "seed": 1}}])


def test_seeds_by_name(study, monkeypatch):
    """A kind or structure run alone draws the trials it draws in the full run."""
    def fake_trial(st, kind, rng, workdir, cache, **options):
        return {"draw": float(rng.random()), "n_found": 0, "pvalue_step0": 1.0,
                "found": [], "elapsed_s": 0.0, "cpu_s": 0.0}

    monkeypatch.setattr(study, "run_trial", fake_trial)
    monkeypatch.setattr(study, "summarize_kind", lambda rows: {"draws": [r["draw"] for r in rows]})
    monkeypatch.setattr(study, "STRUCTURE_BUILDERS",
                        {name: (lambda name=name: study.Structure(name, {}, [], {}, {}))
                         for name in study.STRUCTURES})
    full = study.main(trials=2, null_trials=0, seed=3)
    alone = study.main(trials=2, null_trials=0, seed=3, structures=("frame",),
                       kinds=("missing_element",))
    assert (alone["structures"]["frame"]["kinds"]["missing_element"]
            == full["structures"]["frame"]["kinds"]["missing_element"])
    assert (full["structures"]["frame"]["kinds"]["added_mass"]
            != full["structures"]["grillage"]["kinds"]["added_mass"])


def test_the_frame_is_fixed_at_its_base(study):
    """The deck selects its SPC1 set in case control: no DOF is left at a base grid."""
    st = study.frame()
    model = study.updating_model(st, Path(tempfile.mkdtemp()))
    assert st.fixed and not any(model.dofs.has(g, "ux") for g in st.fixed)
    assert model.n_dof == 6 * (len(st.grids) - len(st.fixed))


def _seeded_trial(study, structure: str, kind: str, k: int, tmp: Path) -> dict:
    """Trial ``k`` of ``kind`` on ``structure``, drawn as the full study draws it (seed 0)."""
    st = study.STRUCTURE_BUILDERS[structure]()
    s_seed = np.random.SeedSequence(0).spawn(len(study.STRUCTURES))[
        study.STRUCTURES.index(st.name)]
    ss = s_seed.spawn(len(study.KINDS) + 1)[study.KINDS.index(kind)].spawn(k + 1)
    return study.run_trial(st, kind, np.random.default_rng(ss[k]), tmp, {})


@pytest.mark.slow  # 92 s in the default run's CI log; the other seeded trials stay default
def test_a_stiff_spring_pinning_a_free_grid_is_found(study, tmp_path):
    """Grillage trial 3: a spring of 6.8·10⁵ N/mm pins interior grid 11.

    At step 0 test modes 4 and 10 have no partner and none of the ten is
    inside the noise model, so the score test is blind.  Before, the right
    spring was never short-listed, and a spring at grid 21 of 10³⁴ N/mm
    "explained" nothing (10 modes outside the noise model after).
    """
    r = _seeded_trial(study, "grillage", "support_spring", 3, tmp_path)
    assert r["hidden"]["grid"] == 11 and r["hidden"]["size"] > 1e5
    assert r["unmatched_step0"] == [4, 10]
    assert r["found"] == ["support_spring:11:uz"] and r["agrees"]
    assert r["model_ratio"] >= 5.0


def test_a_support_spring_tied_with_its_neighbours_is_fitted(study, tmp_path):
    """Frame trial 14: a spring at 23 ux, as good as one at 22 or 24 along a rigid beam.

    The screen ranks the three within 1 nat; the truth is fitted and named as
    a tie of the first pick. Before, it was not fitted, and with the first
    draws of the study a brace of 0.3 % of a beam from a base grid won.
    """
    r = _seeded_trial(study, "frame", "support_spring", 14, tmp_path)
    assert (r["hidden"]["grid"], r["hidden"]["label"]) == (23, "ux")
    assert r["found"][0].startswith("support_spring:") and r["found"][0].endswith(":ux")
    assert "support_spring:23:ux" in [r["found"][0], *r["first_alternatives"]]
    assert r["right"] and r["agrees"]


@pytest.mark.slow  # 40-60 s; trial 3 above covers lost modes in the default run
def test_a_spring_that_pins_a_corner_is_screened_at_the_prior_mean(study, tmp_path):
    """Grillage trial 12: a spring of 3.3·10⁵ N/mm at corner grid 30, uz.

    At step 0 test modes 1, 4 and 7 have no partner, and the fit to the rest
    lowers E by 3.5 %; there the true spring leaves a misfit of 1.0·10⁵, at
    the prior mean 3.4·10².  The secant screen now runs on the prior-mean line
    too when modes are lost.  Before, a spring at grid 18 of 4·10³² N/mm was
    picked and ten modes stayed outside the noise model; and one trial value
    of a member-end release made K indefinite, which the mode-count search
    retried for ever (the trial ran past 13 CPU-minutes).
    """
    r = _seeded_trial(study, "grillage", "support_spring", 12, tmp_path)
    assert (r["hidden"]["grid"], r["hidden"]["label"]) == (30, "uz")
    assert r["unmatched_step0"] == [1, 4, 7]  # 1-based
    assert r["found"] == ["support_spring:30:uz"] and r["agrees"]
    assert r["model_ratio"] >= 5.0
