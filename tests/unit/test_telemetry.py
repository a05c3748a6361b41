"""quav_telemetry: MCAP log writer/reader (round trips, NaN handling, sim time, schema, errors, memory)."""
from __future__ import annotations

import json
import math
import os
import random
import tracemalloc

import numpy as np
import pytest
from mcap.reader import make_reader

from quav_telemetry import (Field, LogReadError, LogWriter, TruncatedLogError, json_schema, parse_fields,
                            read_log)

SPEC = {"t": "float", "thrust": "float", "tau": 3, "omega": 4, "mode": "str", "n": "int", "armed": "bool"}


def raw_messages(path, topic=None):
    """(log_time, publish_time, sequence, text) through mcap's own reader (independent of ours)."""
    with open(path, "rb") as f:
        r = make_reader(f)
        return [(m.log_time, m.publish_time, m.sequence, m.data.decode())
                for _s, _c, m in r.iter_messages(topics=[topic] if topic else None, log_time_order=False)]


def strict_json(text):
    """json.loads that refuses the NaN / Infinity extensions Python would otherwise accept."""
    def bad(tok):
        raise ValueError(f"non-standard JSON constant {tok}")
    return json.loads(text, parse_constant=bad)


# ---------------------------------------------------------------- a small JSON-Schema checker

def _type_ok(value, t):
    if isinstance(t, list):
        return any(_type_ok(value, x) for x in t)
    return {"number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
            "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
            "string": lambda v: isinstance(v, str),
            "boolean": lambda v: isinstance(v, bool),
            "null": lambda v: v is None,
            "array": lambda v: isinstance(v, list),
            "object": lambda v: isinstance(v, dict)}[t](value)


def schema_errors(schema, value, where="$"):
    """The subset of JSON Schema the generated schemas use; jsonschema when installed."""
    try:
        import jsonschema  # noqa: F401
    except ImportError:
        pass
    else:  # pragma: no cover - not installed in the project venv
        v = jsonschema.Draft202012Validator(schema)
        return [e.message for e in v.iter_errors(value)]
    errs = []
    if "type" in schema and not _type_ok(value, schema["type"]):
        return [f"{where}: {value!r} is not {schema['type']}"]
    if isinstance(value, dict):
        props = schema.get("properties", {})
        for k in schema.get("required", []):
            if k not in value:
                errs.append(f"{where}: missing {k}")
        for k, v in value.items():
            if k in props:
                errs += schema_errors(props[k], v, f"{where}.{k}")
            elif schema.get("additionalProperties") is False:
                errs.append(f"{where}: unexpected {k}")
    if isinstance(value, list):
        if "minItems" in schema and len(value) < schema["minItems"]:
            errs.append(f"{where}: fewer than {schema['minItems']} items")
        if "maxItems" in schema and len(value) > schema["maxItems"]:
            errs.append(f"{where}: more than {schema['maxItems']} items")
        for i, v in enumerate(value):
            errs += schema_errors(schema.get("items", {}), v, f"{where}[{i}]")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if "minimum" in schema and value < schema["minimum"]:
            errs.append(f"{where}: below minimum")
        if "maximum" in schema and value > schema["maximum"]:
            errs.append(f"{where}: above maximum")
    return errs


def check_schema_shape(schema, fields, nullable=False):
    assert schema["type"] == "object"
    assert list(schema["properties"]) == [f.name for f in fields]
    assert schema["required"] == [f.name for f in fields]
    num = ["number", "null"] if nullable else "number"
    for f in fields:
        p = schema["properties"][f.name]
        if f.is_vector:
            assert p["type"] == "array" and p["items"] == {"type": num}
            assert p["minItems"] == p["maxItems"] == f.kind
        else:
            want = {"float": num, "int": ["integer", "null"] if nullable else "integer",
                    "str": "string", "bool": "boolean"}[f.kind]
            assert p["type"] == want
    json.dumps(schema)  # serialisable


# ---------------------------------------------------------------- round trip

