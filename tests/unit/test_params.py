"""Vehicle parameters: definitions, the store over the configuration, the MAVLink protocol (sans-IO)."""
import math
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config, load_profile
from quav_autopilot.params import ParamFileError, ParamService, ParamStore, load_definitions
from quav_autopilot.params.definitions import MAX_NAME
from quav_autopilot.params.service import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
from quav_autopilot.params.wire import bits_int, int_bits, param_set_message, value_bits
from quav_config import ConfigError

GCS = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)


def make_store(profile: str = "paper") -> ParamStore:
    ctrl = controller_config(overrides=load_profile(profile))
    ap = autopilot_config()
    return ParamStore({"controller": ctrl.raw, "autopilot": ap.raw},
                      {"controller": lambda raw: controller_config(raw, "parameters"),
                       "autopilot": lambda raw: autopilot_config(raw, "parameters")})


def test_definitions_cover_gains_estimator_rates_failsafe_and_home():
    defs = load_definitions()
    names = [d.name for d in defs]
    assert len(names) == len(set(names)) and all(len(n) <= MAX_NAME for n in names)
    for loop, axes in (("POS", "XYZ"), ("ATT", "RPY")):
        for key in ("L1", "L2", "K1", "K2", "EPS"):
            for a in axes:
                assert f"ISMC_{loop}_{key}_{a}" in names
    for n in ("EST_ORDER", "EST_C0", "EST_FEEDBACK", "CTRL_RATE_HZ", "FS_STATE_TO", "HOME_LAT", "HOME_ALT"):
        assert n in names


def test_definitions_refuse_bad_entries_with_the_place_named():
    bad = {"param": [{"name": "lower_case", "config": "controller", "field": "rates.control_hz",
                      "type": "float", "when": "live"}]}
    with pytest.raises(ConfigError, match=r"param\[0\]"):
        load_definitions(bad, "x.toml")
    bad = {"param": [{"name": "A", "config": "controller", "field": "rates.control_hz", "type": "double",
                      "when": "live"}]}
    with pytest.raises(ConfigError, match="type"):
        load_definitions(bad, "x.toml")
    dup = {"param": [{"name": "A", "config": "controller", "field": "rates.control_hz", "type": "float",
                      "when": "live"}] * 2}
    with pytest.raises(ConfigError, match="twice"):
        load_definitions(dup, "x.toml")


def test_values_come_from_the_configuration_the_vehicle_started_with():
    paper, robust = make_store("paper"), make_store("robust")
    assert paper.values["ISMC_ATT_K1_R"] == 220.0 and paper.values["ISMC_ATT_K1_P"] == 200.0
    assert paper.values["ISMC_POS_K2_Z"] == 150.0
    assert robust.values["ISMC_POS_K1_X"] == 10.0 and robust.values["ISMC_ATT_K1_R"] == 40.0
    assert paper.values["EST_ORDER"] == 1 and paper.values["EST_C0"] == 100.0
    assert paper.values["RF_KIND"] == 0 and paper.values["EST_FEEDBACK"] == 0
    assert paper.values["HOME_LAT"] == 473977420 and paper.values["HOME_ALT"] == 488.0
    assert paper.values["CTRL_RATE_HZ"] == 1000.0 and paper.values["FS_STATE_TO"] == 0.1
    # nothing set: the tables come back as they went in
    assert paper.raw("controller") == controller_config(overrides=load_profile("paper")).raw


def test_a_set_writes_the_field_and_the_order_picks_the_coefficients():
    st = make_store()
    assert st.set("ISMC_ATT_K2_Y", 80.0).ok
    assert controller_config(st.raw("controller")).inner.k2 == (100.0, 100.0, 80.0)
    assert st.set("EST_ORDER", 2).ok and st.set("EST_C1", 30.0).ok
    assert controller_config(st.raw("controller")).estimator_coefficients == (100.0, 30.0)
    assert st.set("RF_KIND", 1).ok and controller_config(st.raw("controller")).filter_kind == "filter"
    assert st.set("EST_FEEDBACK", 1).ok and controller_config(st.raw("controller")).estimator_feedback is True
    assert st.set("HOME_LAT", 515000000).ok
    assert autopilot_config(st.raw("autopilot")).home_lla[0] == pytest.approx(51.5)
    assert st.changes == 6


