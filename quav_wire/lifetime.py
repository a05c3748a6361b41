"""A child process's lifetime: end with the process that started it.

A ground tool or test that starts the plant and the autopilot stops them by PID when it is done; if it
dies first (killed, or crashed in a native library), they would fly on with nobody to stop them. The
starter puts its PID in QUAV_PARENT_PID; the child then asks Linux for SIGTERM when that parent goes
(prctl PR_SET_PDEATHSIG), which both CLIs turn into their normal stop. Elsewhere, and without the
variable, nothing changes.
"""
from __future__ import annotations

import os
import signal
import sys

ENV = "QUAV_PARENT_PID"
_PR_SET_PDEATHSIG = 1
_EARLY: list[int] = []


def catch_stop_signals() -> None:
    """From the first line of a CLI until its run loop installs its own handler: SIGTERM / SIGINT are
    remembered, not fatal. Importing and opening links takes seconds on a loaded host; a stop that comes
    meanwhile becomes a normal stop (complete log, STATS line, exit 0) as soon as the loop starts."""
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, _remember)


def _remember(signum, frame) -> None:
    _EARLY.append(signum)


def early_stop() -> int | None:
    """The first stop signal caught by catch_stop_signals, if any."""
    return _EARLY[0] if _EARLY else None


def parent_env() -> dict[str, str]:
    """The environment entry a starter gives its children."""
    return {ENV: str(os.getpid())}


def end_with_parent() -> bool:
    """Arrange SIGTERM for this process when the starter named by QUAV_PARENT_PID exits; True if set up."""
    raw = os.environ.get(ENV, "")
    if not raw.isdigit() or not sys.platform.startswith("linux"):
        return False
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        return False
    if os.getppid() != int(raw):          # the starter is gone already (it died before the prctl)
        os.kill(os.getpid(), signal.SIGTERM)
    return True