def test_round_trip_every_field_kind(tmp_path):
    rng = random.Random(1)
    rows = []
    for i in range(300):
        rows.append((rng.uniform(-1e3, 1e3), rng.choice([0.1, -0.0, 5e-324, 1.7976931348623157e308, rng.random()]),
                     tuple(rng.gauss(0, 1) for _ in range(3)), [rng.random() * 10 ** rng.randint(-300, 300) for _ in range(4)],
                     rng.choice(["MISSION", "HOLD", 'quo"te\\back\nnl', "ünï ✈", "NAN INFO nan inf", ""]),
                     rng.choice([0, -1, 2 ** 62, -(2 ** 63), i]), bool(i % 3)))
    path = tmp_path / "sub" / "dir" / "rt.mcap"  # parents are created
    with LogWriter(path) as log:
        ch = log.channel("/ap/control", SPEC, description="all kinds")
        for i, r in enumerate(rows):
            ch.write(i * 1e-3, r)
        # numpy inputs on the fast path
        ch.write(1.0, (np.float64(0.25), np.float32(0.5), np.array([1.0, 2.0, 3.0]), np.arange(4.0),
                       "NP", np.int64(7), np.bool_(True)))
        assert ch.count == 301 and ch.nonfinite == 0
    data = read_log(path)
    assert data.topics == ["/ap/control"] and not data.truncated
    s = data.series("/ap/control")
    assert s["t"].dtype == np.float64 and s["t"].shape == (301,)
    assert s["tau"].shape == (301, 3) and s["omega"].shape == (301, 4)
    assert s["n"].dtype == np.int64 and s["armed"].dtype == bool
    for i, r in enumerate(rows):  # bit-exact floats
        assert s["t"][i] == r[0] and s["thrust"][i] == r[1]
        assert tuple(s["tau"][i]) == r[2] and list(s["omega"][i]) == r[3]
        assert s["mode"][i] == r[4] and s["n"][i] == r[5] and s["armed"][i] == r[6]
    assert (s["t"][-1], s["thrust"][-1], s["mode"][-1], s["n"][-1]) == (0.25, 0.5, "NP", 7)
    assert list(s["omega"][-1]) == [0.0, 1.0, 2.0, 3.0] and bool(s["armed"][-1])
    np.testing.assert_array_equal(s["log_time_s"], data.times("/ap/control"))
    t0, m0 = next(data.messages("/ap/control"))
    assert t0 == 0.0 and m0["tau"] == list(rows[0][2]) and isinstance(m0["thrust"], float)
    # every stored message is strict JSON, and our reader agrees with mcap's reader
    raw = raw_messages(path)
    assert len(raw) == 301
    for (lt, _pt, _seq, text), (t, m) in zip(raw, data.messages("/ap/control")):
        assert strict_json(text) == m and lt / 1e9 == t


def test_other_compressions_and_single_field(tmp_path):
    for comp in ("lz4", "none"):
        p = tmp_path / f"{comp}.mcap"
        with LogWriter(p, compression=comp, chunk_size=4096) as log:
            one = log.channel("/one", {"x": "float"})
            v1 = log.channel("/v1", {"v": 1})
            txt = log.channel("/txt", {"s": "str"})
            for i in range(500):
                one.write(i * 0.01, (i * 0.5,))
                v1.write(i * 0.01, ([i],))
                txt.write(i * 0.01, (f"#{i}",))
        d = read_log(p)
        np.testing.assert_array_equal(d.series("/one")["x"], np.arange(500) * 0.5)
        assert d.series("/v1")["v"].shape == (500, 1)
        assert d.series("/txt")["s"][-1] == "#499"


# ---------------------------------------------------------------- NaN / inf