@pytest.mark.parametrize("name, value, why", [
    ("ISMC_POS_K1_X", -5.0, "outside"),
    ("ISMC_POS_K1_X", math.nan, "finite"),
    ("ISMC_POS_K1_X", math.inf, "finite"),
    ("EST_ORDER", 2.5, "integer"),
    ("EST_ORDER", 9, "outside"),
    ("RF_KIND", 4, "outside"),
    ("CTRL_RATE_HZ", 10.0, "outside"),
    ("NOT_A_PARAM", 1.0, "unknown"),
])
def test_a_refused_set_leaves_the_value_and_says_why(name, value, why):
    st = make_store()
    before = dict(st.values)
    r = st.set(name, value)
    assert not r.ok and why in r.reason
    assert st.values == before and st.changes == 0


def test_disarmed_only_parameters_are_refused_while_armed_and_live_ones_are_not():
    st = make_store()
    r = st.set("CTRL_RATE_HZ", 500.0, armed=True)
    assert not r.ok and "disarmed" in r.reason and st.values["CTRL_RATE_HZ"] == 1000.0
    assert st.set("CTRL_RATE_HZ", 1000.0, armed=True).ok      # the same value: nothing changes
    assert st.set("ISMC_ATT_K1_P", 150.0, armed=True).ok


def test_the_configuration_schema_has_the_last_word():
    """A value inside the parameter's own range that the configuration would refuse is refused, with
    the schema's message (here: the fields a definition table may override)."""
    defs = load_definitions({"param": [{"name": "MIX_OMEGA_MIN", "config": "controller",
                                        "field": "mixer.omega_min", "type": "float", "when": "live",
                                        "min": 0.0, "max": 5000.0}]})
    ctrl = controller_config()
    st = ParamStore({"controller": ctrl.raw}, {"controller": lambda raw: controller_config(raw, "parameters")},
                    defs)
    r = st.set("MIX_OMEGA_MIN", 2000.0)                 # above omega_max (1000)
    assert not r.ok and "mixer.omega_min" in r.reason and st.values["MIX_OMEGA_MIN"] == 0.0


def test_save_and_load_round_trip(tmp_path):
    st = make_store()
    st.set("ISMC_POS_K1_Y", 123.5)
    st.set("EST_ORDER", 2)
    f = tmp_path / "vehicle.params"
    assert st.save(f) == len(st)
    fresh = make_store()
    changed = fresh.load(f)
    assert sorted(changed) == ["EST_ORDER", "ISMC_POS_K1_Y"]
    assert fresh.values == st.values


def test_load_reads_qgc_files_and_is_all_or_nothing(tmp_path):
    f = tmp_path / "qgc.params"
    f.write_text("# Onboard parameters\n1\t1\tISMC_ATT_K1_R\t150.0\t9\n1\t1\tEST_ORDER\t2\t6\n")
    st = make_store()
    assert sorted(st.load(f)) == ["EST_ORDER", "ISMC_ATT_K1_R"] and st.values["ISMC_ATT_K1_R"] == 150.0
    for text, where, why in (("ISMC_ATT_K1_R 10\nWHAT 1\n", ":2:", "unknown"),
                             ("ISMC_ATT_K1_R 10\nEST_ORDER x\n", ":2:", "not a number"),
                             ("ISMC_ATT_K1_R 10\nEST_ORDER 99\n", ":2:", "outside"),
                             ("ISMC_ATT_K1_R 10 11\n", ":1:", "NAME VALUE")):
        bad = tmp_path / "bad.params"
        bad.write_text(text)
        st = make_store()
        before = dict(st.values)
        with pytest.raises(ParamFileError, match=why) as e:
            st.load(bad)
        assert where in str(e.value) and str(bad) in str(e.value)
        assert st.values == before
    with pytest.raises(ParamFileError, match="cannot read"):
        make_store().load(tmp_path / "missing.params")


