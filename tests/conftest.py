"""Settings for every test tier.

Hypothesis runs without per-example deadlines (CI machines are shared and noisy: speed is
measured in bench/, never asserted in tests) and derandomised, so a run is reproducible.
"""

from __future__ import annotations

import os
import sys

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "stc", deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("stc")


# -- leaving a process that imported bpy ---------------------------------------------------
_exit_status: list[int] = []


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    _exit_status.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config: pytest.Config) -> None:
    """End a run that imported ``bpy`` without running C++ static destructors.

    The bpy 4.5 module can deadlock in one at exit (``GlobalState::~GlobalState``
    destroys a condition variable a Blender worker thread still waits on, seen after
    viewport drawing), so the process would never end. The summary is printed by now;
    leave with pytest's own exit status.
    """
    if "bpy" in sys.modules and _exit_status:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status[-1])