def test_nonfinite_become_null_and_are_counted(tmp_path):
    nan, inf = float("nan"), float("inf")
    path = tmp_path / "nan.mcap"
    with LogWriter(path) as log:
        ch = log.channel("/c", {"a": "float", "v": 3, "k": "int", "s": "str"})
        ch.write(0.0, (1.0, (1.0, 2.0, 3.0), 1, "ok"))
        ch.write(0.1, (nan, (inf, 2.0, -inf), 2, "x"))          # 3 non-finite
        ch.write(0.2, (np.float64("nan"), np.array([1.0, np.nan, 3.0]), nan, "NAN"))  # 3 (one an int)
        ch.write_ns(300_000_000, (-inf, (0.0, 0.0, 0.0), 3, "INF"))  # 1
        assert ch.count == 4 and ch.nonfinite == 7
        log.event("/ev", 0.2, {"x": nan, "nested": [1.0, inf, {"y": -inf}], "arr": np.array([np.nan, 1.0])})
        assert log.nonfinite_count == 11
    texts = [x[3] for x in raw_messages(path)]
    objs = [strict_json(t) for t in texts]  # all valid, standard JSON
    assert objs[1] == {"a": None, "v": [None, 2, None], "k": 2, "s": "x"}
    assert objs[2] == {"a": None, "v": [1, None, 3], "k": None, "s": "NAN"}
    assert objs[3]["a"] is None and objs[3]["s"] == "INF"
    assert objs[4] == {"x": None, "nested": [1.0, None, {"y": None}], "arr": [None, 1.0]}
    data = read_log(path)
    assert data.nonfinite == {"/c": 7, "/ev": 4}
    s = data.series("/c")
    assert np.isnan(s["a"][1]) and np.isnan(s["a"][2]) and s["a"][0] == 1.0
    assert np.isnan(s["v"][1, 0]) and s["v"][1, 1] == 2.0 and np.isnan(s["v"][2, 1])
    assert s["k"].dtype == np.float64 and np.isnan(s["k"][2]) and s["k"][3] == 3.0  # int column with null


# ---------------------------------------------------------------- time base

def test_log_time_is_the_given_sim_time(tmp_path):
    path = tmp_path / "t.mcap"
    times = [0.0, 0.001, 0.002, 1.5, 3600.000001, 12345.678901234]
    with LogWriter(path) as log:
        ch = log.channel("/c", {"x": "float"})
        for t in times:
            ch.write(t, (t,))
        ch.write_ns(2 ** 60, (0.0,))  # integer ns path, exact
        log.event("/e", 7.25, {"k": 1})
    raw = raw_messages(path, "/c")
    assert [r[0] for r in raw] == [round(t * 1e9) for t in times] + [2 ** 60]
    assert all(lt == pt for lt, pt, _s, _d in raw)                       # publish_time = log_time
    assert [r[2] for r in raw] == list(range(len(times) + 1))           # per-channel sequence
    assert raw_messages(path, "/e")[0][:2] == (7_250_000_000, 7_250_000_000)
    data = read_log(path)
    np.testing.assert_array_equal(data.times_ns("/c"), [round(t * 1e9) for t in times] + [2 ** 60])
    with LogWriter(tmp_path / "bad_t.mcap") as log:
        ch = log.channel("/c", {"x": "float"})
        for bad in (-0.001, float("nan"), float("inf"), "1.0", None):
            with pytest.raises((ValueError, TypeError), match="/c"):
                ch.write(bad, (1.0,))
        with pytest.raises(ValueError, match="/c"):
            ch.write_ns(-1, (1.0,))
        with pytest.raises(TypeError, match="/c"):
            ch.write_ns(1.5, (1.0,))
        with pytest.raises(ValueError, match="/c"):
            ch.write(1e12, (1.0,))  # beyond uint64 ns
        assert ch.count == 0


# ---------------------------------------------------------------- schema

def test_schema_shape_and_messages_conform(tmp_path):
    fields = parse_fields(SPEC)
    path = tmp_path / "s.mcap"
    rng = random.Random(3)
    with LogWriter(path) as log:
        ch = log.channel("/c", SPEC, units={"thrust": "N", "tau": "N m"})
        for i in range(50):
            ch.write(i, (rng.random(), rng.random(), (1.0, 2.0, 3.0), (0, 0, 0, 1), "M", i, True))
        pose = log.pose_channel("/pose")
        pose.write(0.5, (1.0, 2.0, -3.0), (0.5, 0.5, -0.5, 0.5))
        log.frame_transform(0.0)
        log.path_channel("/ref").write(0.0, [(0, 0, 0), (1, 2, -3)])
        log.event("/ev", 1.0, {"kind": "mode"})
    data = read_log(path)
    schema = data.schema("/c")
    check_schema_shape(schema, fields)
    assert schema["properties"]["thrust"]["description"] == "[N]"
    assert data.channels["/c"].schema_encoding == "jsonschema" and data.channels["/c"].message_encoding == "json"
    assert data.channels["/c"].fields == fields
    for topic in data.topics:
        sch = data.schema(topic)
        assert sch["type"] == "object" and isinstance(sch["properties"], dict)  # what Foxglove needs
        for _t, msg in data.messages(topic):
            assert schema_errors(sch, msg) == [], topic
    assert data.channels["/pose"].schema_name == "foxglove.PoseInFrame"
    assert data.channels["/ref"].schema_name == "foxglove.PosesInFrame"
    assert data.channels["/tf"].schema_name == "foxglove.FrameTransform"
    _t, p = next(data.messages("/pose"))
    assert p["pose"]["orientation"] == {"x": 0.5, "y": -0.5, "z": 0.5, "w": 0.5}  # (w,x,y,z) -> x,y,z,w
    assert p["timestamp"] == {"sec": 0, "nsec": 500_000_000} and p["frame_id"] == "ned"


