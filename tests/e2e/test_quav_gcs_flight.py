"""quav-gcs (the installed command, one process per call) flies the two-process SITL as fast as lockstep
goes: upload a short mission file, download it back, arm, start, status, wait for the end on the
vehicle's clock, land, wait for the automatic disarm. Refusals come back as exit 1 with the vehicle's
reason; every process is stopped by PID by the `sitl` fixture."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs_tools import mission_files as mf
from quav_wire.transport import free_port

pytestmark = pytest.mark.e2e


def quav_gcs(port: int, *argv: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("quav-gcs")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "gcs_tools.cli"]
    return subprocess.run(cmd + ["--listen", f"127.0.0.1:{port}", "--connect-timeout", "20", *argv],
                          capture_output=True, text=True, timeout=timeout)


def test_quav_gcs_flies_a_short_mission_lands_and_disarms(sitl, tmp_path):
    mission = tmp_path / "short.json"
    mission.write_text(json.dumps([
        {"command": "line", "delta": [0.5, 0.25, 0.0], "duration": 20.0, "hold": 0.5, "yaw": 0.0},
        {"command": "hold", "time": 1.0}]))
    port = free_port("udp")
    vehicle = sitl(scenario="S1", speed=0.0, gcs_ports=[port])

    def ok(*argv, **kw) -> str:
        r = quav_gcs(port, *argv, **kw)
        assert r.returncode == 0, (argv, r.returncode, r.stdout, r.stderr, vehicle.dead())
        return r.stdout

    def status() -> dict:
        return json.loads(ok("status", "--json"))

    assert status()["mission"]["state"] == "NO_MISSION"
    r = quav_gcs(port, "start")
    assert r.returncode == 1 and "not armed" in r.stderr, r
    assert "uploaded 2 items" in ok("mission", "upload", str(mission))
    down = tmp_path / "down.txt"
    ok("mission", "download", "-o", str(down))
    key = lambda it: (it.seq, it.frame, it.command, it.x, it.y, it.z, it.param1, it.param2)  # noqa: E731
    assert [key(it) for it in mf.read_mission_file(down)] == [key(it) for it in mf.read_mission_file(mission)]
    assert "armed" in ok("arm")
    ok("start")
    d = status()
    assert d["mode"] == "mission" and d["armed"] and d["mission"]["state"] == "ACTIVE", d
    # the live view, scriptable: one JSON line per refresh, on the vehicle's clock
    lines = ok("status", "--watch", "--count", "3", "--interval", "0.5", "--json").splitlines()
    snaps = [json.loads(x) for x in lines]
    assert len(snaps) == 3
    times = [x["vehicle_time_s"] for x in snaps]
    assert all(b - a >= 0.5 for a, b in zip(times, times[1:])), times
    fractions = [x["plan_progress"]["fraction"] for x in snaps]
    assert all(0.0 < a < b <= 1.0 for a, b in zip(fractions, fractions[1:])), fractions
    assert all(x["tracking"]["position_error_norm_m"] < 0.01 for x in snaps), snaps[-1]["tracking"]
    assert snaps[-1]["tracking"]["f_hat_n"] is not None and snaps[-1]["battery"]["remaining_pct"] > 90
    text = ok("status", "--watch", "--count", "1")
    assert "plan       [" in text and "error      |e|" in text and "wrench     f_hat" in text, text
    r = quav_gcs(port, "disarm")
    assert r.returncode == 1 and "refusing to disarm in the air" in r.stderr, r
    assert ok("wait", "--for", "complete", "--timeout", "30").startswith("complete at vehicle time")
    ok("wait", "--for", "hold", "--timeout", "5")
    d = status()
    assert d["mission"]["state"] == "COMPLETE" and d["mode"] == "hold", d
    x, y, z = d["position_ned_m"]
    assert abs(x - 0.5) < 0.01 and abs(y - 0.25) < 0.01 and abs(z + 2.0) < 0.01, d
    ok("land")
    ok("wait", "--for", "disarmed", "--timeout", "60")
    d = status()
    assert d["armed"] is False and d["landed_state"] == "ON_GROUND", d
    assert d["position_ned_m"][2] > -0.15, d
    codes = vehicle.stop()
    assert codes == {"autopilot": 0, "plant": 0}, codes


def test_quav_gcs_lists_gets_sets_saves_and_loads_parameters(sitl, tmp_path):
    from quav_autopilot.params import load_definitions

    port = free_port("udp")
    vehicle = sitl(scenario="S1", speed=0.0, gcs_ports=[port], autopilot_args=["--profile", "paper"])  # Table VI

    def run(*argv):
        return quav_gcs(port, "param", *argv)

    def ok(*argv) -> str:
        r = run(*argv)
        assert r.returncode == 0, (argv, r.returncode, r.stdout, r.stderr, vehicle.dead())
        return r.stdout

    listed = json.loads(ok("list", "--json"))
    assert set(listed) == {d.name for d in load_definitions()}
    assert listed["ISMC_POS_K2_Z"] == 150.0 and listed["EST_ORDER"] == 1 and listed["HOME_LAT"] == 473977420
    assert ok("get", "ISMC_ATT_K1_P").split() == ["ISMC_ATT_K1_P", "200"]
    assert "ISMC_ATT_K1_P = 175" in ok("set", "ISMC_ATT_K1_P", "175")
    assert "EST_ORDER = 2 (INT32)" in ok("set", "EST_ORDER", "2")
    # refusals: exit 1 with the vehicle's reason; the value stays
    r = run("set", "ISMC_ATT_K1_P", "-1")
    assert r.returncode == 1 and "refused, still 175" in r.stderr and "outside" in r.stderr, r
    r = run("set", "NO_SUCH", "1")
    assert r.returncode == 1 and "no parameter 'NO_SUCH'" in r.stderr, r
    r = run("set", "EST_ORDER", "2.5")
    assert r.returncode == 2 and "integer" in r.stderr, r
    saved = tmp_path / "saved.params"
    assert "saved" in ok("save", str(saved))
    text = saved.read_text()
    assert "ISMC_ATT_K1_P\t175\n" in text and "EST_ORDER\t2\n" in text
    # a QGC-format file loads; a bad one is refused before any connection, naming the line
    qgc = tmp_path / "qgc.params"
    qgc.write_text("1\t1\tISMC_ATT_K1_P\t190.0\t9\n1\t1\tMIS_TAKEOFF_ALT\t3.0\t9\n")
    out = ok("load", str(qgc))
    assert "ISMC_ATT_K1_P = 190" in out and "MIS_TAKEOFF_ALT = 3" in out
    bad = tmp_path / "bad.params"
    bad.write_text("ISMC_ATT_K1_P 190\nMIS_TAKEOFF_ALT lots\n")
    r = run("load", str(bad))
    assert r.returncode == 2 and f"{bad}:2" in r.stderr and "not a number" in r.stderr, r
    assert json.loads(ok("list", "--json"))["ISMC_ATT_K1_P"] == 190.0
    assert vehicle.stop() == {"autopilot": 0, "plant": 0}
