"""MAVLink 2 signing end to end, in one short real-time flight against a signing vehicle
(`quav-autopilot --signing-key FILE`, a passphrase file):

* an unsigned `quav-gcs arm` gets no answer (exit 1, and the CLI says the vehicle signs);
* a signed frame captured and sent again (from its sender's socket and from another) is refused as a replay;
* MAVProxy, with its `signing key <passphrase>` (the same key: sha256 of the passphrase), uploads a
  short mission, arms and starts it; the vehicle flies it to the end;
* `quav-gcs --signing-key FILE` uploads another mission and starts it; the vehicle flies it to the end;
* the counters (AUTOPILOT STATS gcs_signing) account for the refusals; the key (raw or hex) and the
  passphrase are in no log of the vehicle (autopilot.log, plant.log, both MCAPs) and in no frame it sent.

Real time (speed 1): MAVProxy is a wall-clock program. Skipped without MAVProxy (scripts/install-interop.sh).
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import socket
import time

import pytest

from gcs_tools import cli
from gcs_tools.connection import VehicleConnection
from quav_wire import signing as sg
from quav_wire.transport import free_port

from test_mavproxy import (MAVPROXY_MODULES, mavproxy_argv, mavproxy_installed,  # noqa: F401 (fixture)
                          mavproxy_starts_mission)

pytestmark = pytest.mark.e2e

PASSPHRASE = "quav-e2e-signing-phrase"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()
MAV_CMD_REQUEST_MESSAGE = 512


def quav_gcs(port: int, *argv: str):
    """`quav-gcs --listen 127.0.0.1:PORT ARGV` in this process (the same code as the command, without
    a new interpreter's start-up): (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(["--listen", f"127.0.0.1:{port}", "--connect-timeout", "20", *argv])
    return code, out.getvalue(), err.getvalue()


def _mission(path, dx: float) -> None:
    path.write_text(json.dumps([{"command": "line", "delta": [dx, 0.0, 0.0], "duration": 2.0, "hold": 0.2,
                                 "yaw": 0.0}]))


def test_signed_vehicle_flies_with_mavproxy_and_quav_gcs_refuses_unsigned_and_replayed(
        mavproxy_installed, sitl, processes, tmp_path, capsys):  # noqa: F811
    wall0 = time.monotonic()
    keyfile = tmp_path / "signing.key"
    keyfile.write_text(PASSPHRASE + "\n")
    first, second = tmp_path / "first.json", tmp_path / "second.json"
    _mission(first, 0.3)
    _mission(second, -0.3)
    wpl = tmp_path / "first.txt"
    assert cli.main(["mission", "export", str(first), "--format", "wpl", "-o", str(wpl)]) == 0

    mav_port, my_port, gcs_port = free_port("udp"), free_port("udp"), free_port("udp")
    logs = tmp_path / "logs"
    logs.mkdir()
    vehicle = sitl(scenario="S1", speed=1.0, gcs_ports=[mav_port, my_port, gcs_port], name="sitl",
                   autopilot_args=["--signing-key", str(keyfile), "--out", str(logs / "autopilot.mcap")],
                   plant_args=["--out", str(logs / "plant.mcap")])
    mav = processes("mavproxy", mavproxy_argv() + [         # it takes seconds to start: meanwhile, steps 1-2
        f"--master=udpin:127.0.0.1:{mav_port}", "--no-state", f"--default-modules={MAVPROXY_MODULES}"],
        tmp_path / "mavproxy.log", cwd=tmp_path)
    sent_by_vehicle: list[bytes] = []
    # our watcher signs too (its own system id: a stream of its own), and keeps every datagram it got
    with VehicleConnection(("127.0.0.1", my_port), target_system=1, sysid=250, silence_cap_s=15.0,
                           signing_key=KEY) as v:
        v.check = vehicle.dead
        feed = v.frames.feed
        v.frames.feed = lambda data: (sent_by_vehicle.append(bytes(data)), feed(data))[1]
        assert v.wait_heartbeat(20.0), vehicle.dead() or "no (verified) heartbeat from the signing vehicle"
        assert v.signing_refused == 0 and v.heartbeat.get_signed()

        # 1. an unsigned quav-gcs: it hears the vehicle, its arm is dropped, it says why
        code, out, err = quav_gcs(gcs_port, "--timeout", "1.5", "arm")
        assert code == 1, (out, err)
        assert "no COMMAND_ACK" in err and "signs its messages" in err and "--signing-key" in err, err
        assert not v.armed

        # 2. a signed frame, captured and sent again: the copies are replays
        v.pump(0.0)                          # drain what came while quav-gcs ran (a full buffer drops the answer)
        msg = v.mav.command_long_encode(1, 1, MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        captured = msg.pack(v.mav)           # signed with our newest timestamp (pump may have sent a heartbeat)
        v.mav.seq = (v.mav.seq + 1) % 256
        acks = len(v.acks)
        v.sock.sendto(captured, v.vehicle_addr)
        assert v.wait(lambda: len(v.acks) > acks, 2.0), "the signed original was not answered"
        acks = len(v.acks)
        v.sock.sendto(captured, v.vehicle_addr)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
            other.sendto(captured, v.vehicle_addr)
        v.wait(lambda: False, 0.5)
        assert len(v.acks) == acks, "a replayed frame was answered"

        # 3. MAVProxy (started with the vehicle, unsigned until its key is set) flies the first mission
        pump = lambda: v.pump(0.05)          # noqa: E731
        mav.expect(r"Detected vehicle 1:1", 20.0, idle=pump)
        mav.send(f"signing key {PASSPHRASE}")
        mav.expect(r"Setup signing key", 5.0, idle=pump)
        mavproxy_starts_mission(mav, wpl, pump, 10.0)
        assert v.wait(lambda: v.armed and v.mission_complete(), 10.0), "MAVProxy's mission did not complete"
        x_first = v.latest["LOCAL_POSITION_NED"].x

        # 4. quav-gcs with the key: upload, start, wait for the end
        def ok(*argv) -> str:
            code, out, err = quav_gcs(gcs_port, "--signing-key", str(keyfile), *argv)
            assert code == 0, (argv, out, err, vehicle.dead())
            return out
        assert "uploaded 1 items" in ok("mission", "upload", str(second))
        ok("start")
        v.pump(0.0)
        assert v.wait(lambda: v.latest["MISSION_CURRENT"].mission_state == 5 and   # COMPLETE again
                      abs(v.latest["LOCAL_POSITION_NED"].x) < 0.02, 10.0), "quav-gcs's mission did not complete"
        x_second = v.latest["LOCAL_POSITION_NED"].x
        assert v.signing_refused == 0
    codes = vehicle.stop()
    assert codes == {"autopilot": 0, "plant": 0}, codes
    stats = vehicle.autopilot_stats()
    sig = stats["gcs_signing"]
    assert sig["on"] and sig["refused"]["replay"] >= 2, sig
    assert sig["refused"]["unsigned"] >= 4, sig       # the unsigned arm (4 tries), its and MAVProxy's early heartbeats
    assert sig["refused"]["bad_signature"] == 0 and sig["refused"]["old_stream"] == 0, sig
    assert stats["gcs"]["commands"].get("ACCEPTED", 0) >= 3 and stats["gcs"]["handler_errors"] == 0, stats["gcs"]
    assert abs(x_first - 0.3) < 0.02 and abs(x_second) < 0.02, (x_first, x_second)

    # the key is nowhere: not in the vehicle's logs, not in a frame it sent
    secrets = (KEY, KEY.hex().encode(), KEY.hex().upper().encode(), PASSPHRASE.encode(), str(list(KEY)).encode())
    files = sorted(p for p in (tmp_path / "sitl").iterdir()) + sorted(logs.iterdir())
    assert {p.name for p in files} >= {"autopilot.log", "plant.log", "autopilot.mcap", "plant.mcap"}
    for p in files:
        data = p.read_bytes()
        assert not [s for s in secrets if s in data], p
    mav_log = (tmp_path / "mavproxy.log").read_bytes()
    assert KEY not in mav_log and KEY.hex().encode() not in mav_log
    assert len(sent_by_vehicle) > 500
    unsigned = [d for d in sent_by_vehicle if not d[2] & sg.SIGNED]
    assert unsigned == [], f"{len(unsigned)} unsigned datagrams from the vehicle"
    assert not [d for d in sent_by_vehicle if any(s in d for s in secrets[:2])]
    with capsys.disabled():
        print(f"\n[signing e2e] wall {time.monotonic() - wall0:.1f} s; vehicle frames seen {len(sent_by_vehicle)}, "
              f"all signed; gcs_signing {sig}")
