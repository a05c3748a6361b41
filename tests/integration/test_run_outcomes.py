"""`quav-sitl offline` ends with the run's outcome: a vehicle that is lost, pins a rotor, goes non-finite or
hits the ground exits non-zero naming it (scenario files in tests/data/outcomes/, a few simulated seconds
each, with the paper's gains, which the table's pushes lose); a paper run still completes with exit 0."""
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
    assert main(["offline", "--scenario", str(DATA / scenario), "--duration", "5", "--profile", "paper"]) == code
    text = capsys.readouterr().out
    assert f"outcome: {name} (exit {code}): {words}" in text, text
    assert "mission complete" not in text
    assert main(["offline", "--scenario", str(DATA / scenario), "--duration", "5", "--json", "--profile", "paper"]) == code
    s = json.loads(capsys.readouterr().out)
    o = s["outcome"]
    assert o["name"] == name and o["exit_code"] == code and words in o["message"]
    assert 0.0 < o["t_s"] <= t_max and s["duration_s"] == pytest.approx(o["t_s"])   # the run ends there


def test_a_healthy_offline_run_completes_with_exit_0(capsys):
    assert main(["offline", "--scenario", "S5", "--duration", "1", "--json", "--profile", "paper"]) == 0
    o = json.loads(capsys.readouterr().out)["outcome"]
    assert o == {"name": "completed", "exit_code": 0, "t_s": 1.0, "message": "completed: 1 s flown"}


def test_the_thresholds_are_the_scenario_files(tmp_path, capsys):
    """The lost scenario asking for 0.1 s instead of 0.5 s beyond 1 m: the same excursion trips 0.4 s earlier."""
    import re

    def outcome(path):
        assert main(["offline", "--scenario", str(path), "--duration", "5", "--json", "--profile", "paper"]) == 4
        o = json.loads(capsys.readouterr().out)["outcome"]
        m = re.search(r"> 1 m for (\S+) s at t = (\S+) s \(since t = (\S+) s\)", o["message"])
        assert m, o
        return tuple(float(x) for x in m.groups())

    text = (DATA / "lost.toml").read_text() + "[outcome]\nlost_s = 0.1\n"
    (tmp_path / "lost01.toml").write_text(text)
    held, at, since = outcome(DATA / "lost.toml")
    held01, at01, since01 = outcome(tmp_path / "lost01.toml")
    assert (held, held01) == (0.5, 0.1) and since01 == since
    assert at - at01 == pytest.approx(0.4, abs=1.5e-3)
