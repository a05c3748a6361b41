"""Field specifications, their JSON Schema, and the precompiled JSON encoders of the hot path.

A channel is declared with an ordered field spec ``{name: kind}``; ``kind`` is one of

* ``"float"`` (or ``float``): a float64 scalar, JSON number;
* ``k`` (an ``int`` >= 1): a vector of ``k`` floats, JSON array of exactly ``k`` numbers;
* ``"int"`` (or ``int``): an integer, JSON integer;
* ``"str"`` (or ``str``): a string, JSON string;
* ``"bool"`` (or ``bool``): JSON ``true``/``false``.

:func:`compile_encoder` turns a spec into two closures (``write(t_s, values)`` and
``write_ns(t_ns, values)``) generated once per channel: they unpack the value tuple, fill a
``%``-template with ``%.17G`` for floats (17 significant digits: every float64 round-trips
exactly; ``E`` exponents are valid JSON), encode once and call the mcap writer's
``add_message``. A float argument that is NaN or +/-inf comes out of ``%.17G`` as ``NAN`` /
``INF``; the generated code looks for a capital ``N`` in the text (one ``memchr``, ~20 ns) and,
only then, for ``NAN``/``INF``, and hands the message to the slow, per-value path, which writes
``null`` for each non-finite value and counts it. Anything the fast path cannot format (a
wrong type, a wrong vector length, a huge int) also goes to the slow path, which either
produces valid JSON or raises a clear ``TypeError``/``ValueError`` naming the channel and the
field: the fast path can therefore never emit invalid JSON.
"""

from __future__ import annotations

import enum
import json
import math
import operator
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

try:  # C implementation of the JSON string escaper (~50 ns for a short string)
    from json.encoder import encode_basestring_ascii as _esc
except ImportError:  # pragma: no cover - every CPython has it
    def _esc(s: str) -> str:
        return json.dumps(s)

__all__ = ["Field", "parse_fields", "json_schema", "compile_encoder", "KINDS", "RESERVED_FIELDS"]

KINDS = ("float", "int", "str", "bool")
#: names a field may not take: the reader adds the log time under this key in ``series``.
RESERVED_FIELDS = frozenset({"log_time_s"})
_TYPE_ALIASES = {float: "float", int: "int", str: "str", bool: "bool"}
_MAX_VECTOR = 4096
_U32 = 0xFFFFFFFF


@dataclass(frozen=True)
class Field:
    name: str
    kind: str | int  # "float" | "int" | "str" | "bool" | vector length

    @property
    def is_vector(self) -> bool:
        return not isinstance(self.kind, str)

    def to_json(self) -> list:
        return [self.name, self.kind]


