"""`quav-gcs report`, `plot` and `compare` on the logs of a real two-process run (`quav-sitl run`)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs_tools.plots import FIGURES, figure_is_png, nonblank_fraction
from gcs_tools.report import compare, format_compare, format_report

pytestmark = pytest.mark.e2e


def _exe(name: str, module: str) -> list[str]:
    exe = Path(sys.executable).with_name(name)
    return [str(exe)] if exe.exists() else [sys.executable, "-m", module]


def run(name: str, module: str, *argv: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run(_exe(name, module) + list(argv), capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """S5 (the paper's disturbance) in lockstep over UDP with a full-rate log, so the report sees every
    control step; a three-item, 16 s mission (the paper's 150 s one takes ~10 s to read back at full rate)."""
    out = tmp_path_factory.mktemp("run")
    mission = out / "three.json"
    mission.write_text(json.dumps([
        {"command": "line", "delta": [1.0, 0.5, -0.5], "duration": 6.0, "hold": 1.0, "yaw": 0.3},
        {"command": "helix", "axis": "z", "advance": -0.5, "radius": 0.3, "angle": 6.283185307179586,
         "duration": 6.0, "hold": 1.0, "yaw": None},
        {"command": "hold", "time": 2.0}]))
    r = run("quav-sitl", "gcs_tools.sitl_cli", "run", "--scenario", "S5", "--free-ports", "--log-rate", "1000",
            "--mission", str(mission), "--out", str(out), "--json")
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
    return out, json.loads((out / "summary.json").read_text())


def test_report_numbers_are_the_runs_summary(flown, tmp_path):
    out, summary = flown
    r = run("quav-gcs", "gcs_tools.cli", "report", str(out), "--format", "json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    whole = rep["mission"]
    assert rep["log_rate_hz"] == 1000.0
    # the same samples as the autopilot's full-rate summary: the same peaks and RMS, to rounding
    for key in ("pos", "vel", "att"):
        assert whole[f"peak_{key}"] == pytest.approx(summary["peak"][key], rel=1e-9, abs=1e-15), key
        assert whole[f"rms_{key}"] == pytest.approx(summary["rms"][key], rel=1e-6, abs=1e-15), key
    assert whole["samples"] == summary["samples"]
    assert whole["rotor_rad_s"]["min"] == pytest.approx(summary["rotor_rad_s"][0])
    assert whole["rotor_rad_s"]["max"] == pytest.approx(summary["rotor_rad_s"][1])
    assert whole["estimator"]["f_e_final"][2] == pytest.approx(summary["final"]["f_e"][2], rel=1e-6)
    # the mission's three items, in order, covering the mission between them
    segs = rep["segments"]
    assert [s["item"] for s in segs] == [0, 1, 2]
    assert sum(s["samples"] for s in segs) == whole["samples"]
    for key in ("peak_pos", "peak_att"):
        for axis in range(3):
            assert max(s[key][axis] for s in segs) == whole[key][axis]
    # the other formats of the same report
    md = format_report(rep, "markdown")
    assert md.count("\n|") >= 12 and "| item 2" in md and "peak e_pos" in md
    assert "whole mission" in format_report(rep, "text")
    c = compare(rep, rep)
    assert c["rows"] and all(row["b_over_a"] == pytest.approx(1.0) for row in c["rows"])
    assert "b/a" in format_compare(c, "markdown")


def test_plot_writes_real_figures(flown, tmp_path):
    out, _ = flown
    r = run("quav-gcs", "gcs_tools.cli", "plot", str(out), "--out", str(tmp_path / "fig"))
    assert r.returncode == 0, r.stderr
    for name in FIGURES:
        path = tmp_path / "fig" / f"{name}.png"
        w, h = figure_is_png(path)
        assert w >= 600 and h >= 300, (name, w, h)
        assert nonblank_fraction(path) > 0.02, name        # axes, curves and labels, not a blank canvas


def test_bad_logs_get_clear_errors(flown, tmp_path):
    out, _ = flown
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a log at all")
    for argv in (["report", str(bad)], ["plot", str(bad), "--out", str(tmp_path)],
                 ["report", str(tmp_path / "missing")], ["compare", str(bad), str(out)],
                 ["report", str(out / "plant.mcap")]):
        r = run("quav-gcs", "gcs_tools.cli", *argv)
        assert r.returncode == 2 and "error:" in r.stderr and "Traceback" not in r.stderr, (argv, r.stderr)
    assert "not an autopilot log" in r.stderr, r.stderr