# --- the protocol -------------------------------------------------------------------------------------

class Rig:
    def __init__(self, armed=False):
        self.store = make_store()
        self.armed = armed
        self.changes, self.texts = [], []
        self.svc = ParamService(self.store, armed=lambda: self.armed,
                                on_change=lambda d, old, new, now: self.changes.append((d.name, old, new)),
                                say=lambda text, sev: self.texts.append(text))
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)     # packs what the service answers

    def handle(self, msg):
        msg = GCS.decode(bytearray(msg.pack(mavlink.MAVLink(None, 255, 190))))   # as the vehicle gets it
        out = self.svc.handle(msg, 1.0)
        # through the wire and back, as a GCS sees it
        return [GCS.decode(bytearray(m.pack(self.mav))) for m in out]


def value_of(pv):
    return bits_int(value_bits(pv)) if pv.param_type == MAV_PARAM_TYPE_INT32 else pv.param_value


def test_request_list_streams_every_parameter_paced():
    rig = Rig()
    first = rig.handle(mavlink.MAVLink_param_request_list_message(1, 1))
    assert first and rig.svc.per_tick < len(rig.store)
    assert len(first) == rig.svc.per_tick
    got = list(first)
    while True:
        more = rig.svc.tick(1.0)
        if not more:
            break
        assert len(more) <= rig.svc.per_tick
        got += more
    n = len(rig.store)
    assert [m.param_index for m in got] == list(range(n)) and {m.param_count for m in got} == {n}
    byname = {m.param_id if isinstance(m.param_id, str) else m.param_id.decode(): m for m in got}
    assert byname["EST_ORDER"].param_type == MAV_PARAM_TYPE_INT32
    assert byname["ISMC_ATT_K1_R"].param_type == MAV_PARAM_TYPE_REAL32


def test_read_by_name_and_index_and_unknown_ones():
    rig = Rig()
    (pv,) = rig.handle(mavlink.MAVLink_param_request_read_message(1, 1, b"HOME_LAT", -1))
    assert pv.param_id == "HOME_LAT" and value_of(pv) == 473977420
    i = rig.store.index("ISMC_POS_K2_Z")
    (pv,) = rig.handle(mavlink.MAVLink_param_request_read_message(1, 1, b"", i))
    assert pv.param_id == "ISMC_POS_K2_Z" and pv.param_value == 150.0 and pv.param_index == i
    assert rig.handle(mavlink.MAVLink_param_request_read_message(1, 1, b"NOPE", -1)) == []
    assert rig.handle(mavlink.MAVLink_param_request_read_message(1, 1, b"", 999)) == []
    assert len(rig.texts) == 2 and rig.svc.unknown == 2


def qgc_cache_crc(cache: dict) -> int:
    """QGC's _tryCacheHashLoad over its cache (name -> (MAV_PARAM_TYPE, wire value)), written here bit
    by bit: names in sorted order, each name's bytes then its value's 4 bytes, CRC-32 (reflected
    0xEDB88320) from 0 with no final inversion."""
    import struct

    crc = 0
    for name in sorted(cache):
        ptype, wire = cache[name]
        raw = struct.pack("<f", wire)          # the union's bytes, as they came in PARAM_VALUE
        for byte in name.encode() + raw:
            crc ^= byte
            for _ in range(8):
                crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


