"""The one rule for test data read from files that give no noise model.

A test file (test.json, UFF) and its case file may leave out both ``sigma_omega``
(Eq. A1) and ``expected_mac`` (Eq. A2).  Treated as perfect data (Q_i = I) the
weights are relative, not variances: the prior dominates and the estimates barely
move.  Every command therefore reads such data with the paper's Appendix noise,
σ_ω² = 0.1140 (rad/s)² and E[MAC] = 0.999, and says so in one line
(:func:`default_noise`, :func:`state_noise`).  The rule is applied where test data are
read from files (the case reader, ``discover --test``); a :class:`TestModes` built in Python keeps
the noise model it is given, so perfect data with relative weights stay available
through the API, and a case file says ``sigma_omega = 0`` to ask for them.
"""

from __future__ import annotations

from dataclasses import replace

from .modes import TestModes
from .synthetic import appendix_noise

__all__ = ["APPENDIX_EXPECTED_MAC", "APPENDIX_SIGMA_OMEGA", "default_noise", "noise_note",
           "state_noise"]

#: The Appendix's frequency noise, rad/s: σ_ω = √0.1140 (Eq. A1).
APPENDIX_SIGMA_OMEGA, APPENDIX_EXPECTED_MAC = appendix_noise(1.0)


def noise_note(sigma_omega: float, expected_mac: float) -> str:
    """The one line that states the rule's values."""
    return (f"test data give no noise model: using sigma_omega={sigma_omega:.4g} rad/s, "
            f"expected_mac={expected_mac:.4g} (Alvin 1997, Appendix); set them in the test "
            "data to override")


def default_noise(test: TestModes) -> tuple[TestModes, str | None]:
    """The test data with the Appendix noise when they carry no noise model.

    Parameters
    ----------
    test : TestModes
        As read from a file (and its case file's noise keys, if any, applied).

    Returns
    -------
    test : TestModes
        ``test`` itself when it has ``sigma_omega`` or ``expected_mac``; otherwise a
        copy with σ_ω = √0.1140 rad/s (Eq. A1) and E[MAC] = 0.999 (Eq. A2), marked
        ``meta["noise_note"]``, the note, which a command states once on stderr.
    note : str or None
        The one line saying so (:func:`noise_note`), ``None`` when nothing changed.
    """
    if not test.perfect:
        return test, None
    note = noise_note(APPENDIX_SIGMA_OMEGA, APPENDIX_EXPECTED_MAC)
    out = replace(test, sigma_omega=APPENDIX_SIGMA_OMEGA, expected_mac=APPENDIX_EXPECTED_MAC,
                  meta={**test.meta, "noise_note": note})
    return out, note


def state_noise(test: TestModes, where: object = "") -> None:
    """Print the rule's note of ``test`` (if it got the Appendix noise) as one stderr line.

    A command calls it once, after its input checks, so that a refused input still
    ends with one line.
    """
    import sys

    note = test.meta.get("noise_note")
    if note:
        print(f"note: {where}: {note}" if where else f"note: {note}", file=sys.stderr)