def test_nullable_schema_makes_nan_rows_conform(tmp_path):
    path = tmp_path / "n.mcap"
    with LogWriter(path, nullable_schema=True) as log:
        ch = log.channel("/c", {"a": "float", "v": 2, "k": "int"})
        ch.write(0.0, (float("nan"), (1.0, float("inf")), 1))
    data = read_log(path)
    check_schema_shape(data.schema("/c"), parse_fields({"a": "float", "v": 2, "k": "int"}), nullable=True)
    for _t, msg in data.messages("/c"):
        assert schema_errors(data.schema("/c"), msg) == []
    # ... and with the default (viewer-friendly) schema, only the nulls are outside it
    default = json_schema("c", parse_fields({"a": "float"}))
    assert schema_errors(default, {"a": 1.5}) == [] and schema_errors(default, {"a": None})


def test_field_spec_validation():
    assert parse_fields({"a": float, "b": 2, "c": bool}) == (Field("a", "float"), Field("b", 2), Field("c", "bool"))
    for bad in ({}, {"a": "double"}, {"a": 0}, {"a": True}, {"": "float"}, [("a", "float"), ("a", "int")],
                {"log_time_s": "float"}):
        with pytest.raises(ValueError):
            parse_fields(bad)


def test_bad_values_raise_clearly_and_write_nothing(tmp_path):
    with LogWriter(tmp_path / "v.mcap") as log:
        ch = log.channel("/c", {"a": "float", "v": 3, "k": "int"})
        with pytest.raises(TypeError, match=r"/c field 'a'"):
            ch.write(0.0, ("1.0", (1, 2, 3), 1))
        with pytest.raises(ValueError, match=r"/c field 'v': expected 3"):
            ch.write(0.0, (1.0, (1, 2), 1))
        with pytest.raises(ValueError, match=r"/c field 'v': expected 3"):
            ch.write(0.0, (1.0, (1, 2, 3, 4), 1))
        with pytest.raises(ValueError, match="expected 3 values"):
            ch.write(0.0, (1.0, (1, 2, 3)))
        with pytest.raises(TypeError, match="'k'"):
            ch.write(0.0, (1.0, (1, 2, 3), "one"))
        with pytest.raises(TypeError, match="tuple/list"):
            ch.write(0.0, {"a": 1.0, "v": (1, 2, 3), "k": 1})
        ch.write_dict(0.0, {"a": 1.0, "v": (1, 2, 3), "k": 1})
        with pytest.raises(ValueError, match="already exists"):
            log.channel("/c", {"a": "float"})
        assert ch.count == 1


def test_thread_safe_writer(tmp_path):
    import threading
    path = tmp_path / "th.mcap"
    with LogWriter(path, thread_safe=True, chunk_size=4096) as log:
        chans = [log.channel(f"/c{k}", {"i": "int", "x": "float"}) for k in range(3)]

        def run(ch):
            for i in range(2000):
                ch.write(i * 1e-3, (i, i / 3))
                if i % 500 == 0:
                    log.event("/ev", i * 1e-3, {"from": ch.topic})
        threads = [threading.Thread(target=run, args=(c,)) for c in chans]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    d = read_log(path)
    for k in range(3):
        np.testing.assert_array_equal(d.series(f"/c{k}")["i"], np.arange(2000))
    assert d.count("/ev") == 12


# ---------------------------------------------------------------- metadata, close

