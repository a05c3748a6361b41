"""quav_telemetry - MCAP logs shared by the autopilot and the plant, read by the ground tools.

Depends on ``mcap`` and ``numpy`` only (never on quav_autopilot / quav_sitl_plant).

Conventions (DESIGN.md "Logs")
------------------------------
* MCAP, one channel per signal group; message encoding ``json``, schema encoding
  ``jsonschema`` (generated from the field spec), or a Foxglove well-known schema by name
  (``foxglove.PoseInFrame``, ``foxglove.PosesInFrame``, ``foxglove.FrameTransform``) in JSON.
* ``log_time`` = ``publish_time`` = **simulated** time in ns (never wall time). The MCAP
  ``sequence`` is the channel's message counter (mod 2**32), so gaps are visible.
* Seeds, configuration and versions go in metadata records. The writer adds
  ``quav_telemetry`` (library/mcap/python versions, time base, compression, optionally the
  wall-clock creation time) at open and ``quav_telemetry.stats`` (messages and NaN/inf counts
  per topic) at close.
* Floats are written with 17 significant digits (``%.17G``): every float64 round-trips exactly.
  NaN/+-inf are written as JSON ``null`` and counted (``ch.nonfinite``, stats record); the file
  is always valid JSON. Generated schemas type numbers as plain ``"number"`` because
  Foxglove/Lichtblick reject a channel whose schema has a type array; ``LogWriter(...,
  nullable_schema=True)`` writes ``["number", "null"]`` instead (strict validation of NaN rows).

Writing
-------
::

    from quav_telemetry import LogWriter
    log = LogWriter("runs/r1/autopilot.mcap", metadata={"run": {"seed": 42, "scenario": "S4"}})
    ch = log.channel("/autopilot/control",
                     {"t": "float", "thrust": "float", "tau": 3, "omega": 4, "mode": "str"},
                     description="ISMC output", units={"thrust": "N", "tau": "N m"})
    ch.write(t_sim_s, (t, thrust, (tx, ty, tz), (w1, w2, w3, w4), "MISSION"))  # declared order
    ch.write_ns(t_sim_ns, values)          # integer sim time [ns] (exact, no float rounding)
    ch.write_dict(t_sim_s, {...})          # slower convenience form
    log.event("/autopilot/events", t_sim_s, {"kind": "mode", "text": "MISSION"})  # free-form dict
    log.metadata("config", {"kp": 1.5, "name": "x"})   # string map, non-str values JSON-encoded
    pose = log.pose_channel("/plant/pose")             # foxglove.PoseInFrame, frame "ned"
    pose.write(t_sim_s, (n, e, d), (qw, qx, qy, qz))   # project quaternion order (w, x, y, z)
    log.frame_transform(0.0)                           # NED inside a z-up "world" for Foxglove
    log.path_channel("/guidance/reference_path").write(t_sim_s, [(n, e, d), ...])
    blk = log.block_channel("/plant/truth_position", {"t": "float", "p": 3})   # packed float64 rows
    blk.add(t_sim_s, n, e, d)                          # an append; one message per 1000 rows
    log.flush()                                        # optional: push the open chunk to disk
    log.close()                                        # idempotent; or ``with LogWriter(...) as log:``

Field kinds: ``"float"`` (float64 scalar), ``k`` (int: vector of k floats, tuple/list/ndarray),
``"int"``, ``"str"``, ``"bool"``. Values are given as a tuple in the declared order.

Cost (measured on the 2-CPU dev VM, Python 3.11; ``benchmarks/bench_telemetry.py`` prints this
machine's numbers): the write path is generated code (a ``%`` template, one encode, mcap's
``add_message``; see ``quav_telemetry._spec``), ~14 us per 20-float message (70k msg/s) against
~20 us for ``json.dumps`` + ``add_message`` (1.4x); ``add_message`` alone is ~6 us of it, the
text alone 7 us against 13 us for ``json.dumps`` (1.9x). A message holding a NaN/inf takes the
per-value path (~2.3x slower); ``digits=9`` (lossy) costs ~9 us. A chunk (64 KiB default) is
compressed and written inline by the write that fills it: worst write ~0.7 ms with zstd at
64 KiB, ~3 ms at 256 KiB, ~12 ms at 1 MiB, same mean cost and file size. Memory stays flat
apart from mcap's chunk index (~400 B per chunk, <1 % of the JSON volume, kept for the summary
written at close).

A LogWriter is single-threaded unless ``thread_safe=True``. Wrong types / lengths raise
``TypeError`` / ``ValueError`` naming the channel and field; writes after ``close()`` raise
``ValueError``.

Reading
-------
::

    from quav_telemetry import read_log
    data = read_log("runs/r1/autopilot.mcap")        # LogReadError (a ValueError) if unreadable
    data.topics                                       # ['/autopilot/control', ...]
    s = data.series("/autopilot/control")             # {'t': (N,), 'tau': (N, 3), 'mode': [...],
                                                      #  'log_time_s': (N,)}; null -> NaN
    for t_s, msg in data.messages("/autopilot/events"): ...
    data.metadata["run"]                              # {'seed': '42', ...} (strings, as stored)
    data.metadata_json("run")                         # {'seed': 42, ...}
    data.nonfinite                                    # {'/autopilot/control': 0, ...}
    data.series("/plant/truth_position")              # a block channel: {'t': (N,), 'p': (N, 3), ...}

A truncated file (writer killed) raises :class:`TruncatedLogError` whose ``.partial`` holds the
messages of every complete chunk; ``read_log(path, allow_truncated=True)`` returns that log with
``data.truncated`` True and ``data.problem`` saying where it stops.
"""

from ._spec import Field, parse_fields, json_schema
from .reader import ChannelInfo, Log, LogReadError, TruncatedLogError, read_log
from .writer import (BLOCK_ENCODING, DEFAULT_CHUNK_SIZE, DEFAULT_COMPRESSION, NED_TO_ENU_XYZW, BlockChannel,
                     Channel, EventChannel, LogWriter, PathChannel, PoseChannel, __version__, log_path)

__all__ = [
    "LogWriter", "log_path", "Channel", "EventChannel", "PoseChannel", "PathChannel", "BlockChannel",
    "BLOCK_ENCODING",
    "read_log", "Log", "ChannelInfo", "LogReadError", "TruncatedLogError",
    "Field", "parse_fields", "json_schema",
    "DEFAULT_CHUNK_SIZE", "DEFAULT_COMPRESSION", "NED_TO_ENU_XYZW", "__version__",
]
