"""Signing on the vehicle's GCS link: a GcsLink behind a real GcsEndpoint on loopback, served by the
runner's _service_gcs on simulated time, a signed vehicle and GCS sockets signing (or not) with pymavlink."""
from __future__ import annotations

import os

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from gcs_net import GcsNet  # noqa: E402
from quav_autopilot.cli import open_signing  # noqa: E402
from quav_wire.keyfile import KeyFileError, read_key_file  # noqa: E402
from quav_wire import signing as sg  # noqa: E402

KEY = bytes(range(100, 132))
UNIX_NOW = 1.8e9
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_REQUEST_MESSAGE = 512


class Net(GcsNet):
    """The vehicle's GCS side on loopback (tests/unit/gcs_net.py) with `signing` (a LinkSigning), and
    pymavlink GCSs that sign or not."""

    def __init__(self, key: bytes | None, setup: bool = True):
        super().__init__(signing=sg.LinkSigning(key, crc_extras=sg.crc_extras(),
                                                epoch=sg.timestamp_of_unix(UNIX_NOW)), setup=setup)
        self.gcs_heartbeats: list[float] = []
        self.vehicle.gcs_heartbeat = self.gcs_heartbeats.append     # what the link-loss failsafe hears

    def gcs(self, name, key: bytes | None, sysid=255, ts=None):
        self.sock(name)
        mav = mavlink.MAVLink(None, sysid, 190)
        if key is not None:
            mav.signing.secret_key, mav.signing.sign_outgoing = key, True
            mav.signing.timestamp = sg.timestamp_of_unix(UNIX_NOW) if ts is None else ts
        return mav

    def tell(self, name, mav, msg) -> bytes:
        data = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        self.raw(name, data)
        return data

    def heard(self, name, key: bytes | None = None):
        p = mavlink.MAVLink(None)
        if key is not None:
            p.signing.secret_key = key
        out = []
        for d in self.got[name]:
            try:
                out += p.parse_buffer(d) or []
            except mavlink.MAVError:
                out.append("REFUSED")
        return out


@pytest.fixture
def signed_net():
    net = Net(KEY)
    yield net
    net.close()


def _hb(mav):
    return mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4)