def parse_fields(spec: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> tuple[Field, ...]:
    """Validate a field spec (a mapping or a sequence of ``(name, kind)`` pairs)."""
    items = list(spec.items()) if isinstance(spec, Mapping) else list(spec)
    if not items:
        raise ValueError("a channel needs at least one field")
    out: list[Field] = []
    seen: set[str] = set()
    for item in items:
        try:
            name, kind = item
        except (TypeError, ValueError):
            raise ValueError(f"field spec entries are (name, kind) pairs, got {item!r}") from None
        if not isinstance(name, str) or not name:
            raise ValueError(f"field names are non-empty strings, got {name!r}")
        if name in seen:
            raise ValueError(f"duplicate field name {name!r}")
        if name in RESERVED_FIELDS:
            raise ValueError(f"field name {name!r} is reserved (the reader adds it)")
        seen.add(name)
        if isinstance(kind, type) and kind in _TYPE_ALIASES:
            kind = _TYPE_ALIASES[kind]
        if isinstance(kind, bool) or not isinstance(kind, (str, int)):
            raise ValueError(f"field {name!r}: kind must be one of {KINDS} or a vector length, got {kind!r}")
        if isinstance(kind, int):
            if not 1 <= kind <= _MAX_VECTOR:
                raise ValueError(f"field {name!r}: vector length must be 1..{_MAX_VECTOR}, got {kind}")
        elif kind not in KINDS:
            raise ValueError(f"field {name!r}: kind must be one of {KINDS} or a vector length, got {kind!r}")
        out.append(Field(name, kind))
    return tuple(out)


def fields_from_json(text: str) -> tuple[Field, ...]:
    return tuple(Field(n, k) for n, k in json.loads(text))


def json_schema(title: str, fields: Sequence[Field], description: str = "",
                units: Mapping[str, str] | None = None, nullable: bool = False) -> dict:
    """JSON Schema (draft 2020-12 vocabulary, no ``$schema`` key) of a field spec.

    ``nullable=False`` (default) types numbers as plain ``"number"``/``"integer"``: the
    Foxglove/Lichtblick JSON-schema parser rejects the whole channel on a type array such as
    ``["number", "null"]``. The ``null`` written for a NaN/inf is then outside the schema
    (viewers plot it as a gap). ``nullable=True`` writes ``["number", "null"]`` so that every
    message validates strictly, at the price of those viewers.
    """
    units = dict(units or {})
    unknown = set(units) - {f.name for f in fields}
    if unknown:
        raise ValueError(f"units given for unknown fields: {sorted(unknown)}")
    num: Any = ["number", "null"] if nullable else "number"
    integer: Any = ["integer", "null"] if nullable else "integer"
    props: dict[str, dict] = {}
    for f in fields:
        if f.is_vector:
            p: dict = {"type": "array", "items": {"type": num}, "minItems": f.kind, "maxItems": f.kind}
        elif f.kind == "float":
            p = {"type": num}
        elif f.kind == "int":
            p = {"type": integer}
        elif f.kind == "str":
            p = {"type": "string"}
        else:
            p = {"type": "boolean"}
        if f.name in units:
            p["description"] = f"[{units[f.name]}]"
        props[f.name] = p
    schema: dict = {"title": title, "type": "object"}
    if description:
        schema["description"] = description
    schema["properties"] = props
    schema["required"] = [f.name for f in fields]
    schema["additionalProperties"] = False
    return schema


# --------------------------------------------------------------------------- encoders

def _num_text(x: Any, fmt: str, where: str) -> tuple[str, int]:
    """Text of one float value for the slow path: (text, 1 if it was non-finite)."""
    if isinstance(x, (str, bytes, bytearray)):
        raise TypeError(f"{where}: expected a number, got {type(x).__name__} {x!r:.40}")
    try:
        y = float(x)
    except (TypeError, ValueError):
        raise TypeError(f"{where}: expected a number, got {type(x).__name__} {x!r:.40}") from None
    except OverflowError:
        raise ValueError(f"{where}: {x!r:.40} is too large for a float64") from None
    if math.isfinite(y):
        return fmt % y, 0
    return "null", 1


def _int_text(x: Any, where: str) -> tuple[str, int]:
    if isinstance(x, (str, bytes, bytearray)):
        raise TypeError(f"{where}: expected an integer, got {type(x).__name__} {x!r:.40}")
    try:
        return "%d" % x, 0
    except TypeError:
        raise TypeError(f"{where}: expected an integer, got {type(x).__name__} {x!r:.40}") from None
    except (ValueError, OverflowError):  # a NaN or an inf given for an int field
        return "null", 1


def make_slow_encoder(topic: str, fields: Sequence[Field], fmt: str) -> Callable[[Any], tuple[str, int]]:
    """Per-value encoder: returns (json_text, number_of_non_finite_values) or raises clearly."""
    prefixes = [_esc(f.name) + ":" for f in fields]
    names = [f.name for f in fields]
    n = len(fields)

    def slow(values: Any) -> tuple[str, int]:
        if isinstance(values, (str, bytes, bytearray, Mapping)) or not hasattr(values, "__len__"):
            raise TypeError(f"{topic}: values must be a tuple/list in the declared order {names}, "
                            f"got {type(values).__name__}")
        vals = tuple(values)
        if len(vals) != n:
            raise ValueError(f"{topic}: expected {n} values {names}, got {len(vals)}")
        parts = []
        bad = 0
        for f, x, prefix in zip(fields, vals, prefixes):
            where = f"{topic} field {f.name!r}"
            kind = f.kind
            if kind == "float":
                txt, b = _num_text(x, fmt, where)
            elif kind == "int":
                txt, b = _int_text(x, where)
            elif kind == "str":
                txt, b = _esc(x if isinstance(x, str) else str(x)), 0
            elif kind == "bool":
                txt, b = ("true" if x else "false"), 0
            else:
                if isinstance(x, (str, bytes, bytearray)):
                    raise TypeError(f"{where}: expected {kind} numbers, got {type(x).__name__}")
                try:
                    seq = list(x)
                except TypeError:
                    raise TypeError(f"{where}: expected a sequence of {kind} numbers, "
                                    f"got {type(x).__name__}") from None
                if len(seq) != kind:
                    raise ValueError(f"{where}: expected {kind} numbers, got {len(seq)}")
                items = []
                b = 0
                for i, e in enumerate(seq):
                    t, bi = _num_text(e, fmt, f"{where}[{i}]")
                    items.append(t)
                    b += bi
                txt = "[" + ",".join(items) + "]"
            parts.append(prefix + txt)
            bad += b
        return "{" + ",".join(parts) + "}", bad

    return slow


def time_ns_checked(t: Any, topic: str, seconds: bool) -> int:
    """Slow-path conversion of a simulated time to uint64 ns, with clear errors."""
    unit = "s" if seconds else "ns"
    if isinstance(t, (str, bytes, bytearray, bool)) or t is None:
        raise TypeError(f"{topic}: simulated time must be a number [{unit}], got {type(t).__name__}")
    if not seconds:
        try:
            ns = operator.index(t)
        except TypeError:
            raise TypeError(f"{topic}: simulated time [ns] must be an integer, got {type(t).__name__}") from None
    else:
        try:
            ns = round(float(t) * 1e9)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{topic}: simulated time must be a finite number [s], got {t!r:.40}") from None
    if not 0 <= ns <= 0xFFFFFFFFFFFFFFFF:
        raise ValueError(f"{topic}: simulated time must be >= 0 (log_time is uint64 ns), got {t!r:.40} {unit}")
    return ns


_CODE = '''
def factory(T, esc, add, cid, slow, rnd, tcheck, lock):
    n = 0
    bad = 0
    closed = False

    def encode_fail(t, v, seconds):
        nonlocal bad
        ns = tcheck(t, seconds)
        s, b = slow(v)
        bad += b
        return ns, s

    def reencode(v):
        nonlocal bad
        s, b = slow(v)
        bad += b
        return s

    def write(t, v):
        "Write one message at simulated time t [s]; v = values in the declared order."
        nonlocal n
        if closed:
            raise ValueError("write to a closed LogWriter")
        try:
            ns = rnd(t * 1e9)
            if not 0 <= ns <= 0xFFFFFFFFFFFFFFFF:
                raise ValueError
@BODY@
        except Exception:
            ns, s = encode_fail(t, v, True)
@CHECK@
@EMIT@

    def write_ns(t_ns, v):
        "Write one message at simulated time t_ns [ns, int]; v = values in the declared order."
        nonlocal n
        if closed:
            raise ValueError("write to a closed LogWriter")
        try:
            ns = t_ns.__index__()
            if not 0 <= ns <= 0xFFFFFFFFFFFFFFFF:
                raise ValueError
@BODY@
        except Exception:
            ns, s = encode_fail(t_ns, v, False)
@CHECK@
@EMIT@

    def state():
        return n, bad

    def close():
        nonlocal closed
        closed = True

    return write, write_ns, state, close
'''


def compile_encoder(topic: str, fields: Sequence[Field], add: Callable, cid: int, *,
                    digits: int = 17, lock: Any = None):
    """Generate the channel's ``write``/``write_ns`` closures (see module docstring).

    Returns ``(write, write_ns, state, close)``: ``state()`` -> (messages written, non-finite
    values written as null); ``close()`` makes further writes raise ``ValueError``.
    """
    if isinstance(digits, bool) or not isinstance(digits, int) or not 1 <= digits <= 17:
        raise ValueError(f"digits must be an int in 1..17, got {digits!r}")
    ffmt = "%%.%dG" % digits
    parts, args, unpack = [], [], []
    has_num = False
    for i, f in enumerate(fields):
        key = _esc(f.name).replace("%", "%%") + ":"
        a = f"a{i}"
        if f.is_vector:
            has_num = True
            parts.append(key + "[" + ",".join([ffmt] * f.kind) + "]")
            elems = [f"{a}_{j}" for j in range(f.kind)]
            unpack.append(", ".join(elems) + ("," if f.kind == 1 else "") + f" = {a}")
            args.extend(elems)
        elif f.kind == "float":
            has_num = True
            parts.append(key + ffmt)
            args.append(a)
        elif f.kind == "int":
            parts.append(key + "%d")
            args.append(a)
        elif f.kind == "str":
            parts.append(key + "%s")
            args.append(f"esc({a})")
        else:
            parts.append(key + "%s")
            args.append(f"('true' if {a} else 'false')")
    template = "{" + ",".join(parts) + "}"
    names = ", ".join(f"a{i}" for i in range(len(fields))) + ("," if len(fields) == 1 else "")
    body_lines = ([f"{names} = v"] + unpack
                  + [f"s = T % ({', '.join(args)}{',' if len(args) == 1 else ''})"])
    body = "\n".join(" " * 12 + line for line in body_lines)
    if has_num:  # a capital N only comes from NAN / INF (or a key / string: then look closer)
        check = (" " * 8 + "else:\n"
                 + " " * 12 + "if 'N' in s and ('NAN' in s or 'INF' in s):\n"
                 + " " * 16 + "s = reencode(v)")
    else:
        check = ""
    emit_lines = ["add(cid, ns, s.encode(), ns, n & 0xFFFFFFFF)", "n += 1"]
    if lock is not None:
        emit = " " * 8 + "with lock:\n" + "\n".join(" " * 12 + ln for ln in emit_lines)
    else:
        emit = "\n".join(" " * 8 + ln for ln in emit_lines)
    src = _CODE.replace("@BODY@", body).replace("@CHECK@", check).replace("@EMIT@", emit)

    slow = make_slow_encoder(topic, fields, ffmt)

    def tcheck(t: Any, seconds: bool) -> int:
        return time_ns_checked(t, topic, seconds)

    scope: dict = {}
    code = compile(src, f"<quav_telemetry encoder {topic}>", "exec")
    exec(code, {"__builtins__": __builtins__}, scope)
    write, write_ns, state, close = scope["factory"](template, _esc, add, cid, slow, round, tcheck, lock)
    write.source = write_ns.source = src  # the generated code, for debugging
    return write, write_ns, state, close


# --------------------------------------------------------------------------- free-form JSON

def _default(o: Any) -> Any:
    tolist = getattr(o, "tolist", None)  # numpy scalars and arrays
    if callable(tolist):
        return tolist()
    if isinstance(o, (set, frozenset, tuple)):
        return list(o)
    if isinstance(o, enum.Enum):
        return o.value
    if hasattr(o, "__dataclass_fields__"):
        import dataclasses
        return dataclasses.asdict(o)
    return str(o)


def _sanitize(o: Any, counter: list) -> Any:
    if isinstance(o, float):
        if math.isfinite(o):
            return o
        counter[0] += 1
        return None
    if isinstance(o, Mapping):
        return {str(k): _sanitize(v, counter) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_sanitize(v, counter) for v in o]
    if isinstance(o, (str, int, bool)) or o is None:
        return o
    return _sanitize(_default(o), counter)


_DUMPS = json.JSONEncoder(allow_nan=False, separators=(",", ":"), default=_default).encode


def dumps_safe(obj: Any) -> tuple[str, int]:
    """Compact JSON of any object: NaN/inf -> null (counted), numpy -> lists, other -> str."""
    try:
        return _DUMPS(obj), 0
    except ValueError:  # NaN/inf (or a circular reference, which _sanitize turns into RecursionError)
        counter = [0]
        try:
            clean = _sanitize(obj, counter)
        except RecursionError:
            raise ValueError("cannot JSON-encode a circular structure") from None
        return _DUMPS(clean), counter[0]

