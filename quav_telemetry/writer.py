"""MCAP log writer: one channel per signal group, JSON + JSON Schema, log time = simulated time.

See the package docstring (``quav_telemetry``) for the API and the conventions.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import platform
import sys
import threading
from array import array
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from mcap.writer import CompressionType, IndexType, Writer

from . import _spec
from ._spec import Field, dumps_safe, json_schema, parse_fields, time_ns_checked

try:
    from importlib.metadata import version as _pkg_version

    MCAP_VERSION = _pkg_version("mcap")
except Exception:  # pragma: no cover
    MCAP_VERSION = "unknown"

__version__ = "0.1.0"
FORMAT_VERSION = "1"

#: chunk size [bytes, uncompressed]: a chunk is compressed and written (with its message index)
#: inline by the write that fills it, so this bounds the occasional slow write (measured here
#: with zstd: ~0.7 ms at 64 KiB, ~3 ms at 256 KiB, ~12 ms at 1 MiB; the mean write cost and the
#: file size hardly change, see benchmarks/bench_telemetry.py) as well as the writer's memory.
DEFAULT_CHUNK_SIZE = 64 * 1024
DEFAULT_COMPRESSION = "zstd"
META_WRITER = "quav_telemetry"
META_STATS = "quav_telemetry.stats"

_COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                 "none": CompressionType.NONE, "": CompressionType.NONE, None: CompressionType.NONE}

__all__ = ["LogWriter", "Channel", "EventChannel", "PoseChannel", "PathChannel", "BlockChannel",
           "BLOCK_ENCODING", "DEFAULT_CHUNK_SIZE", "DEFAULT_COMPRESSION", "NED_TO_ENU_XYZW"]

#: rotation (x, y, z, w) of a NED frame seen from an ENU ("world", z up) frame: 180 deg about
#: (1, 1, 0)/sqrt(2). Used by :meth:`LogWriter.frame_transform` so Foxglove shows NED upright.
NED_TO_ENU_XYZW = (0.7071067811865476, 0.7071067811865476, 0.0, 0.0)

#: message encoding of a BlockChannel: rows of little-endian float64, row-major, no header
BLOCK_ENCODING = "quav.f64le"


class _RawSink:
    """Unbuffered file for mcap's Writer (which would wrap a RawIOBase in a BufferedWriter).

    The mcap writer only writes whole records (the header, metadata, complete chunks with their
    message indexes), so going straight to the OS costs few syscalls and means that everything
    before the chunk in progress is on disk if the process is killed.
    """

    def __init__(self, f) -> None:
        self._f = f

    def write(self, data) -> int:
        view = memoryview(data)
        total = len(view)
        done = 0
        while done < total:
            done += self._f.write(view[done:])
        return total

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._f.close()


def _meta_strings(data: Mapping[str, Any]) -> dict[str, str]:
    if not isinstance(data, Mapping):
        raise TypeError(f"metadata must be a mapping, got {type(data).__name__}")
    out = {}
    for k, v in data.items():
        out[str(k)] = v if isinstance(v, str) else dumps_safe(v)[0]
    return out


class _BaseChannel:
    def __init__(self, log: "LogWriter", topic: str, channel_id: int, schema: dict, description: str):
        self._log = log
        self.topic = topic
        self.channel_id = channel_id
        self.schema = schema
        self.description = description

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.topic!r} id={self.channel_id} messages={self.count}>"


class Channel(_BaseChannel):
    """A declared signal group. Hot path: ``ch.write(t_sim_s, values)`` (values in field order).

    ``write`` and ``write_ns`` are generated closures (see ``quav_telemetry._spec``); binding
    them to a local (``w = ch.write``) before a loop is safe and saves an attribute lookup.
    """

    def __init__(self, log, topic, channel_id, schema, description, fields: tuple[Field, ...],
                 digits: int, lock):
        super().__init__(log, topic, channel_id, schema, description)
        self.fields = fields
        self.field_names = tuple(f.name for f in fields)
        self.write, self.write_ns, self._state, self._close = _spec.compile_encoder(
            topic, fields, log._add, channel_id, digits=digits, lock=lock)

    def write_dict(self, t_sim_s: float, values: Mapping[str, Any]) -> None:
        """Convenience (slower) form: a mapping with exactly the declared fields."""
        missing = [n for n in self.field_names if n not in values]
        extra = [k for k in values if k not in self.field_names]
        if missing or extra:
            raise ValueError(f"{self.topic}: write_dict missing {missing}, unknown {extra}")
        self.write(t_sim_s, tuple(values[n] for n in self.field_names))

    @property
    def count(self) -> int:
        """Messages written so far."""
        return self._state()[0]

    @property
    def nonfinite(self) -> int:
        """NaN/inf values written as null so far."""
        return self._state()[1]


class EventChannel(_BaseChannel):
    """Low-rate channel of free-form dicts (``json`` encoded; NaN/inf -> null, counted)."""

    def __init__(self, log, topic, channel_id, schema, description):
        super().__init__(log, topic, channel_id, schema, description)
        self.count = 0
        self.nonfinite = 0

    def write(self, t_sim_s: float, data: Mapping[str, Any]) -> None:
        self._write_ns(time_ns_checked(t_sim_s, self.topic, True), data)

    def write_ns(self, t_ns: int, data: Mapping[str, Any]) -> None:
        self._write_ns(time_ns_checked(t_ns, self.topic, False), data)

    def _write_ns(self, ns: int, data: Any) -> None:
        if not isinstance(data, Mapping):
            raise TypeError(f"{self.topic}: an event is a dict, got {type(data).__name__}")
        text, bad = dumps_safe(data)
        self._emit(ns, text, bad)

    def _emit(self, ns: int, text: str, bad: int) -> None:
        log = self._log
        if log._closed:
            raise ValueError("write to a closed LogWriter")
        with log._guard():
            log._add(self.channel_id, ns, text.encode(), ns, self.count & 0xFFFFFFFF)
            self.count += 1
            self.nonfinite += bad


class PoseChannel(EventChannel):
    """``foxglove.PoseInFrame`` (JSON): Foxglove's 3D panel draws it. See LogWriter.pose_channel."""

    def __init__(self, log, topic, channel_id, schema, description, frame_id: str, quat_order: str):
        super().__init__(log, topic, channel_id, schema, description)
        self.frame_id = frame_id
        self.quat_order = quat_order
        self._wxyz = quat_order == "wxyz"
        self._template = ('{"timestamp":{"sec":%d,"nsec":%d},"frame_id":' + _spec._esc(frame_id).replace("%", "%%")
                          + ',"pose":{"position":{"x":%.17G,"y":%.17G,"z":%.17G},'
                          '"orientation":{"x":%.17G,"y":%.17G,"z":%.17G,"w":%.17G}}}')

    def write(self, t_sim_s: float, position: Sequence[float], orientation: Sequence[float]) -> None:
        """position (x, y, z) [m] in ``frame_id``; orientation quaternion in ``quat_order``."""
        self.write_ns(time_ns_checked(t_sim_s, self.topic, True), position, orientation)

    def write_ns(self, t_ns: int, position: Sequence[float], orientation: Sequence[float]) -> None:
        ns = time_ns_checked(t_ns, self.topic, False)
        sec, nsec = divmod(ns, 1_000_000_000)
        try:
            x, y, z = position
            if self._wxyz:
                qw, qx, qy, qz = orientation
            else:
                qx, qy, qz, qw = orientation
            text = self._template % (sec, nsec, x, y, z, qx, qy, qz, qw)
            ok = "NAN" not in text and "INF" not in text
        except Exception:
            ok = False
        if ok:
            self._emit(ns, text, 0)
            return
        pos = [float(v) for v in position]
        q = [float(v) for v in orientation]
        if len(pos) != 3 or len(q) != 4:
            raise ValueError(f"{self.topic}: position needs 3 values and orientation 4")
        if self._wxyz:
            q = q[1:] + q[:1]
        msg = {"timestamp": {"sec": sec, "nsec": nsec}, "frame_id": self.frame_id,
               "pose": {"position": dict(zip("xyz", pos)), "orientation": dict(zip("xyzw", q))}}
        text, bad = dumps_safe(msg)
        self._emit(ns, text, bad)