def _arm(mav):
    return mav.command_long_encode(1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def test_a_signed_gcs_is_a_peer_and_is_answered_with_signed_frames(signed_net):
    net = signed_net
    g = net.gcs("gcs", KEY)
    net.tell("gcs", g, _hb(g))
    net.tell("gcs", g, g.command_long_encode(1, 1, MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0))
    net.run(0.5)
    assert len(net.ep.peers) == 1 and net.gcs_heartbeats, "a signed HEARTBEAT registers the GCS"
    msgs = net.heard("gcs", KEY)
    kinds = [m.get_type() for m in msgs]
    assert "COMMAND_ACK" in kinds and "AUTOPILOT_VERSION" in kinds and kinds.count("ATTITUDE") >= 20
    assert all(m.get_signed() for m in msgs), "every frame the vehicle sends is signed (and verifies)"
    assert all(d[2] & sg.SIGNED for d in net.got["gcs"])
    stamps = [sg.frame_timestamp(d) for d in net.got["gcs"]]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert net.signing.accepted == 2 and net.signing.signed_out == len(net.got["gcs"])
    # an unkeyed listener cannot read them as valid with a wrong key
    assert set(net.heard("gcs", bytes(32 * [1]))) == {"REFUSED"}


def test_unsigned_and_badly_signed_frames_are_dropped_counted_and_make_no_peer(signed_net):
    net = signed_net
    u = net.gcs("unsigned", None)
    w = net.gcs("wrong_key", bytes(32 * [9]))
    for name, mav in (("unsigned", u), ("wrong_key", w)):
        net.tell(name, mav, _hb(mav))
        net.tell(name, mav, _arm(mav))
    r = net.gcs("radio", None, sysid=51)
    net.tell("radio", r, r.radio_status_encode(200, 190, 90, 10, 10, 0, 0))   # let through unsigned
    net.run(1.0)
    assert net.signing.refused["unsigned"] == 2 and net.signing.refused["bad_signature"] == 2
    assert net.signing.unsigned_allowed == 1 and net.link.silent == 1        # RADIO_STATUS reached the link
    assert net.ep.peers == {} and net.gcs_heartbeats == [] and net.link.peers == {}
    assert not net.sup.armed and net.link.commands_by_result == {}
    assert net.got["unsigned"] == [] and net.got["wrong_key"] == []          # no answer, no stream


def test_a_replayed_signed_arm_is_refused(signed_net):
    net = signed_net
    g = net.gcs("gcs", KEY)
    net.tell("gcs", g, _hb(g))
    net.run(0.1)
    captured = net.tell("gcs", g, g.command_long_encode(1, 1, MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0))
    net.run(0.1)
    before = net.link.commands_by_result.copy()
    net.gcs("attacker", None)
    net.raw("attacker", captured)
    net.raw("gcs", captured)
    net.run(0.1)
    assert net.signing.refused["replay"] == 2 and net.link.commands_by_result == before


def test_setup_signing_provisions_a_key_while_none_is_set_then_only_signed():
    net = Net(None)
    try:
        g = net.gcs("gcs", None)
        net.tell("gcs", g, _hb(g))
        net.run(0.1)
        assert net.ep.peers and all(not d[2] & sg.SIGNED for d in net.got["gcs"])      # off: as before
        net.got["gcs"].clear()
        net.tell("gcs", g, g.setup_signing_encode(1, 1, list(KEY), sg.timestamp_of_unix(UNIX_NOW) + 500))
        net.run(0.1)
        assert "REFUSED" not in net.heard("gcs", KEY)                   # from then on, all signed
        assert net.signing.key == KEY and net.link.signing_setup == {"accepted": 1, "refused": 0}
        texts = [m.text for m in net.heard("gcs", KEY) if m.get_type() == "STATUSTEXT"]
        assert any("signing on" in t for t in texts)
        net.got["gcs"].clear()
        net.tell("gcs", g, _arm(g))                                     # still unsigned: refused now
        other = list(bytes(32 * [5]))
        net.tell("gcs", g, g.setup_signing_encode(1, 1, other, 1))      # unsigned: cannot change the key
        net.run(0.1)
        assert net.signing.key == KEY and net.signing.refused["unsigned"] == 2
        g.signing.secret_key, g.signing.sign_outgoing = KEY, True
        g.signing.timestamp = net.signing.timestamp + 1
        net.tell("gcs", g, g.setup_signing_encode(1, 1, [0] * 32, 0))   # signed, all zero: signing off
        net.run(0.1)
        assert net.signing.key is None and net.link.signing_setup["accepted"] == 2
        for d in net.got["gcs"] + [b"AUTOPILOT STATS " + str(net.link.link_stats).encode(),
                                   str(net.signing.stats).encode(), str(net.ep.stats).encode()]:
            assert KEY not in d and KEY.hex().encode() not in d
    finally:
        net.close()


def test_setup_signing_refused_from_a_system_not_allowed_and_when_setup_is_off():
    net = Net(None)
    try:
        net.link.authority.slots = lambda: [42, 0, 0, 0]
        g = net.gcs("gcs", None, sysid=7)
        for _ in range(3):
            net.tell("gcs", g, g.setup_signing_encode(1, 1, list(KEY), 1))
        net.run(0.1)
        assert net.signing.key is None and net.link.signing_setup["refused"] == 3
        assert net.link.authority.refused == {"SETUP_SIGNING": 3}
        texts = [m.text for m in net.heard("gcs") if m.get_type() == "STATUSTEXT"]
        assert len([t for t in texts if "signing setup refused" in t]) == 1     # said once, not per message
    finally:
        net.close()
    net = Net(None, setup=False)                     # quav-autopilot --no-signing-setup
    try:
        g = net.gcs("gcs", None)
        net.tell("gcs", g, g.setup_signing_encode(1, 1, list(KEY), 1))
        net.run(0.1)
        assert net.signing.key is None and net.link.unknown_types == {"SETUP_SIGNING": 1}
    finally:
        net.close()


def test_key_file_hex_or_passphrase_and_clear_errors(tmp_path):
    hexfile, phrase, empty = tmp_path / "k.hex", tmp_path / "k.txt", tmp_path / "empty"
    hexfile.write_text(KEY.hex() + "\n")
    phrase.write_text("correct horse\n")
    empty.write_text("\n")
    assert read_key_file(str(hexfile)) == KEY
    import hashlib
    assert read_key_file(str(phrase)) == hashlib.sha256(b"correct horse").digest()
    for bad in (empty, tmp_path / "missing"):
        with pytest.raises(KeyFileError) as exc:
            read_key_file(str(bad))
        assert str(bad) in str(exc.value)
    s = open_signing(str(hexfile), UNIX_NOW)
    assert s.key == KEY and s.epoch == sg.timestamp_of_unix(UNIX_NOW) and KEY.hex() not in repr(s)


def test_quav_sitl_run_passes_the_key_file_to_the_autopilot_and_signs_itself(tmp_path, monkeypatch):
    """`quav-sitl run --signing-key FILE`: the autopilot gets the file, the run's own ground station the
    key (checked without a flight: the processes and the connection are stand-ins)."""
    from gcs_tools import sitl

    started: list = []
    connections: list = []

    class Started(Exception):
        pass

    class FakeProcess:
        def __init__(self, name, argv, log_path):
            started.append((name, argv))

        def stop(self, grace_s=10.0):
            return 0

    def fake_connection(*args, **kw):
        connections.append(kw)
        raise Started

    monkeypatch.setattr(sitl, "Process", FakeProcess)
    monkeypatch.setattr(sitl, "VehicleConnection", fake_connection)
    keyfile = tmp_path / "k"
    keyfile.write_text(KEY.hex())
    options = dict(scenario="S1", out=str(tmp_path / "run"), free_ports=True, quiet=True,
                   controller_set={"estimator.feedback": True})
    with pytest.raises(Started):
        sitl.fly(sitl.SitlOptions(signing_key=str(keyfile), **options))
    argv = dict(started)["autopilot"]
    assert argv[argv.index("--signing-key") + 1] == str(keyfile)
    assert connections[0]["signing_key"] == KEY
    started.clear()
    with pytest.raises(ValueError, match="missing"):            # a bad file: said before anything starts
        sitl.fly(sitl.SitlOptions(signing_key=str(tmp_path / "missing"), **options))
    assert started == []