def test_metadata_round_trip(tmp_path):
    path = tmp_path / "m.mcap"
    run = {"seed": 42, "scenario": "S4", "gains": {"kp": [1.0, 2.5]}, "note": "plain text"}
    with LogWriter(path, metadata={"run": run}, record_wall_time=False) as log:
        log.metadata("config", {"dt": 0.001, "armed": True, "name": "quad"})
    data = read_log(path)
    assert data.metadata["run"] == {"seed": "42", "scenario": "S4", "gains": '{"kp":[1.0,2.5]}', "note": "plain text"}
    assert data.metadata_json("run") == run
    assert data.metadata_json("config") == {"dt": 0.001, "armed": True, "name": "quad"}
    info = data.metadata["quav_telemetry"]
    assert info["quav_telemetry"] and info["mcap"] and info["python"] and "simulated" in info["log_time"]
    assert "created_utc" not in info


def test_context_manager_closes_and_close_is_idempotent(tmp_path):
    path = tmp_path / "cm.mcap"
    with pytest.raises(RuntimeError):
        with LogWriter(path) as log:
            ch = log.channel("/c", {"x": "float"})
            w = ch.write
            w(0.0, (1.0,))
            raise RuntimeError("boom")
    assert log.closed
    log.close()  # no-op
    with pytest.raises(ValueError, match="closed"):
        w(1.0, (2.0,))        # even through a cached bound writer
    with pytest.raises(ValueError, match="closed"):
        log.event("/e", 0.0, {})
    data = read_log(path)     # complete file: footer and summary present
    assert not data.truncated and data.count("/c") == 1
    with open(path, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == 1


# ---------------------------------------------------------------- bad files

def _good_file(path, n=3000, chunk_size=4096):
    with LogWriter(path, chunk_size=chunk_size) as log:
        ch = log.channel("/c", {"i": "int", "x": "float"})
        for i in range(n):
            ch.write(i * 1e-3, (i, i * 0.5))
    return path


def test_missing_empty_and_non_mcap_files_give_a_clear_error(tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    text = tmp_path / "notes.mcap"
    text.write_text("this is not an mcap file\n" * 10)
    short = tmp_path / "short.mcap"
    short.write_bytes(b"\x89MC")
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    for p in (tmp_path / "nope.mcap", empty, text, short, garbage, tmp_path):
        with pytest.raises(LogReadError) as ei:
            read_log(p)
        assert isinstance(ei.value, ValueError) and str(p) in str(ei.value)


def test_truncated_file_yields_complete_chunks(tmp_path):
    good = _good_file(tmp_path / "good.mcap")
    blob = good.read_bytes()
    full = read_log(good)
    assert full.count("/c") == 3000
    for frac in (0.5, 0.9, 0.999):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(blob[: int(len(blob) * frac)])
        with pytest.raises(TruncatedLogError) as ei:
            read_log(cut)
        err = ei.value
        assert isinstance(err, LogReadError) and str(cut) in str(err) and "allow_truncated" in str(err)
        part = read_log(cut, allow_truncated=True)
        assert part.truncated and part.problem
        n = part.count("/c")
        assert 0 < n <= 3000 and n == err.partial.count("/c")
        s = part.series("/c")
        np.testing.assert_array_equal(s["i"], np.arange(n))  # a prefix, nothing invented
    # a damaged (not truncated) file: flip a byte inside the compressed data of a middle chunk
    with open(good, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    mid = chunks[len(chunks) // 2]
    bad = bytearray(blob)
    bad[mid.chunk_start_offset + 9 + 28 + 4 + 8 + 10] ^= 0xFF  # record head, fixed fields, "zstd", length
    dmg = tmp_path / "damaged.mcap"
    dmg.write_bytes(bytes(bad))
    with pytest.raises(TruncatedLogError, match="damaged.mcap.*damaged MCAP record") as ei:
        read_log(dmg)
    assert 0 < ei.value.partial.count("/c") < 3000


def test_live_file_of_a_running_writer_is_readable(tmp_path):
    """What a killed writer leaves: header, metadata and every chunk finished so far."""
    path = tmp_path / "live.mcap"
    log = LogWriter(path, metadata={"run": {"seed": 7}}, chunk_size=4096)
    ch = log.channel("/c", {"i": "int"})
    for i in range(5000):
        ch.write(i * 1e-3, (i,))
    part = read_log(path, allow_truncated=True)  # nothing was closed or flushed by hand
    n = part.count("/c")
    assert part.truncated and 0 < n < 5000 and part.metadata["run"] == {"seed": "7"}
    log.flush()
    assert read_log(path, allow_truncated=True).count("/c") == 5000
    log.close()
    assert read_log(path).count("/c") == 5000


def test_unknown_and_filtered_topics(tmp_path):
    path = _good_file(tmp_path / "g.mcap", n=10)
    with pytest.raises(KeyError, match="/nope"):
        read_log(path).series("/nope")
    d = read_log(path, topics=["/other"])
    with pytest.raises(KeyError, match="not loaded"):
        d.series("/c")


# ---------------------------------------------------------------- memory

def _rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs /proc")
def test_memory_stays_flat_over_200k_messages(tmp_path):
    # traced part (tracemalloc slows every allocation ~5x): peak and growth over 15k messages
    tracemalloc.start()
    try:
        log = LogWriter(tmp_path / "mem1.mcap")
        w = log.channel("/c", {"t": "float", "x": "float", "k": "int"}).write
        for i in range(5000):
            w(i * 1e-3, (i * 1e-3, 0.5, i))
        base = tracemalloc.get_traced_memory()[0]
        for i in range(5000, 15000):
            w(i * 1e-3, (i * 1e-3, 0.5, i))
        cur, peak = tracemalloc.get_traced_memory()
        log.close()
    finally:
        tracemalloc.stop()
    assert peak < 1_500_000, peak          # a chunk buffer is 64 KiB; ~1 MB of JSON went through
    assert cur - base < 200_000, cur - base  # a leak of even 20 B/message would show
    # untraced part: resident memory across 200k messages (~6 MB of JSON) does not grow
    path = tmp_path / "mem2.mcap"
    with LogWriter(path) as log:
        w = log.channel("/c", {"t": "float", "k": "int"}).write_ns
        for i in range(20_000):
            w(i * 1_000_000, (i * 1e-3, i))
        rss0 = _rss_bytes()
        for i in range(20_000, 200_000):
            w(i * 1_000_000, (i * 1e-3, i))
        rss1 = _rss_bytes()
    assert rss1 - rss0 < 4_000_000, rss1 - rss0
    with open(path, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == 200_000


def test_block_channel_rows_round_trip_in_packed_messages(tmp_path):
    p = tmp_path / "b.mcap"
    with LogWriter(p) as log:
        b = log.block_channel("/x/pos", {"t": "float", "p": 3}, rows_per_message=4)
        for k in range(10):
            b.add(k * 1e-3, k + 0.1, -k / 3.0, float("nan") if k == 7 else 2.0 * k)
        with pytest.raises(ValueError, match="4 values"):
            b.add(1.0, 2.0)                         # a short row: refused, nothing appended
        log.event("/x/events", 0.0, {"kind": "a"})
    data = read_log(p)
    assert data.count("/x/pos") == 3                 # 4 + 4 + the 2 flushed at close
    s = data.series("/x/pos")
    assert s["t"].tolist() == [k * 1e-3 for k in range(10)]
    assert s["p"][:, 1].tolist() == [-k / 3.0 for k in range(10)]       # float64 exactly
    assert math.isnan(s["p"][7, 2]) and s["p"][6, 2] == 12.0
    assert data.times_ns("/x/pos").tolist() == [0, 4_000_000, 8_000_000]   # each message: its first row
    assert data.block("/x/pos").shape == (10, 4)
    with pytest.raises(LogReadError, match="block channel"):
        next(data.messages("/x/pos"))
    with pytest.raises(LogReadError, match="not a block channel"):
        data.block("/x/events")
    # mcap's own reader sees a valid file with a schemaless channel of that encoding
    with open(p, "rb") as f:
        chans = {c.topic: c for _s, c, _m in make_reader(f).iter_messages()}
    assert chans["/x/pos"].message_encoding == "quav.f64le"


def test_block_channel_declarations_are_checked(tmp_path):
    with LogWriter(tmp_path / "b.mcap") as log:
        with pytest.raises(ValueError, match="floats"):
            log.block_channel("/a", {"t": "float", "mode": "str"})
        with pytest.raises(ValueError, match="first field"):
            log.block_channel("/a", {"p": 3, "t": "float"})
        with pytest.raises(ValueError, match="rows_per_message"):
            log.block_channel("/a", {"t": "float"}, rows_per_message=0)
        log.block_channel("/a", {"t": "float"})
        with pytest.raises(ValueError, match="already exists"):
            log.block_channel("/a", {"t": "float"})