@pytest.mark.parametrize("lon_e7", [-5000000, -4194305, -8388607, 85455940, -1220000000])
def test_int_values_whose_bits_are_a_signalling_nan_cross_the_wire_unchanged(lon_e7):
    """HOME_LON -0.5 deg is -5000000 = 0xFFB3B4C0, a signalling-NaN float pattern: through pymavlink's
    float fields it would come back as -805696 (-0.08 deg). Set and echoed, it must stay itself."""
    import struct
    rig = Rig()
    (pv,) = rig.handle(param_set_message((1, 1), "HOME_LON", int_bits(lon_e7), MAV_PARAM_TYPE_INT32))
    assert rig.store.values["HOME_LON"] == lon_e7 and value_of(pv) == lon_e7, rig.texts
    # and the ground tools' own encoder and decoder (quav-gcs param set / get) keep it too
    from gcs_tools.param_client import decode_value, encode_set
    (pv,) = rig.handle(encode_set(GCS, (1, 1), "HOME_LON", lon_e7 + 1, MAV_PARAM_TYPE_INT32))
    assert decode_value(pv).value == lon_e7 + 1 == rig.store.values["HOME_LON"]
    if -8388607 <= lon_e7 <= -4194305:        # the float route really would have lost it
        lossy = struct.unpack("<i", struct.pack("<f", struct.unpack("<f", int_bits(lon_e7))[0]))[0]
        assert lossy != lon_e7


def test_on_board_sets_are_all_or_none_and_broadcast():
    rig = Rig()
    why = rig.svc.set_local({"CAL_GYRO0_XOFF": 0.1, "CAL_GYRO0_YOFF": 5.0}, 1.0)     # Y beyond +-1 rad/s
    assert why and "CAL_GYRO0_YOFF" in why and rig.store.values["CAL_GYRO0_XOFF"] == 0.0 and rig.changes == []
    assert rig.svc.tick(1.0) == []
    assert rig.svc.set_local({"CAL_GYRO0_XOFF": 0.1, "CAL_GYRO0_YOFF": -0.2}, 1.0) is None
    assert [c[0] for c in rig.changes] == ["CAL_GYRO0_XOFF", "CAL_GYRO0_YOFF"]      # flown, as a set is
    sent = {m.param_id: m.param_value for m in rig.svc.tick(1.0)}
    assert sent == pytest.approx({"CAL_GYRO0_XOFF": 0.1, "CAL_GYRO0_YOFF": -0.2})


def test_on_board_sets_can_persist_to_the_parameter_file(tmp_path):
    from quav_autopilot.params.store import read_param_file
    rig = Rig()
    assert rig.svc.set_local({"CAL_ACC0_ZOFF": 0.25}, 1.0, persist=True) is None     # no file: nothing written
    rig.svc.storage_path = str(tmp_path / "vehicle.params")
    assert rig.svc.set_local({"CAL_ACC0_XOFF": -0.5}, 1.0, persist=True) is None
    saved = {name: value for _, name, value in read_param_file(rig.svc.storage_path)}
    assert saved["CAL_ACC0_XOFF"] == -0.5 and saved["CAL_ACC0_ZOFF"] == 0.25 and "written to" in rig.texts[-1]
    rig.svc.storage_path = str(tmp_path / "no" / "such" / "dir.params")      # unwritable: said, not raised
    assert rig.svc.set_local({"CAL_ACC0_YOFF": 0.1}, 1.0, persist=True) is None
    assert rig.store.values["CAL_ACC0_YOFF"] == 0.1 and "param storage" in rig.texts[-1]


def test_hash_check_is_the_crc_a_gcs_computes_over_its_cached_list():
    import struct

    rig = Rig()
    got = rig.handle(mavlink.MAVLink_param_request_list_message(1, 1))
    while more := rig.svc.tick(1.0):
        got += more
    cache = {m.param_id: (m.param_type, m.param_value) for m in got}
    assert "_HASH_CHECK" not in cache and len(cache) == len(rig.store)      # not one of the parameters
    (h,) = rig.handle(mavlink.MAVLink_param_request_read_message(1, 1, b"_HASH_CHECK", -1))
    assert (h.param_id, h.param_type, h.param_index, h.param_count) == ("_HASH_CHECK", 5, 65535, len(rig.store))
    vehicle_hash = struct.unpack("<I", struct.pack("<f", h.param_value))[0]
    assert vehicle_hash == qgc_cache_crc(cache) == rig.svc.param_hash() and vehicle_hash != 0
    assert rig.texts == []                                                  # no "unknown parameter"
    # any change of any value changes it: the cache no longer matches
    rig.handle(mavlink.MAVLink_param_set_message(1, 1, b"ISMC_ATT_K1_R", 151.0, MAV_PARAM_TYPE_REAL32))
    assert rig.svc.param_hash() != vehicle_hash
    # a GCS that loads its cache says so with a PARAM_SET of _HASH_CHECK: the list stops, silently
    first = rig.handle(mavlink.MAVLink_param_request_list_message(1, 1))
    assert len(first) == rig.svc.per_tick
    assert rig.handle(mavlink.MAVLink_param_set_message(1, 1, b"_HASH_CHECK", h.param_value, 5)) == []
    assert rig.svc.tick(1.0) == [] and rig.texts == [] and rig.svc.stats()["cache_hits"] == 1


