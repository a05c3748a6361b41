"""MCAP log reader for the ground tools: ``read_log(path) -> Log``.

The file is read in one linear pass over its records (like mcap's non-seeking reader, so no
summary section is needed): chunks are decompressed, CRC-checked and split with ``struct``
(no record object per message: benchmarks/bench_codec.py splits a 30 s full-rate S5 log 9-23x
faster than mcap's NonSeekingReader), schemas, channels and metadata are parsed with mcap's own
record classes. A file that stops early (writer killed: no footer) still gives
every complete chunk; it raises :class:`TruncatedLogError` (carrying the recovered ``partial``
log) unless ``allow_truncated=True``. Missing, empty, non-MCAP or damaged files raise
:class:`LogReadError` (a ``ValueError``) naming the file - never a raw error from the parser.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel as _McapChannel
from mcap.records import Metadata as _McapMetadata
from mcap.records import Schema as _McapSchema

from ._spec import Field, fields_from_json
from .writer import BLOCK_ENCODING, META_STATS

try:
    import zstandard as _zstd
except ImportError:  # pragma: no cover
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None

__all__ = ["read_log", "Log", "ChannelInfo", "LogReadError", "TruncatedLogError"]

MAGIC = b"\x89MCAP0\r\n"
_HDR = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_CHUNK = struct.Struct("<QQQII")  # start, end, uncompressed size, uncompressed crc, len(compression)
_OP_NAMES = {int(op): op.name for op in Opcode}
_WANTED = {Opcode.HEADER, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.CHUNK,
           Opcode.METADATA, Opcode.FOOTER}


class LogReadError(ValueError):
    """A log file that cannot be read (missing, empty, not MCAP, damaged). ``.path``, ``.reason``."""

    def __init__(self, path: Any, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class TruncatedLogError(LogReadError):
    """The file stops early (writer killed?). ``.partial`` is the :class:`Log` of what was
    recovered (all complete chunks); ``read_log(..., allow_truncated=True)`` returns it."""

    def __init__(self, path: Any, reason: str, partial: "Log") -> None:
        super().__init__(path, reason)
        self.partial = partial


class _Cut(Exception):
    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(reason)
        self.offset = offset
        self.reason = reason


@dataclass
class ChannelInfo:
    topic: str
    channel_ids: list[int]
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema: dict | None
    metadata: dict[str, str]
    fields: tuple[Field, ...] | None  # the quav field spec, None for free-form / foreign channels
    count: int = 0

    @property
    def description(self) -> str:
        return self.metadata.get("description", "")

    @property
    def is_block(self) -> bool:
        """Packed float64 rows (quav_telemetry.BlockChannel), not JSON."""
        return self.message_encoding == BLOCK_ENCODING


@dataclass
class _Scan:
    keep: set[str] | None
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)
    sinks: dict[int, tuple[list, list]] = field(default_factory=dict)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    chunks: int = 0
    orphans: int = 0

    def add_channel(self, ch: Any) -> None:
        self.channels[ch.id] = ch
        if ch.id not in self.sinks and (self.keep is None or ch.topic in self.keep):
            self.sinks[ch.id] = ([], [])

    def records(self, buf: bytes) -> None:
        """Split the records of one (decompressed) chunk."""
        unpack_h = _HDR.unpack_from
        unpack_m = _MSG.unpack_from
        sinks = self.sinks
        pos = 0
        n = len(buf)
        while pos < n:
            op, length = unpack_h(buf, pos)
            start = pos + 9
            end = start + length
            if end > n:
                raise ValueError("a record runs past the end of its chunk")
            if op == 5:  # Opcode.MESSAGE
                cid, _seq, log_time, _pub = unpack_m(buf, start)
                sink = sinks.get(cid)
                if sink is not None:
                    sink[0].append(log_time)
                    sink[1].append(buf[start + 22:end])
                elif cid not in self.channels:
                    self.orphans += 1
            elif op == 3:  # Opcode.SCHEMA
                s = _McapSchema.read(ReadDataStream(io.BytesIO(buf[start:end])))
                self.schemas[s.id] = s
            elif op == 4:  # Opcode.CHANNEL
                self.add_channel(_McapChannel.read(ReadDataStream(io.BytesIO(buf[start:end]))))
            pos = end

    def chunk(self, body: bytes) -> None:
        _start, _end, usize, crc, clen = _CHUNK.unpack_from(body, 0)
        off = _CHUNK.size
        compression = body[off:off + clen].decode()
        off += clen
        (dlen,) = struct.unpack_from("<Q", body, off)
        off += 8
        data = body[off:off + dlen]
        if len(data) != dlen:
            raise ValueError("chunk data shorter than declared")
        if compression == "zstd":
            if _zstd is None:
                raise ValueError("zstd-compressed chunk but the zstandard package is missing")
            raw = _zstd.decompress(data, usize)
        elif compression == "lz4":
            if _lz4 is None:
                raise ValueError("lz4-compressed chunk but the lz4 package is missing")
            raw = _lz4.decompress(data)
        elif compression == "":
            raw = data
        else:
            raise ValueError(f"unsupported chunk compression {compression!r}")
        if len(raw) != usize:
            raise ValueError(f"chunk decompressed to {len(raw)} bytes, expected {usize}")
        if crc and zlib.crc32(raw) != crc:
            raise ValueError("chunk CRC mismatch")
        self.records(raw)
        self.chunks += 1


def _scan(path: str, keep: set[str] | None) -> tuple[_Scan, str | None]:
    try:
        f = open(path, "rb")
    except FileNotFoundError:
        raise LogReadError(path, "no such file") from None
    except IsADirectoryError:
        raise LogReadError(path, "is a directory, not an MCAP log") from None
    except OSError as e:
        raise LogReadError(path, f"cannot open: {e.strerror or e}") from None
    with f:
        size = os.fstat(f.fileno()).st_size
        if size == 0:
            raise LogReadError(path, "empty file (0 bytes), not an MCAP log")
        magic = f.read(8)
        if magic != MAGIC:
            raise LogReadError(path, f"not an MCAP file (starts with {magic[:8]!r}, expected the MCAP magic)")
        st = _Scan(keep)
        pos = 8
        problem = None
        first = True
        try:
            while True:
                head = f.read(9)
                if len(head) < 9:
                    raise _Cut(pos, "the file ends without a footer" if not head else "a record header is cut short")
                op, length = _HDR.unpack(head)
                body_start = pos + 9
                if length > size - body_start:
                    name = _OP_NAMES.get(op, f"opcode {op}")
                    raise _Cut(pos, f"a {name} record of {length} bytes runs past the end of the file")
                if first and op != Opcode.HEADER:
                    raise ValueError(f"first record is {_OP_NAMES.get(op, op)}, expected HEADER")
                first = False
                if op in _WANTED:
                    body = f.read(length)
                    if op == Opcode.CHUNK:
                        st.chunk(body)
                    elif op == Opcode.MESSAGE:
                        st.records(head + body)
                    elif op == Opcode.SCHEMA:
                        s = _McapSchema.read(ReadDataStream(io.BytesIO(body)))
                        st.schemas[s.id] = s
                    elif op == Opcode.CHANNEL:
                        st.add_channel(_McapChannel.read(ReadDataStream(io.BytesIO(body))))
                    elif op == Opcode.METADATA:
                        m = _McapMetadata.read(ReadDataStream(io.BytesIO(body)))
                        st.metadata.append((m.name, m.metadata))
                    elif op == Opcode.FOOTER:
                        if f.read(8) != MAGIC:
                            raise _Cut(body_start + length, "the closing magic after the footer is missing")
                        break
                else:
                    f.seek(length, io.SEEK_CUR)
                pos = body_start + length
        except _Cut as e:
            problem = f"incomplete MCAP file: {e.reason} (at byte {e.offset} of {size})"
        except Exception as e:  # damaged record: keep what came before it
            if first:
                raise LogReadError(path, f"not a readable MCAP file: {type(e).__name__}: {e}") from None
            problem = f"damaged MCAP record at byte {pos} of {size}: {type(e).__name__}: {e}"
    return st, problem


def read_log(path: str | os.PathLike, *, topics: Any = None, allow_truncated: bool = False) -> "Log":
    """Read a whole log. ``topics``: keep only these topics' messages (saves memory).
    A truncated/damaged file raises :class:`TruncatedLogError` unless ``allow_truncated``."""
    path = os.fspath(path)
    keep = None if topics is None else ({topics} if isinstance(topics, str) else set(topics))
    st, problem = _scan(path, keep)
    log = Log._from_scan(path, st, problem)
    if problem is not None and not allow_truncated:
        raise TruncatedLogError(
            path, f"{problem}; recovered {log.message_count} messages from {st.chunks} complete chunks "
                  f"(read_log(..., allow_truncated=True) returns them)", log)
    return log


def _as_array(values: list) -> Any:
    """Best-effort numpy column of free-form values (numbers -> float/int, else the list)."""
    if not values:
        return np.empty(0)
    kinds = set()
    for v in values:
        if v is None:
            kinds.add("null")
        elif isinstance(v, bool):
            kinds.add("bool")
        elif isinstance(v, int):
            kinds.add("int")
        elif isinstance(v, float):
            kinds.add("float")
        elif isinstance(v, list) and all(isinstance(e, (int, float)) and not isinstance(e, bool)
                                         or e is None for e in v):
            kinds.add(("vec", len(v)))
        else:
            return values
    if kinds <= {"int"}:
        return np.array(values, dtype=np.int64)
    if kinds <= {"int", "float", "null"}:
        return np.array(values, dtype=float)
    if kinds == {"bool"}:
        return np.array(values, dtype=bool)
    if len(kinds) == 1 and isinstance(next(iter(kinds)), tuple):
        return np.array(values, dtype=float)
    return values


class Log:
    """A log read into memory.

    ``topics`` (list, channel order), ``channels`` (topic -> :class:`ChannelInfo`),
    ``metadata`` (record name -> {key: str}; records of the same name are merged),
    ``truncated`` / ``problem``; per topic: ``count``, ``times``, ``times_ns``, ``messages``,
    ``series``, ``schema``. Messages are kept as raw JSON and decoded on demand.
    """

    def __init__(self) -> None:
        self.path = ""
        self.topics: list[str] = []
        self.channels: dict[str, ChannelInfo] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.problem: str | None = None
        self.orphan_messages = 0
        self._keep: set[str] | None = None
        self._times: dict[str, np.ndarray] = {}
        self._data: dict[str, list[bytes]] = {}

    @classmethod
    def _from_scan(cls, path: str, st: _Scan, problem: str | None) -> "Log":
        log = cls()
        log.path = path
        log.problem = problem
        log.orphan_messages = st.orphans
        log._keep = st.keep
        for name, data in st.metadata:
            log.metadata.setdefault(name, {}).update(data)
        times: dict[str, list] = {}
        datas: dict[str, list] = {}
        for cid, ch in st.channels.items():
            schema = st.schemas.get(ch.schema_id)
            info = log.channels.get(ch.topic)
            if info is None:
                parsed = None
                if schema is not None and schema.encoding == "jsonschema":
                    try:
                        parsed = json.loads(schema.data)
                    except ValueError:
                        parsed = None
                fields = None
                if ch.metadata.get("quav_kind") in ("fields", "block") and "quav_fields" in ch.metadata:
                    try:
                        fields = fields_from_json(ch.metadata["quav_fields"])
                    except (ValueError, TypeError):
                        fields = None
                info = ChannelInfo(ch.topic, [], ch.message_encoding, schema.name if schema else "",
                                   schema.encoding if schema else "", parsed, dict(ch.metadata), fields)
                log.channels[ch.topic] = info
                log.topics.append(ch.topic)
            info.channel_ids.append(cid)
            sink = st.sinks.get(cid)
            if sink is not None:
                times.setdefault(ch.topic, []).extend(sink[0])
                datas.setdefault(ch.topic, []).extend(sink[1])
        for topic in list(times):
            t = np.array(times[topic], dtype=np.int64)
            d = datas[topic]
            if t.size > 1 and np.any(np.diff(t) < 0):  # keep log-time order (stable)
                order = np.argsort(t, kind="stable")
                t = t[order]
                d = [d[i] for i in order]
            log._times[topic] = t
            log._data[topic] = d
            log.channels[topic].count = len(d)
        return log

    # ------------------------------------------------------------------ summary

    @property
    def truncated(self) -> bool:
        return self.problem is not None

    @property
    def message_count(self) -> int:
        return sum(len(d) for d in self._data.values())

    @property
    def nonfinite(self) -> dict[str, int]:
        """NaN/inf values the writer turned into null, per topic (from its stats record)."""
        raw = self.metadata.get(META_STATS, {}).get("nonfinite")
        return json.loads(raw) if raw else {}

    def metadata_json(self, name: str) -> dict[str, Any]:
        """A metadata record with each value JSON-decoded where it is JSON (else the string)."""
        out = {}
        for k, v in self.metadata[name].items():
            try:
                out[k] = json.loads(v)
            except ValueError:
                out[k] = v
        return out

    def _topic(self, topic: str) -> str:
        if topic not in self.channels:
            raise KeyError(f"{topic!r} is not a topic of {self.path}; topics: {self.topics}")
        if topic not in self._data:
            if self._keep is not None and topic not in self._keep:
                raise KeyError(f"{topic!r} was not loaded from {self.path} (read_log(topics=...))")
            self._times[topic] = np.empty(0, dtype=np.int64)  # a channel without messages
            self._data[topic] = []
        return topic

    def schema(self, topic: str) -> dict | None:
        return self.channels[self._topic(topic)].schema

    def count(self, topic: str) -> int:
        return len(self._data[self._topic(topic)])

    def times_ns(self, topic: str) -> np.ndarray:
        """Log (simulated) times [ns], int64, ascending."""
        return self._times[self._topic(topic)]

    def times(self, topic: str) -> np.ndarray:
        """Log (simulated) times [s], float64, ascending."""
        return self._times[self._topic(topic)] / 1e9

    def _decode_all(self, topic: str) -> list:
        data = self._data[topic]
        if not data:
            return []
        try:
            return json.loads(b"[" + b",".join(data) + b"]")
        except ValueError:
            for i, d in enumerate(data):  # find the bad one for the message
                try:
                    json.loads(d)
                except ValueError as e:
                    raise LogReadError(self.path, f"message {i} of {topic!r} is not valid JSON: {e}") from None
            raise

    def block(self, topic: str) -> np.ndarray:
        """The rows of a block channel as one (N, width) float64 array, in log-time order."""
        topic = self._topic(topic)
        info = self.channels[topic]
        if not info.is_block or info.fields is None:
            raise LogReadError(self.path, f"{topic!r} is not a block channel (encoding {info.message_encoding!r})")
        width = sum(1 if f.kind == "float" else int(f.kind) for f in info.fields)
        raw = b"".join(self._data[topic])
        if len(raw) % (8 * width):
            raise LogReadError(self.path, f"{topic!r}: {len(raw)} bytes are not whole rows of {width} float64")
        order = "<" if info.metadata.get("byte_order", "little") == "little" else ">"
        return np.frombuffer(raw, dtype=order + "f8").reshape(-1, width).astype(float)

    def messages(self, topic: str) -> Iterator[tuple[float, dict]]:
        """Iterate ``(t_sim_s, message_dict)`` in log-time order (float fields as float)."""
        topic = self._topic(topic)
        if self.channels[topic].is_block:
            raise LogReadError(self.path, f"{topic!r} is a block channel of packed rows: read it with series()")
        fields = self.channels[topic].fields
        floats = [f.name for f in fields if f.kind == "float"] if fields else []
        vectors = [f.name for f in fields if f.is_vector] if fields else []
        for t, d in zip(self._times[topic].tolist(), self._data[topic]):
            try:
                msg = json.loads(d)
            except ValueError as e:
                raise LogReadError(self.path, f"a message of {topic!r} is not valid JSON: {e}") from None
            for k in floats:
                v = msg.get(k)
                if v is not None:
                    msg[k] = float(v)
            for k in vectors:
                v = msg.get(k)
                if v is not None:
                    msg[k] = [None if e is None else float(e) for e in v]
            yield t / 1e9, msg

    def series(self, topic: str) -> dict[str, Any]:
        """Columns of a topic: field -> numpy array (float64; vectors (N, k); int64; bool;
        null -> NaN, an int column holding nulls becomes float64), strings -> list; plus
        ``"log_time_s"``. Free-form channels: every key seen, arrays where the values allow.
        Block channels: one entry per row (``"log_time_s"`` stays per message)."""
        topic = self._topic(topic)
        if self.channels[topic].is_block:
            return self._block_series(topic)
        objs = self._decode_all(topic)
        out: dict[str, Any] = {}
        fields = self.channels[topic].fields
        if fields is not None:
            for f in fields:
                col = [o.get(f.name) for o in objs]
                if f.is_vector:
                    arr = np.array(col, dtype=float) if col else np.empty((0, f.kind))
                    out[f.name] = arr.reshape(len(col), f.kind)
                elif f.kind == "float":
                    out[f.name] = np.array(col, dtype=float)
                elif f.kind == "int":
                    out[f.name] = (np.array(col, dtype=float) if None in col
                                   else np.array(col, dtype=np.int64))
                elif f.kind == "bool":
                    out[f.name] = np.array(col, dtype=bool)
                else:
                    out[f.name] = col
        else:
            keys: dict[str, None] = {}
            for o in objs:
                if isinstance(o, Mapping):
                    keys.update(dict.fromkeys(o))
            for k in keys:
                out[k] = _as_array([o.get(k) if isinstance(o, Mapping) else None for o in objs])
        out["log_time_s"] = self.times(topic)
        return out

    def _block_series(self, topic: str) -> dict[str, Any]:
        rows = self.block(topic)
        out: dict[str, Any] = {}
        col = 0
        for f in self.channels[topic].fields:
            k = 1 if f.kind == "float" else int(f.kind)
            out[f.name] = rows[:, col] if f.kind == "float" else rows[:, col:col + k]
            col += k
        out["log_time_s"] = self.times(topic)     # one per message (its first row), not per row
        return out

    def __repr__(self) -> str:
        flag = " TRUNCATED" if self.truncated else ""
        return f"<Log {self.path!r}{flag} topics={len(self.topics)} messages={self.message_count}>"
