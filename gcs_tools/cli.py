"""quav-gcs: command the vehicle from a shell, like a ground station (MAVLink over UDP).

    quav-gcs [--listen HOST:PORT] [--sysid N] [--timeout S] [--connect-timeout S] COMMAND ...

    mission upload FILE|paper|ground       upload a QGC WPL (.txt/.waypoints), .json or .toml mission
    mission download [-o FILE] [--format wpl|json]
    mission export NAME|FILE [--format wpl|json] [-o FILE]   offline: no vehicle needed
    mission clear
    arm [--force]  |  disarm [--force]
    mode NAME                              hold, mission, land, rtl, takeoff (or PX4/QGC/MAVProxy names)
    takeoff [ALT]                          metres above home (default: the vehicle's, 2 m)
    start [--first N | --resume]           start the uploaded mission (default: from item 0)
    land  |  rtl
    wait [--for complete|disarmed|landed|hold] [--timeout S]
    status [--json] [--once]               one snapshot: mode, armed, landed, mission item, position
    fault list [--all] [--json]            what MAV_CMD_INJECT_FAILURE reaches in the plant (offline)
    fault inject UNIT TYPE [--instance N]  e.g. motor off --instance 2, gps wrong (needs SYS_FAILURE_EN 1)
    fault clear UNIT [--instance N]        FAILURE_TYPE_OK: clears what the unit was given

The vehicle sends its telemetry to our UDP port (--listen, default 127.0.0.1:14550, as QGroundControl);
we answer to where it sends from. Every timeout is in the vehicle's time (its time_boot_ms: simulated
time in lockstep), so scripts behave the same at any simulation speed; --connect-timeout is wall
seconds, for hearing the vehicle at all.

Exit status: 0 done; 1 the vehicle refused (its STATUSTEXT reason is printed), did not answer, or the
condition was not reached in time; 2 bad usage, a bad or unreadable mission file (naming the file and
field), or a port that cannot be bound; 3 the vehicle was not heard (no heartbeat, or it went silent).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable

from quav_config import ConfigError

EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_NOT_HEARD = 0, 1, 2, 3
PROG = "quav-gcs"


class UsageError(Exception):
    """A bad argument found after parsing (exit 2)."""


# ---------------------------------------------------------------------------------------- arguments

def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", text
    try:
        p = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}") from None
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"port must be 0..65535, got {p}")
    return host or "127.0.0.1", p


def _checked(parse: Callable[[str], Any], not_parsed: str, ok: Callable[[Any], bool], not_ok: str):
    """An argparse `type`: parse(text), then ok(value); the messages may name {text!r} and {v}."""
    def convert(text: str):
        try:
            v = parse(text)
        except ValueError:
            raise argparse.ArgumentTypeError(not_parsed.format(text=text)) from None
        if not ok(v):
            raise argparse.ArgumentTypeError(not_ok.format(text=text, v=v))
        return v
    return convert


def _positive(v: float) -> bool:
    return math.isfinite(v) and v > 0


_seconds = _checked(float, "expected seconds, got {text!r}", _positive, "must be > 0 and finite, got {text!r}")
_altitude = _checked(float, "altitude must be a number of metres, got {text!r}", _positive,
                     "altitude must be > 0 m and finite, got {text!r}")
_item_index = _checked(int, "item must be a whole number, got {text!r}", lambda v: v >= 0,
                       "item must be >= 0, got {v}")
_instance = _checked(int, "instance must be a whole number, got {text!r}", lambda v: 0 <= v <= 254,
                     "instance must be 0..254, got {v}")
_failure_instance = _checked(int, "instance must be a whole number, got {text!r}", lambda v: 0 <= v <= 255,
                             "instance must be 0..255, got {v}")
_sysid = _checked(int, "system id must be a whole number, got {text!r}", lambda v: 1 <= v <= 255,
                  "system id must be 1..255, got {v}")


def build_parser() -> argparse.ArgumentParser:
    from .commands import WAIT_CONDITIONS
    from .mission_files import FORMATS

    # connection options, accepted before or after the command (after wins); `fault` takes --instance
    # for the failing unit, so there the vehicle's instance goes before the command
    def connection_options(vehicle_instance: bool) -> argparse.ArgumentParser:
        conn = argparse.ArgumentParser(add_help=False)
        conn.add_argument("--listen", type=_host_port, default=argparse.SUPPRESS, metavar="HOST:PORT",
                          help="UDP address the vehicle sends telemetry to (default 127.0.0.1:14550)")
        conn.add_argument("--sysid", type=_sysid, default=argparse.SUPPRESS,
                          help="target system id (default 1)")
        if vehicle_instance:
            conn.add_argument("--instance", type=_instance, default=argparse.SUPPRESS, metavar="N",
                              help="the vehicle started with --instance N: system id N+1 (every vehicle sends "
                                   "to 14550)")
        conn.add_argument("--timeout", type=_seconds, default=argparse.SUPPRESS, metavar="S",
                          help="bound in VEHICLE seconds (default: 5 commands, 30 mission transfers, "
                               "3 status, 600 wait)")
        conn.add_argument("--connect-timeout", type=_seconds, default=argparse.SUPPRESS, metavar="S",
                          help="wall seconds to hear the vehicle (default 10)")
        conn.add_argument("--signing-key", default=argparse.SUPPRESS, metavar="FILE",
                          help="MAVLink 2 signing with the key in FILE (64 hex digits, or a passphrase as "
                               "MAVProxy's `signing key`): sign what we send, refuse what is not signed")
        return conn

    conn = connection_options(True)

    p = argparse.ArgumentParser(prog=PROG, parents=[conn],
                                description="Command the QUAV vehicle over MAVLink like a ground station.",
                                epilog="Exit status: 0 ok, 1 refused / no answer / not reached in time, "
                                       "2 usage or file error, 3 vehicle not heard.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    m = sub.add_parser("mission", help="upload, download, export or clear the mission")
    msub = m.add_subparsers(dest="mission_command", required=True, metavar="ACTION")
    up = msub.add_parser("upload", parents=[conn], help="upload a mission file or a packaged mission")
    up.add_argument("file", metavar="FILE", help="QGC WPL (.txt, .waypoints), .plan, .json, .toml, or paper/ground")
    dn = msub.add_parser("download", parents=[conn], help="download the vehicle's mission")
    dn.add_argument("-o", "--output", metavar="FILE", help="write here (default: stdout)")
    dn.add_argument("--format", choices=FORMATS, help="default: from -o's extension, else wpl")
    ex = msub.add_parser("export", help="write or convert a mission: QGC WPL 110, JSON or QGC .plan (offline)")
    ex.add_argument("mission", metavar="NAME_OR_FILE", help="paper, ground, or a .toml/.json/.plan/WPL file")
    ex.add_argument("--format", choices=FORMATS, help="default: from -o's extension, else wpl")
    ex.add_argument("-o", "--output", metavar="FILE", help="write here (default: stdout)")
    msub.add_parser("clear", parents=[conn], help="clear the vehicle's mission")

    for name, text in (("arm", "arm the motors"), ("disarm", "disarm the motors")):
        a = sub.add_parser(name, parents=[conn], help=text)
        a.add_argument("--force", action="store_true",
                       help="skip the pre-arm checks / disarm in the air (param2 = 21196)")
    md = sub.add_parser("mode", parents=[conn], help="set the flight mode")
    md.add_argument("name", metavar="NAME",
                    help="hold, mission, land, rtl, takeoff (also LOITER, AUTO.MISSION, Return, ...)")
    tk = sub.add_parser("takeoff", parents=[conn], help="take off (NAV_TAKEOFF)")
    tk.add_argument("altitude", nargs="?", type=_altitude, metavar="ALT",
                    help="metres above home (default: the vehicle's take-off altitude)")
    st = sub.add_parser("start", parents=[conn], help="start the uploaded mission (MISSION_START)")
    g = st.add_mutually_exclusive_group()
    g.add_argument("--first", type=_item_index, default=0, metavar="N", help="first item (default 0)")
    g.add_argument("--resume", action="store_true", help="from the vehicle's current item")
    sub.add_parser("land", parents=[conn], help="land where the vehicle is")
    sub.add_parser("rtl", parents=[conn], help="return to launch and land")
    fc = sub.add_parser("fence", help="upload, download or clear the geofence (a QGC .plan's geoFence)")
    fsub = fc.add_subparsers(dest="fence_command", required=True, metavar="{upload,download,clear}")
    fu = fsub.add_parser("upload", parents=[conn], help="upload a .plan file's geoFence polygons and circles")
    fu.add_argument("file", metavar="FILE.plan")
    fd = fsub.add_parser("download", parents=[conn], help="the vehicle's fence as a .plan (geoFence section)")
    fd.add_argument("-o", "--output", metavar="FILE", help="write here (default: stdout)")
    fsub.add_parser("clear", parents=[conn], help="remove the vehicle's fence")
    cb = sub.add_parser("calibrate", parents=[conn],
                        help="calibrate the IMU on the still vehicle (a long command: progress, then the result)")
    cb.add_argument("sensor", choices=("gyro", "accel", "cancel"),
                    help="gyro, accel (simple: still and level), or cancel the running calibration")
    w = sub.add_parser("wait", parents=[conn], help="wait (vehicle time) for a condition")
    w.add_argument("--for", dest="condition", choices=WAIT_CONDITIONS, default="complete",
                   help="complete (mission), disarmed, landed (on the ground), hold (default complete)")
    rp = sub.add_parser("report", help="tracking, effort and estimator numbers of a run's log (offline)")
    rp.add_argument("log", metavar="LOG", help="autopilot.mcap, or a `quav-sitl run --out` folder")
    rp.add_argument("--format", choices=("text", "markdown", "json"), default="text")
    rp.add_argument("-o", "--output", metavar="FILE", help="write here (default: stdout)")
    pp = sub.add_parser("plot", help="PNG figures of a run's log (offline; needs matplotlib)")
    pp.add_argument("log", metavar="LOG", help="autopilot.mcap, or a run folder")
    pp.add_argument("--out", required=True, metavar="DIR", help="folder for the PNG files")
    cp = sub.add_parser("compare", help="two runs' whole-mission numbers side by side (offline)")
    cp.add_argument("a", metavar="LOG_A")
    cp.add_argument("b", metavar="LOG_B")
    cp.add_argument("--format", choices=("text", "markdown", "json"), default="text")
    pr = sub.add_parser("param", help="list, get, set, save or load the vehicle's parameters")
    psub = pr.add_subparsers(dest="param_command", required=True, metavar="ACTION")
    pl = psub.add_parser("list", parents=[conn], help="every parameter (NAME VALUE)")
    pl.add_argument("--json", action="store_true", help="one JSON object name -> value")
    pg = psub.add_parser("get", parents=[conn], help="one parameter")
    pg.add_argument("name", metavar="NAME")
    ps = psub.add_parser("set", parents=[conn], help="set one parameter (exit 1 when the vehicle refuses)")
    ps.add_argument("name", metavar="NAME")
    ps.add_argument("value", type=float, metavar="VALUE")
    pv = psub.add_parser("save", parents=[conn], help="write every parameter to FILE (NAME VALUE lines)")
    pv.add_argument("file", metavar="FILE")
    pd = psub.add_parser("load", parents=[conn], help="set every parameter FILE names (MAVProxy or QGC format)")
    pd.add_argument("file", metavar="FILE")
    fconn = connection_options(False)
    ft = sub.add_parser("fault", help="inject or clear a failure (MAV_CMD_INJECT_FAILURE), or list what they become")
    ftsub = ft.add_subparsers(dest="fault_command", required=True, metavar="{list,inject,clear}")
    fl = ftsub.add_parser("list", help="which units and types the plant simulates, and as what (offline)")
    fl.add_argument("--all", action="store_true", help="also the pairs that are refused, with why")
    fl.add_argument("--json", action="store_true", help="the table as JSON")
    fi = ftsub.add_parser("inject", parents=[fconn], help="inject a failure: UNIT TYPE (see 'fault list')")
    fi.add_argument("unit", metavar="UNIT", help="gyro, accel, mag, baro, gps, vio, motor, ... (PX4's FAILURE_UNIT)")
    fi.add_argument("type", metavar="TYPE", help="off, stuck, garbage, wrong, slow, delayed, ... (FAILURE_TYPE)")
    fx = ftsub.add_parser("clear", parents=[fconn], help="clear what a unit was given (FAILURE_TYPE_OK)")
    fx.add_argument("unit", metavar="UNIT")
    for q in (fi, fx):
        q.add_argument("--instance", dest="failure_instance", type=_failure_instance, default=0, metavar="N",
                       help="the unit's instance: motor 1-4, 0 = all motors or the only sensor (default 0); "
                            "the vehicle's --instance goes before 'fault'")
    s = sub.add_parser("status", parents=[conn], help="status: a snapshot, or a live view with --watch")
    s.add_argument("--json", action="store_true", help="one JSON object (per refresh with --watch)")
    s.add_argument("--once", action="store_true", help="one snapshot and exit (the default)")
    s.add_argument("--watch", action="store_true", help="refresh until Ctrl-C (or --count) on the vehicle's clock")
    s.add_argument("--interval", type=_seconds, default=1.0, metavar="S", help="--watch: vehicle seconds between refreshes")
    s.add_argument("--count", type=int, default=0, metavar="N", help="--watch: stop after N refreshes (0: never)")
    return p


def _defaults(args: argparse.Namespace) -> argparse.Namespace:
    if hasattr(args, "instance"):
        if hasattr(args, "sysid") and args.sysid != args.instance + 1:
            raise UsageError(f"--instance {args.instance} is system id {args.instance + 1}, not --sysid {args.sysid}")
        args.sysid = args.instance + 1
    for key, value in (("listen", ("127.0.0.1", 14550)), ("sysid", 1), ("timeout", None),
                       ("connect_timeout", 10.0), ("signing_key", None)):
        if not hasattr(args, key):
            setattr(args, key, value)
    return args


# ---------------------------------------------------------------------------------------- running

def _say(*parts) -> None:
    print(*parts, flush=True)


def _err(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def _report(what: str, texts: list[str]) -> None:
    _say(what + (f" (vehicle: {'; '.join(texts)})" if texts else ""))


def cmd_export(args) -> int:
    from .mission_files import export_mission, format_of, text_to_items
    fmt = args.format or (format_of(args.output) if args.output else "wpl")
    text = export_mission(args.mission, fmt, args.output)
    if args.output:
        n = len(text_to_items(text, fmt, args.output))
        _say(f"exported {args.mission} ({n} items) to {args.output} as {fmt}")
    else:
        sys.stdout.write(text)
    return EXIT_OK


def cmd_offline_log(args) -> int:
    """report / plot / compare: read logs, no vehicle."""
    from .report import ReportError, build_report, compare, format_compare, format_report, load_run

    try:
        if args.command == "report":
            text = format_report(build_report(load_run(args.log)), args.format)
            _write_or_print(text, args.output, f"report of {args.log} written to {args.output}")
        elif args.command == "compare":
            a, b = build_report(load_run(args.a)), build_report(load_run(args.b))
            sys.stdout.write(format_compare(compare(a, b), args.format))
        else:
            from .plots import plot_run
            paths = plot_run(load_run(args.log), args.out)
            _say(f"{len(paths)} figures in {args.out}: " + ", ".join(p.name for p in paths))
    except ReportError as exc:
        raise UsageError(str(exc)) from None
    except RuntimeError as exc:          # matplotlib missing
        raise UsageError(str(exc)) from None
    return EXIT_OK


def cmd_fault_list(args) -> int:
    """The MAVLink failure table: which units and types the plant simulates, and as what (offline)."""
    from .fault_client import format_mapping, mapping
    rows = mapping()
    if args.json:
        _say(json.dumps(rows if args.all else [r for r in rows if r["becomes"] is not None]))
    else:
        _say(format_mapping(rows, args.all))
    return EXIT_OK


FENCE = 1      # MAV_MISSION_TYPE_FENCE


def _fence_file(path: str) -> list:
    """The FENCE plan of a .plan file (exit 2 naming the file and field when it has none or a bad one)."""
    from .mission_files import MissionFileError
    from .plan_files import plan_to_fence_items
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise MissionFileError(path, "file", exc.strerror or str(exc)) from None
    items = plan_to_fence_items(text, path)
    if not items:
        raise UsageError(f"{path}: no geoFence polygons or circles (use 'fence clear' to clear)")
    return items


def _write_or_print(text: str, output: str | None, said: str) -> None:
    """A download to its -o file (then `said`), or to stdout."""
    if output:
        Path(output).write_text(text)
        _say(said)
    else:
        sys.stdout.write(text)


def _zones(items) -> str:
    """'2 polygons, 1 circle' of a FENCE plan (a polygon is param1 consecutive vertex items)."""
    polygons = circles = i = 0
    while i < len(items):
        it = items[i]
        if it.command in (5001, 5002):
            polygons += 1
            i += max(1, int(it.param1))
            continue
        circles += it.command in (5003, 5004)
        i += 1
    return f"{polygons} polygon{'s' * (polygons != 1)}, {circles} circle{'s' * (circles != 1)}"


def _timeout(args, kind: str) -> float:
    from .commands import DEFAULT_TIMEOUTS
    return args.timeout if args.timeout is not None else DEFAULT_TIMEOUTS[kind]


def _run_online(args) -> int:
    from . import commands as c
    from .mission_files import format_of, items_to_text, mission_items
    from quav_autopilot.api import modes

    # everything that can be checked without the vehicle, first
    items = mode = None
    if args.command == "mission" and args.mission_command == "upload":
        items = mission_items(args.file)
        if not items:
            raise UsageError(f"{args.file}: no mission items (use 'mission clear' to clear)")
    if args.command == "fence" and args.fence_command == "upload":
        items = _fence_file(args.file)
    if args.command in ("mission", "fence") and getattr(args, "output", None) and \
            (args.command == "fence" or args.mission_command == "download"):
        out_dir = Path(args.output).resolve().parent
        if not out_dir.is_dir():
            raise UsageError(f"{args.output}: folder {out_dir} does not exist")
    if args.command == "mode":
        mode = modes.from_name(args.name)
        if mode is None:
            names = sorted({n.lower() for t in (modes.MAVUTIL_NAMES, modes.QGC_NAMES, modes.PX4_NAMES)
                            for n in t.values()} | {m.name.lower() for m in modes.PX4_MODES})
            raise UsageError(f"mode {args.name!r}: unknown; one of {', '.join(names)}")

    if args.command == "param" and args.param_command == "load":
        _read_param_file(args.file)            # a bad file is reported before any connection
    if args.command == "fault":
        from .fault_client import params as fault_params
        try:
            fault_params(args.unit, getattr(args, "type", "ok"), args.failure_instance)
        except ValueError as exc:              # an unknown name is reported before any connection
            raise UsageError(str(exc)) from None
    key = None
    if args.signing_key:
        from quav_wire.keyfile import KeyFileError, read_key_file
        try:
            key = read_key_file(args.signing_key)
        except KeyFileError as exc:
            raise UsageError(str(exc)) from None
    try:
        link = c.connect(args.listen, args.sysid, args.connect_timeout, signing_key=key)
    except OSError as exc:
        raise UsageError(f"cannot listen on {args.listen[0]}:{args.listen[1]}: {exc.strerror or exc} "
                         f"(is another ground station using the port?)") from None
    v = link.v
    try:
        cmd = args.command
        if cmd == "mission":
            sub = args.mission_command
            if sub == "upload":
                c.upload(v, items, _timeout(args, "transfer"))
                _say(f"uploaded {len(items)} items from {args.file} to system {args.sysid}")
            elif sub == "download":
                got = c.download(v, _timeout(args, "transfer"))
                fmt = args.format or (format_of(args.output) if args.output else "wpl")
                _write_or_print(items_to_text(got, fmt, args.output or "<download>"), args.output,
                                f"downloaded {len(got)} items from system {args.sysid} to {args.output} as {fmt}")
            else:
                c.clear(v, _timeout(args, "transfer"))
                _say(f"cleared the mission of system {args.sysid}")
        elif cmd == "arm":
            _report("armed" + (" (forced)" if args.force else ""), c.arm(v, args.force, _timeout(args, "command")))
        elif cmd == "disarm":
            _report("disarmed" + (" (forced)" if args.force else ""),
                    c.disarm(v, args.force, _timeout(args, "command")))
        elif cmd == "mode":
            _report(f"mode {modes.name(mode)}", c.set_mode(v, mode, _timeout(args, "command")))
        elif cmd == "fence":
            sub = args.fence_command
            if sub == "upload":
                c.upload(v, items, _timeout(args, "transfer"), FENCE)
                _say(f"uploaded the fence of {args.file} ({_zones(items)}) to system {args.sysid}")
            elif sub == "download":
                from .plan_files import fence_items_to_plan
                got = c.download(v, _timeout(args, "transfer"), FENCE)
                _write_or_print(fence_items_to_plan(got), args.output,
                                f"downloaded the fence of system {args.sysid} ({_zones(got)}) to {args.output}")
            else:
                c.clear(v, _timeout(args, "transfer"), FENCE)
                _say(f"cleared the fence of system {args.sysid}")
        elif cmd == "calibrate":
            def progress(pct: int) -> None:
                _say(f"{args.sensor} calibration: {pct}%")
            done = {"cancel": "calibration cancelled"}.get(args.sensor, f"{args.sensor} calibrated")
            _report(done, c.calibrate(v, args.sensor, _timeout(args, "command"), progress))
        elif cmd == "takeoff":
            _report("taking off" + (f" to {args.altitude:g} m" if args.altitude else ""),
                    c.takeoff(v, args.altitude, _timeout(args, "command")))
        elif cmd == "start":
            first = None if args.resume else args.first
            _report("mission started" + ("" if first is None else f" from item {first}"),
                    c.start_mission(v, first, _timeout(args, "command")))
        elif cmd == "land":
            _report("landing", c.land(v, _timeout(args, "command")))
        elif cmd == "rtl":
            _report("returning to launch", c.rtl(v, _timeout(args, "command")))
        elif cmd == "wait":
            t = c.wait_for(v, args.condition, _timeout(args, "wait"))
            _say(f"{args.condition} at vehicle time {t:.3f} s")
        elif cmd == "param":
            _param(v, args)
        elif cmd == "fault":
            from .fault_client import inject
            kind = args.type if args.fault_command == "inject" else "ok"
            done = (f"{args.unit} {kind}" if kind != "ok" else f"{args.unit} cleared") + \
                (f" (instance {args.failure_instance})" if args.failure_instance else "")
            _report(f"fault {done}: ACCEPTED by the plant",
                    inject(v, args.unit, kind, args.failure_instance, _timeout(args, "command")))
        elif cmd == "status":
            d = c.snapshot(v, _timeout(args, "status"))
            if not args.watch:
                _say(json.dumps(d) if args.json else c.format_status(d))
            else:
                _watch(v, args, d)
        else:  # pragma: no cover - argparse enforces the choices
            raise UsageError(f"unknown command {cmd!r}")
    finally:
        v.close()
    return EXIT_OK


def _watch(v, args, first: dict) -> None:
    """The live view: a snapshot every --interval of vehicle time; a terminal is redrawn in place,
    anything else (a pipe, a file) gets one JSON line or one text block per refresh."""
    from . import commands as c

    tty = sys.stdout.isatty() and not args.json
    d, n = first, 0
    while True:
        if args.json:
            _say(json.dumps(d))
        else:
            text = c.format_status(d)
            _say(("\x1b[H\x1b[2J" + text) if tty else text + "\n")
        n += 1
        if args.count and n >= args.count:
            return
        t_next = v.vehicle_time + args.interval
        if not v.wait(lambda: v.vehicle_time >= t_next, args.interval + 30.0):
            raise c.Refused("the vehicle's clock stopped")
        d = c.status_dict(v)


def _fmt(value) -> str:
    return str(value) if isinstance(value, int) else f"{value:.9g}"


def _param(v, args) -> None:
    from .commands import Refused
    from .param_client import INT32

    sub = args.param_command
    t = _timeout(args, "command")
    if sub in ("list", "save"):
        params = v.fetch_params(_timeout(args, "transfer"))
        if sub == "save":
            lines = [f"{p.name}\t{_fmt(p.value)}" for p in params.values()]
            Path(args.file).write_text("# parameters of system %d (NAME VALUE)\n" % args.sysid + "\n".join(lines) + "\n")
            _say(f"saved {len(lines)} parameters of system {args.sysid} to {args.file}")
        elif args.json:
            _say(json.dumps({p.name: p.value for p in params.values()}))
        else:
            for p in params.values():
                _say(f"{p.name:<16} {_fmt(p.value)}")
        return
    if sub == "get":
        p = v.read_param(args.name, t)
        if p is None:
            raise Refused(f"the vehicle has no parameter {args.name!r}")
        _say(f"{p.name:<16} {_fmt(p.value)}")
        return
    if sub == "set":
        wanted = {args.name: args.value}
    else:
        wanted = _read_param_file(args.file)
    for name, value in wanted.items():
        try:
            ok, echo, text = v.set_param(name, value, t)
        except KeyError as exc:
            raise Refused(str(exc.args[0])) from None
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        if not ok:
            raise Refused(f"{name}: refused, still {_fmt(echo.value)}" + (f" ({text})" if text else ""))
        _say(f"{name} = {_fmt(echo.value)}" + (" (INT32)" if echo.type == INT32 else ""))


def _read_param_file(path: str) -> dict[str, float]:
    """The vehicle's own parameter-file reader (MAVProxy, QGC or our format); errors name file and line."""
    from quav_autopilot.api import ParamFileError, read_param_file

    try:
        out = {name: value for _, name, value in read_param_file(path)}
    except ParamFileError as exc:
        raise UsageError(str(exc)) from None
    if not out:
        raise UsageError(f"{path}: no parameters")
    return out


def main(argv: list[str] | None = None) -> int:
    from .commands import Refused
    from .connection import LinkLost

    parser = build_parser()
    args = parser.parse_args(argv)                # usage errors exit 2 here
    try:
        args = _defaults(args)
    except UsageError as exc:
        parser.error(str(exc))
    try:
        if args.command == "mission" and args.mission_command == "export":
            return cmd_export(args)
        if args.command in ("report", "plot", "compare"):
            return cmd_offline_log(args)
        if args.command == "fault" and args.fault_command == "list":
            return cmd_fault_list(args)
        return _run_online(args)
    except UsageError as exc:
        _err(f"error: {exc}")
        return EXIT_USAGE
    except ConfigError as exc:          # MissionFileError: names the file, line/item and field
        _err(f"error: {exc}")
        return EXIT_USAGE
    except OSError as exc:              # e.g. an unwritable -o file
        name = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        _err(f"error: {name}{exc.strerror or exc}")
        return EXIT_USAGE
    except Refused as exc:
        _err(str(exc))
        return EXIT_REFUSED
    except LinkLost as exc:
        _err(f"vehicle not heard: {exc}")
        return EXIT_NOT_HEARD
    except KeyboardInterrupt:
        _err("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