def test_set_is_applied_and_answered_with_the_value_in_force():
    rig = Rig()
    (pv,) = rig.handle(mavlink.MAVLink_param_set_message(1, 1, b"ISMC_ATT_K1_P", 150.0, MAV_PARAM_TYPE_REAL32))
    assert pv.param_value == 150.0 and rig.changes == [("ISMC_ATT_K1_P", 200.0, 150.0)]
    # refused: the old value goes back out, with the reason
    (pv,) = rig.handle(mavlink.MAVLink_param_set_message(1, 1, b"ISMC_ATT_K1_P", -1.0, MAV_PARAM_TYPE_REAL32))
    assert pv.param_value == 150.0 and "outside" in rig.texts[-1] and len(rig.changes) == 1
    assert rig.handle(mavlink.MAVLink_param_set_message(1, 1, b"BOGUS", 1.0, MAV_PARAM_TYPE_REAL32)) == []
    assert "unknown" in rig.texts[-1]
    assert rig.svc.stats()["sets_accepted"] == 1 and rig.svc.stats()["sets_refused"] == 2


def test_int_parameters_travel_bytewise_and_c_cast_sets_are_understood():
    rig = Rig()
    (pv,) = rig.handle(param_set_message((1, 1), "EST_ORDER", int_bits(2), MAV_PARAM_TYPE_INT32))
    assert value_of(pv) == 2 and rig.store.values["EST_ORDER"] == 2
    (pv,) = rig.handle(mavlink.MAVLink_param_set_message(1, 1, b"EST_ORDER", 3.0, MAV_PARAM_TYPE_INT32))
    assert value_of(pv) == 3                          # 3.0's bits are out of range: C-cast
    (pv,) = rig.handle(mavlink.MAVLink_param_set_message(1, 1, b"EST_ORDER", 1.0, MAV_PARAM_TYPE_REAL32))
    assert value_of(pv) == 1


def test_while_armed_a_disarmed_only_set_is_refused():
    rig = Rig(armed=True)
    (pv,) = rig.handle(mavlink.MAVLink_param_set_message(1, 1, b"CTRL_RATE_HZ", 500.0, MAV_PARAM_TYPE_REAL32))
    assert pv.param_value == 1000.0 and "disarmed" in rig.texts[-1] and rig.changes == []


def test_a_change_the_vehicle_cannot_fly_is_rolled_back():
    rig = Rig()

    def explode(d, old, new, now):
        raise RuntimeError("cannot rebuild")

    rig.svc.on_change = explode
    (pv,) = rig.handle(mavlink.MAVLink_param_set_message(1, 1, b"ISMC_ATT_K1_P", 150.0, MAV_PARAM_TYPE_REAL32))
    assert pv.param_value == 200.0 and rig.store.values["ISMC_ATT_K1_P"] == 200.0
    assert "cannot rebuild" in rig.texts[-1]


