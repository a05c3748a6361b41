"""`quav-sitl offline` ends with the run's outcome: a vehicle that is lost, pins a rotor, goes non-finite or
hits the ground exits non-zero naming it (scenario files in tests/data/outcomes/, a few simulated seconds
each); a paper run still completes with exit 0."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs_tools.sitl_cli import main

DATA = Path(__file__).parent.parent / "data" / "outcomes"


@pytest.mark.parametrize("scenario, name, code, words, t_max", [
    ("lost.toml", "lost", 4, "lost: truth position error", 1.5),
    ("over_speed.toml", "over-speed", 5, "over-speed: rotor 1 pinned at 1000.0 rad/s", 1.5),
    ("non_finite.toml", "non-finite", 6, "non-finite position (inf, 0.0, -2.0)", 0.01),
    ("ground_impact.toml", "ground-impact", 7, "ground impact at 22.25 m/s > 1 m/s", 0.2),
])
def test_a_failing_offline_run_exits_non_zero_naming_its_outcome(capsys, scenario, name, code, words, t_max):
    assert main(["offline", "--scenario", str(DATA / scenario), "--duration", "5"]) == code
    text = capsys.readouterr().out
    assert f"outcome: {name} (exit {code}): {words}" in text, text
    assert "mission complete" not in text
    assert main(["offline", "--scenario", str(DATA / scenario), "--duration", "5", "--json"]) == code
    s = json.loads(capsys.readouterr().out)
    o = s["outcome"]
    assert o["name"] == name and o["exit_code"] == code and words in o["message"]
    assert 0.0 < o["t_s"] <= t_max and s["duration_s"] == pytest.approx(o["t_s"])   # the run ends there


def test_a_healthy_offline_run_completes_with_exit_0(capsys):
    assert main(["offline", "--scenario", "S5", "--duration", "1", "--json"]) == 0
    o = json.loads(capsys.readouterr().out)["outcome"]
    assert o == {"name": "completed", "exit_code": 0, "t_s": 1.0, "message": "completed: 1 s flown"}


def test_the_thresholds_are_the_scenario_files(tmp_path, capsys):
    """The lost scenario asking for 0.1 s instead of 0.5 s beyond 1 m: it trips 0.4 s earlier."""
    text = (DATA / "lost.toml").read_text() + "[outcome]\nlost_s = 0.1\n"
    (tmp_path / "lost01.toml").write_text(text)
    assert main(["offline", "--scenario", str(tmp_path / "lost01.toml"), "--duration", "5", "--json"]) == 4
    o = json.loads(capsys.readouterr().out)["outcome"]
    assert "> 1 m for 0.1 s at t = 0.805 s (since t = 0.704 s)" in o["message"], o
