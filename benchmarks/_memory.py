"""Peak resident memory of a benchmark's child process, from /proc (Linux)."""

from __future__ import annotations


def rss_reset() -> bool:
    """Reset this process's peak RSS (VmHWM) to its current RSS; False where /proc lacks it."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def vm(field: str) -> float | None:
    """A ``/proc/self/status`` memory field (``VmRSS``, ``VmHWM``, ...), MB; None if absent."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None