class PathChannel(EventChannel):
    """``foxglove.PosesInFrame`` (JSON) of a polyline, e.g. the reference path (low rate)."""

    def __init__(self, log, topic, channel_id, schema, description, frame_id: str):
        super().__init__(log, topic, channel_id, schema, description)
        self.frame_id = frame_id

    def write(self, t_sim_s: float, points: Iterable[Sequence[float]]) -> None:  # type: ignore[override]
        self.write_ns(time_ns_checked(t_sim_s, self.topic, True), points)

    def write_ns(self, t_ns: int, points: Iterable[Sequence[float]]) -> None:  # type: ignore[override]
        ns = time_ns_checked(t_ns, self.topic, False)
        sec, nsec = divmod(ns, 1_000_000_000)
        poses = []
        for p in points:
            x, y, z = (float(v) for v in p)
            poses.append({"position": {"x": x, "y": y, "z": z},
                          "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}})
        msg = {"timestamp": {"sec": sec, "nsec": nsec}, "frame_id": self.frame_id, "poses": poses}
        text, bad = dumps_safe(msg)
        self._emit(ns, text, bad)


class BlockChannel(_BaseChannel):
    """Packed float64 rows, many per message: every step of a few numbers for the price of an append.

    ``add(t, a, b, ...)`` appends one row (the declared fields in order, vectors flattened; the first
    field is the simulated time [s]) to an ``array('d')``; every ``rows_per_message`` rows, and at
    ``flush()`` / ``close()``, the rows go out as one message of little-endian float64 bytes
    (``BLOCK_ENCODING``), stamped with its first row's time. Rows still in memory when the process is
    killed are lost (at most one message's worth). The reader's ``series()`` gives the columns back.
    """

    def __init__(self, log, topic, channel_id, description, fields: tuple[Field, ...], rows_per_message: int):
        super().__init__(log, topic, channel_id, {}, description)
        self.fields = fields
        self.width = sum(1 if f.kind == "float" else f.kind for f in fields)
        self.rows_per_message = rows_per_message
        self._buf = array("d")
        self._limit = rows_per_message * self.width
        self.count = 0              # messages written
        self.rows = 0               # rows written (flushed)
        self._swap = sys.byteorder != "little"

    def add(self, *row: float) -> None:
        """One row (hot path: an append; a message every rows_per_message rows)."""
        if len(row) != self.width:
            raise ValueError(f"{self.topic}: a row has {self.width} values, got {len(row)}")
        buf = self._buf
        buf.extend(row)
        if len(buf) >= self._limit:
            self.flush()

    def flush(self) -> None:
        """Write the rows held in memory as one message (nothing when there are none)."""
        buf = self._buf
        if not buf:
            return
        log = self._log
        if log._closed:
            raise ValueError("write to a closed LogWriter")
        self._buf = array("d")
        ns = time_ns_checked(buf[0], self.topic, True)
        if self._swap:
            buf.byteswap()
        with log._guard():
            log._add(self.channel_id, ns, buf.tobytes(), ns, self.count & 0xFFFFFFFF)
        self.count += 1
        self.rows += len(buf) // self.width

    @property
    def nonfinite(self) -> int:
        return 0                    # floats are stored as they are (NaN stays NaN)


def log_path(out: str | os.PathLike, file_name: str) -> str:
    """Where a process writes its log for ``--out out``: ``out/file_name`` when out is a directory
    (existing, or ending in a path separator: as ``quav-sitl run --out DIR`` lays a run out), else out."""
    s = os.fspath(out)
    if os.path.isdir(s) or s.endswith(("/", os.sep)):
        return os.path.join(s, file_name)
    return s


class LogWriter:
    """Write one MCAP log. See the ``quav_telemetry`` package docstring.

    Parameters
    ----------
    path: file to create (parent directories are created; an existing file is replaced).
    metadata: ``{record_name: {key: value}}`` written as MCAP metadata records right away
        (seeds, configuration, ...); non-string values are JSON-encoded.
    compression: ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
    chunk_size: uncompressed bytes per chunk (default 64 KiB).
    nullable_schema: type numbers ``["number", "null"]`` in generated schemas (strictly valid
        for NaN rows, but Foxglove/Lichtblick then refuse the channel). Default False.
    digits: significant digits of floats (17 = exact float64 round trip; fewer is lossy, faster).
    thread_safe: serialise writes of several threads with a lock (off: one writer thread).
    record_wall_time: put the wall-clock creation time in the ``quav_telemetry`` metadata
        record (never in log times); False gives byte-identical files for identical runs.
    """

    def __init__(self, path: str | os.PathLike, metadata: Mapping[str, Mapping[str, Any]] | None = None, *,
                 compression: str | None = DEFAULT_COMPRESSION, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 nullable_schema: bool = False, digits: int = 17, thread_safe: bool = False,
                 record_wall_time: bool = True) -> None:
        if compression not in _COMPRESSIONS:
            raise ValueError(f"compression must be one of 'zstd', 'lz4', 'none', got {compression!r}")
        if not isinstance(chunk_size, int) or chunk_size < 1024:
            raise ValueError(f"chunk_size must be an int >= 1024 bytes, got {chunk_size!r}")
        if isinstance(digits, bool) or not isinstance(digits, int) or not 1 <= digits <= 17:
            raise ValueError(f"digits must be an int in 1..17, got {digits!r}")
        self.path = Path(path)
        self.compression = compression or "none"
        self.chunk_size = chunk_size
        self.nullable_schema = nullable_schema
        self.digits = digits
        self._lock = threading.Lock() if thread_safe else None
        self._channels: dict[str, _BaseChannel] = {}
        self._closed = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb", buffering=0)
        try:
            self._mcap = Writer(_RawSink(self._file), chunk_size=chunk_size,
                                compression=_COMPRESSIONS[compression], index_types=IndexType.ALL)
            self._mcap.start(profile="", library=f"quav_telemetry/{__version__}; mcap-python/{MCAP_VERSION}")
            self._add = self._mcap.add_message
            info = {"format_version": FORMAT_VERSION,
                    "quav_telemetry": __version__,
                    "mcap": MCAP_VERSION,
                    "python": platform.python_version(),
                    "platform": sys.platform,
                    "log_time": "simulated time [ns since sim start]; publish_time = log_time",
                    "compression": self.compression,
                    "chunk_size": str(chunk_size),
                    "float_digits": str(digits)}
            if record_wall_time:
                info["created_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            self.metadata(META_WRITER, info)
            for name, data in (metadata or {}).items():
                self.metadata(name, data)
        except BaseException:
            self._file.close()
            raise

    # ------------------------------------------------------------------ context manager

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def _guard(self):
        return self._lock if self._lock is not None else contextlib.nullcontext()

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"LogWriter {str(self.path)!r} is closed")

    # ------------------------------------------------------------------ channels

    @property
    def channels(self) -> dict[str, _BaseChannel]:
        return dict(self._channels)

    def _register(self, topic: str, schema_name: str, schema: dict, meta: dict[str, str]) -> int:
        self._check_open()
        if not isinstance(topic, str) or not topic:
            raise ValueError(f"topic must be a non-empty string, got {topic!r}")
        if topic in self._channels:
            raise ValueError(f"channel {topic!r} already exists in {str(self.path)!r}")
        data = json.dumps(schema, separators=(",", ":")).encode()
        with self._guard():
            sid = self._mcap.register_schema(schema_name, "jsonschema", data)
            return self._mcap.register_channel(topic, "json", sid, meta)

    def channel(self, topic: str, fields: Mapping[str, Any] | Iterable[tuple[str, Any]], description: str = "",
                *, units: Mapping[str, str] | None = None, schema_name: str | None = None,
                digits: int | None = None) -> Channel:
        """Declare a signal group. ``fields``: ordered ``{name: kind}``, kind in
        ``"float"``, ``k`` (vector of k floats), ``"int"``, ``"str"``, ``"bool"``.
        ``units``: optional ``{field: unit}`` (goes in the schema's property descriptions)."""
        flds = parse_fields(fields)
        name = schema_name or _schema_name(topic)
        schema = json_schema(name, flds, description, units, self.nullable_schema)
        meta = {"quav_kind": "fields", "quav_fields": json.dumps([f.to_json() for f in flds])}
        if description:
            meta["description"] = description
        if units:
            meta["units"] = json.dumps(dict(units))
        cid = self._register(topic, name, schema, meta)
        ch = Channel(self, topic, cid, schema, description, flds,
                     self.digits if digits is None else digits, self._lock)
        self._channels[topic] = ch
        return ch

    def event_channel(self, topic: str, description: str = "") -> EventChannel:
        """Declare a free-form dict channel (optional: :meth:`event` creates it on first use)."""
        name = _schema_name(topic)
        schema = {"title": name, "type": "object", "properties": {}, "additionalProperties": True}
        if description:
            schema["description"] = description
        meta = {"quav_kind": "event"}
        if description:
            meta["description"] = description
        cid = self._register(topic, name, schema, meta)
        ch = EventChannel(self, topic, cid, schema, description)
        self._channels[topic] = ch
        return ch

    def event(self, topic: str, t_sim_s: float, data: Mapping[str, Any]) -> None:
        """Low-rate free-form message (``json.dumps``; NaN/inf -> null, counted; numpy ok)."""
        ch = self._channels.get(topic)
        if ch is None:
            ch = self.event_channel(topic)
        elif type(ch) is not EventChannel:
            raise ValueError(f"{topic!r} is a {type(ch).__name__}, not an event channel")
        ch.write(t_sim_s, data)

    def block_channel(self, topic: str, fields: Mapping[str, Any] | Iterable[tuple[str, Any]],
                      description: str = "", *, rows_per_message: int = 1000,
                      units: Mapping[str, str] | None = None) -> BlockChannel:
        """Declare a packed float64 channel (see BlockChannel): fields ``"float"`` or vectors, the first
        one the simulated time ``"t"`` [s]."""
        flds = parse_fields(fields)
        if any(f.kind not in ("float",) and not f.is_vector for f in flds):
            raise ValueError(f"{topic}: a block channel holds floats and float vectors only")
        if flds[0].kind != "float":
            raise ValueError(f"{topic}: a block channel's first field is its time [s] (a float)")
        if not isinstance(rows_per_message, int) or rows_per_message < 1:
            raise ValueError(f"{topic}: rows_per_message must be an int >= 1, got {rows_per_message!r}")
        self._check_open()
        if topic in self._channels:
            raise ValueError(f"channel {topic!r} already exists in {str(self.path)!r}")
        meta = {"quav_kind": "block", "quav_fields": json.dumps([f.to_json() for f in flds]),
                "byte_order": "little", "rows_per_message": str(rows_per_message)}
        if description:
            meta["description"] = description
        if units:
            meta["units"] = json.dumps(dict(units))
        with self._guard():
            cid = self._mcap.register_channel(topic, BLOCK_ENCODING, 0, meta)
        ch = BlockChannel(self, topic, cid, description, flds, rows_per_message)
        self._channels[topic] = ch
        return ch

    def pose_channel(self, topic: str, frame_id: str = "ned", quat_order: str = "wxyz",
                     description: str = "") -> PoseChannel:
        """``foxglove.PoseInFrame`` channel: ``ch.write(t, (x, y, z), quaternion)``.

        The project's quaternions are (w, x, y, z) body->NED, hence the defaults; Foxglove
        wants (x, y, z, w), which the channel writes. Call :meth:`frame_transform` once so the
        3D panel shows the NED frame upright inside a z-up ``world`` frame.
        """
        if quat_order not in ("wxyz", "xyzw"):
            raise ValueError(f"quat_order must be 'wxyz' or 'xyzw', got {quat_order!r}")
        from .foxglove import POSE_IN_FRAME

        meta = {"quav_kind": "foxglove", "frame_id": frame_id}
        if description:
            meta["description"] = description
        cid = self._register(topic, "foxglove.PoseInFrame", POSE_IN_FRAME, meta)
        ch = PoseChannel(self, topic, cid, POSE_IN_FRAME, description, frame_id, quat_order)
        self._channels[topic] = ch
        return ch

    def path_channel(self, topic: str, frame_id: str = "ned", description: str = "") -> PathChannel:
        """``foxglove.PosesInFrame`` channel for polylines: ``ch.write(t, [(x, y, z), ...])``."""
        from .foxglove import POSES_IN_FRAME

        meta = {"quav_kind": "foxglove", "frame_id": frame_id}
        if description:
            meta["description"] = description
        cid = self._register(topic, "foxglove.PosesInFrame", POSES_IN_FRAME, meta)
        ch = PathChannel(self, topic, cid, POSES_IN_FRAME, description, frame_id)
        self._channels[topic] = ch
        return ch

    def frame_transform(self, t_sim_s: float = 0.0, parent: str = "world", child: str = "ned",
                        translation: Sequence[float] = (0.0, 0.0, 0.0),
                        rotation_xyzw: Sequence[float] = NED_TO_ENU_XYZW, topic: str = "/tf") -> None:
        """Write one ``foxglove.FrameTransform`` (default: the NED frame inside a z-up world)."""
        from .foxglove import FRAME_TRANSFORM

        ch = self._channels.get(topic)
        if ch is None:
            cid = self._register(topic, "foxglove.FrameTransform", FRAME_TRANSFORM, {"quav_kind": "foxglove"})
            ch = EventChannel(self, topic, cid, FRAME_TRANSFORM, "")
            self._channels[topic] = ch
        ns = time_ns_checked(t_sim_s, topic, True)
        sec, nsec = divmod(ns, 1_000_000_000)
        tx, ty, tz = (float(v) for v in translation)
        qx, qy, qz, qw = (float(v) for v in rotation_xyzw)
        msg = {"timestamp": {"sec": sec, "nsec": nsec}, "parent_frame_id": parent, "child_frame_id": child,
               "translation": {"x": tx, "y": ty, "z": tz}, "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}}
        text, bad = dumps_safe(msg)
        ch._emit(ns, text, bad)  # type: ignore[attr-defined]

    # ------------------------------------------------------------------ metadata, flush, close

    def metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Add an MCAP metadata record (string map; non-string values are JSON-encoded)."""
        self._check_open()
        if not isinstance(name, str) or not name:
            raise ValueError(f"metadata name must be a non-empty string, got {name!r}")
        strings = _meta_strings(data)
        with self._guard():
            self._mcap.add_metadata(name, strings)

    def flush(self) -> None:
        """Close the chunk in progress and write it out (readable even if the process dies); block
        channels write the rows they hold first."""
        self._check_open()
        for ch in self._channels.values():
            if type(ch) is BlockChannel:
                ch.flush()
        with self._guard():
            self._mcap.flush()

    @property
    def message_count(self) -> int:
        return sum(ch.count for ch in self._channels.values())

    @property
    def nonfinite_count(self) -> int:
        return sum(ch.nonfinite for ch in self._channels.values())

    def close(self) -> None:
        """Write the stats record and the summary, close the file. Idempotent."""
        if self._closed:
            return
        try:
            block_errors = []
            for ch in self._channels.values():
                if type(ch) is BlockChannel:
                    try:
                        ch.flush()
                    except (ValueError, TypeError) as exc:     # a bad time in the last rows: say so, close
                        block_errors.append(str(exc))
            with self._guard():
                stats = {
                    "messages": json.dumps({t: ch.count for t, ch in self._channels.items()}),
                    "nonfinite": json.dumps({t: ch.nonfinite for t, ch in self._channels.items()}),
                    "nonfinite_total": str(self.nonfinite_count),
                }
                if block_errors:
                    stats["block_errors"] = json.dumps(block_errors)
                self._mcap.add_metadata(META_STATS, stats)
                self._closed = True
                for ch in self._channels.values():
                    close = getattr(ch, "_close", None)
                    if close is not None:
                        close()
                self._mcap.finish()
        finally:
            self._closed = True
            self._file.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"<LogWriter {str(self.path)!r} {state} channels={len(self._channels)}>"


def _schema_name(topic: str) -> str:
    name = topic.strip("/").replace("/", ".")
    return name or "root"
