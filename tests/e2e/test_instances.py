"""Two vehicles side by side: `--instance N` gives sysid N+1 and offsets every port (and scopes the
Zenoh keys), so two plant/autopilot pairs fly at once without hearing each other."""
from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from gcs_tools.sitl import SitlOptions, _ports, fly

pytestmark = [pytest.mark.e2e, pytest.mark.serial]


def test_two_instances_fly_at_once_without_interfering(tmp_path):
    # the instances' own default ports (14600+N, 7447+N, 18570+N, 14540+N, 4560+N), not free ones:
    # this is the scheme users get; 41 and 42 keep clear of the defaults of instance 0
    runs = {41: "udp", 42: "zenoh"}
    mission = tmp_path / "short.json"                # 8 s of flying, not the paper's 150 s
    mission.write_text(json.dumps([
        {"command": "line", "delta": [1.0, 0.5, -0.5], "duration": 6.0, "hold": 1.0, "yaw": 0.3},
        {"command": "hold", "time": 1.0}]))
    opts = {n: SitlOptions(scenario="S1", transport=t, instance=n, out=str(tmp_path / f"i{n}"), quiet=True,
                           mission=str(mission), mission_timeout_s=30.0, spin_us=0.0)
            for n, t in runs.items()}
    p41, p42 = _ports(opts[41]), _ports(opts[42])
    assert len({p41.plant, p41.gcs_vehicle, p41.gcs_listen, p42.plant, p42.gcs_vehicle, p42.gcs_listen}) == 6
    results: dict[int, tuple] = {}
    seen: dict[int, dict] = {}

    def status_of(n: int):
        """quav-gcs on the shared GCS port 14550 (every vehicle sends there), picking vehicle N by --instance."""
        def during(v, pids):
            exe = Path(sys.executable).with_name("quav-gcs")
            r = subprocess.run([str(exe), "status", "--instance", str(n), "--json", "--connect-timeout", "20"],
                               capture_output=True, text=True, timeout=60)
            assert r.returncode == 0, r.stderr
            seen[n] = json.loads(r.stdout)
        return during

    opts[42].during_flight = status_of(42)

    def one(n: int) -> None:
        results[n] = fly(opts[n])

    threads = [threading.Thread(target=one, args=(n,)) for n in runs]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=600)
    assert set(results) == set(runs), "a flight did not finish"
    for n, (status, s) in results.items():
        assert status == 0 and s["completed"], (n, s.get("error"))
        assert s["autopilot_exit"] == 0 and s["plant_exit"] == 0
        ap = s["autopilot_stats"]
        assert ap["wrong_sysid"] == 0 and ap["gcs"]["not_for_us"] == 0, (n, ap["wrong_sysid"], ap["gcs"])
        assert ap["hil_parser"]["bad_crc"] == 0
        assert s["plant_stats"]["dropped"]["wrong_sysid"] == 0
        assert s["sim_s"] == pytest.approx(8.0, abs=0.1)
        assert s["autopilot_stats"]["gcs"]["sent_types"]["MISSION_ITEM_REACHED"] == 2
    assert seen[42]["sysid"] == 43 and seen[42]["armed"] and seen[42]["mode"] in ("mission", "hold"), seen
    # the same flight for both (to the micrometre: the start instant follows the GCS's wall-clock
    # command, so the hold before it lasts a little more or less in each run)
    (_, a), (_, b) = results[41], results[42]
    for key, tol in (("pos", 1e-6), ("att", 1e-5)):
        assert a["peak"][key] == pytest.approx(b["peak"][key], abs=tol), (a["peak"], b["peak"])
    assert max(a["peak"]["pos"]) < 1e-3
