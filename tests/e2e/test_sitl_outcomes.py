"""`quav-sitl run` (two processes) ends with the run's outcome, judged on the truth: the position error
from the plant's truth log against the autopilot's setpoint log, the rest by the plant itself; a short
one-line mission (tests/data/outcomes/short_line.json, 4 s) keeps each run to a few seconds."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs_tools.sitl import SitlOptions, fly
from gcs_tools.sitl_cli import main

DATA = Path(__file__).parent.parent / "data" / "outcomes"
SHORT = str(DATA / "short_line.json")


@pytest.mark.parametrize("scenario, name, code, words", [
    ("lost.toml", "lost", 4, "lost: truth position error"),            # judged from the two logs
    ("ground_impact.toml", "ground-impact", 7, "ground impact at 22.25 m/s > 1 m/s"),   # by the plant
])
def test_a_failing_two_process_run_exits_non_zero_naming_its_outcome(tmp_path, capsys, scenario, name, code, words):
    out = tmp_path / "run"
    assert main(["run", "--scenario", str(DATA / scenario), "--mission", SHORT, "--free-ports",
                 "--out", str(out), "--profile", "paper"]) == code
    text = capsys.readouterr().out
    assert f"outcome: {name} (exit {code}): {words}" in text, text
    assert "mission complete" not in text and f"mission did NOT complete: {words}" in text
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"]["name"] == name and s["outcome"]["exit_code"] == code and not s["completed"]
    assert s["truth_check"]["judged"]
    if name == "lost":                 # the plant pins a rotor later; the logs show the loss first
        assert s["outcome"]["t_s"] < s["plant_stats"]["outcome"]["t_s"] < 3.0
        assert s["truth_check"]["max_position_error_m"] > 10.0
    else:
        assert s["plant_exit"] == code and s["plant_stats"]["outcome"] == s["outcome"]


def test_a_mission_not_done_in_time_is_a_timeout(tmp_path):
    status, s = fly(SitlOptions(scenario="S1", mission=SHORT, mission_timeout_s=1.0, free_ports=True,
                                out=str(tmp_path / "run"), quiet=True))
    assert status == 3 and s["outcome"]["name"] == "timeout" and not s["completed"]
    assert s["outcome"]["message"] == "timeout: mission not done within 1 s of vehicle time"
    assert s["truth_check"]["judged"] and s["truth_check"]["max_position_error_m"] < 1e-3


def test_a_short_healthy_mission_completes(tmp_path):
    status, s = fly(SitlOptions(scenario="S1", mission=SHORT, free_ports=True, out=str(tmp_path / "run"),
                                quiet=True))
    assert status == 0 and s["completed"] and s["outcome"]["name"] == "completed", s.get("error")
    assert s["truth_check"]["samples"] > 350 and s["truth_check"]["max_position_error_m"] < 1e-3