def test_preflight_storage_writes_reads_and_resets(tmp_path):
    rig = Rig()
    assert rig.svc.storage(1, 0.0)[0] == 4                 # no file configured: FAILED, says why
    rig.svc.storage_path = str(tmp_path / "vehicle.params")
    rig.store.set("ISMC_POS_K1_X", 111.0)
    assert rig.svc.storage(1, 0.0)[0] == 0                 # write
    rig.store.set("ISMC_POS_K1_X", 222.0)
    result, text = rig.svc.storage(0, 0.0)                 # read: back to the saved value, applied
    assert result == 0 and "1 changed" in text
    assert rig.store.values["ISMC_POS_K1_X"] == 111.0 and rig.changes[-1] == ("ISMC_POS_K1_X", 222.0, 111.0)
    rig.armed = True
    assert rig.svc.storage(2, 0.0)[0] == 2                 # reset refused in flight
    rig.armed = False
    assert rig.svc.storage(2, 0.0)[0] == 0 and rig.store.values["ISMC_POS_K1_X"] == 200.0
    (tmp_path / "vehicle.params").write_text("ISMC_POS_K1_X banana\n")
    before = dict(rig.store.values)
    result, text = rig.svc.storage(0, 0.0)
    assert result == 4 and "not a number" in text and rig.store.values == before


def test_gcs_link_routes_preflight_storage_to_the_service(tmp_path):
    from quav_autopilot.link.gcs import GcsLink
    from quav_autopilot.vehicle import Vehicle
    from quav_autopilot.runtime.supervisor import Supervisor, SupervisorConfig

    rig = Rig()
    link = GcsLink(Vehicle(Supervisor(SupervisorConfig(), lambda *a: None)), params=rig.svc)
    rig.svc.storage_path = str(tmp_path / "p.params")
    vparse = mavlink.MAVLink(None)

    def command(*params):
        p = list(params) + [0.0] * (7 - len(params))
        (msg,) = vparse.parse_buffer(GCS.command_long_encode(1, 1, 245, 0, *p).pack(GCS))
        return [m for m in link.handle(msg, 1.0) if m.get_type() == "COMMAND_ACK"][0].result

    assert command(1.0) == 0 and (tmp_path / "p.params").exists()
    assert command(7.0) == 2                                # not an operation: DENIED
    assert GcsLink(Vehicle(Supervisor(SupervisorConfig(), lambda *a: None))).commands.handlers.get(245) is None


def test_ground_client_downloads_the_list_through_losses():
    """gcs_tools' ParamClient against the vehicle's service, over encoded bytes, dropping every 7th
    PARAM_VALUE: the gaps are re-read by index once the stream goes quiet."""
    from gcs_tools.param_client import ParamClient

    rig = Rig()
    vparse, gparse = mavlink.MAVLink(None), mavlink.MAVLink(None)
    client = ParamClient(GCS, (1, 1))
    now, sent = 0.0, 0
    to_vehicle = client.start_list(now)
    while client.busy and now < 10.0:
        out = []
        for m in to_vehicle:
            for msg in vparse.parse_buffer(bytearray(m.pack(GCS))) or []:
                out += rig.svc.handle(msg, now)
        out += rig.svc.tick(now)
        to_vehicle = []
        for m in out:
            sent += 1
            if sent % 7 == 0:
                continue                          # lost on the way
            for msg in gparse.parse_buffer(bytearray(m.pack(rig.mav))) or []:
                to_vehicle += client.handle(msg, now)
        to_vehicle += client.tick(now)
        now += 0.004
    assert client.ok, client.error
    got = client.by_name()
    assert len(got) == len(rig.store) and sent > len(rig.store)
    assert {n: p.value for n, p in got.items()} == pytest.approx(rig.store.values)
    assert got["HOME_LAT"].value == 473977420


def test_ground_client_gives_up_on_a_silent_vehicle():
    from gcs_tools.param_client import ParamClient

    client = ParamClient(GCS, (1, 1), gap_s=0.3, retries=2)
    client.start_list(0.0)
    t, asks = 0.0, 0
    while client.busy:
        t += 0.1
        asks += len(client.tick(t))
    assert not client.ok and "no parameters" in client.error and asks == 2
