"""Shared by every test layer: the offline loop's reference runs, each flown once per session."""
from __future__ import annotations

from pathlib import Path

import pytest

from gcs_tools.offline import build_run, fly
from quav_autopilot.api import load_mission


@pytest.fixture(scope="session")
def offline_reference():
    """f(scenario, mission=None) -> the offline loop's summary of the scenario (inertia "as-simulated") on a
    mission .toml (None: the paper mission). Flown once per session: the two-process and the in-process
    tests compare with the same run instead of each flying it again."""
    cache: dict = {}

    def get(scenario: str, mission: Path | None = None) -> dict:
        key = (scenario, None if mission is None else str(mission))
        if key not in cache:
            cache[key] = fly(build_run(scenario, "as-simulated",
                                       mission=None if mission is None else load_mission(mission)))
        return cache[key]
    return get


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "serial: runs after the parallel part, alone (it flies at wall-clock speed, where another "
        "test's load would change what it measures, or it binds fixed shared ports)")
