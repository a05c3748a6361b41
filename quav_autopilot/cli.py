"""quav-autopilot: the control stack as a process (HIL link to the plant, MAVLink to ground tools)."""
from __future__ import annotations

import argparse
import json
import sys

from quav_config import ConfigError, load_toml
from quav_wire.keyfile import KeyFileError, read_key_file
from quav_wire.lifetime import catch_stop_signals, early_stop, end_with_parent

from .params import ParamFileError


def _value(raw: str):
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return raw


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quav-autopilot", description=__doc__)
    p.add_argument("--config", help="autopilot TOML (default: the packaged autopilot.toml)")
    p.add_argument("--controller", help="controller TOML (default: the packaged controller.toml)")
    p.add_argument("--instance", type=int, default=0, help="instance N: sysid N+1, every port offset by N")
    p.add_argument("--transport", choices=("udp", "zenoh", "tcp"),
                   help="HIL transport (default udp; tcp = PX4's simulator protocol, we connect)")
    p.add_argument("--plant-port", type=int, help="the plant's UDP port (default 14600 + N; tcp: 4560 + N)")
    p.add_argument("--zenoh-endpoint", help="the plant's Zenoh endpoint (default tcp/127.0.0.1:7447 + N)")
    p.add_argument("--hil-port", type=int, default=0, help="our local UDP port on the HIL link (default: any free)")
    p.add_argument("--spin-us", type=float, default=0.0,
                   help="HIL link: busy-poll this many us before sleeping (lockstep speed-up; default 0)")
    p.add_argument("--gcs-port", type=int, help="our GCS UDP port (default 18570 + N; 0 = any free port)")
    p.add_argument("--gcs-remote", action="append", metavar="HOST:PORT",
                   help="where telemetry goes (repeatable; default 127.0.0.1:14550 and 127.0.0.1:14540 + N)")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing on the GCS link with the key in FILE: 64 hex digits, or a passphrase "
                        "(key = sha256 of it, as MAVProxy's `signing key`); unsigned frames are then refused")
    p.add_argument("--no-signing-setup", action="store_true",
                   help="refuse every SETUP_SIGNING (by default a key may be provisioned while none is set)")
    p.add_argument("--no-lockstep", action="store_true", help="run on the host's clock instead of HIL time")
    p.add_argument("--state-source", choices=("odometry", "ground_truth", "ground_truth_imu"),
                   help="odometry (mocap, default), ground_truth (HIL_STATE_QUATERNION), ground_truth_imu "
                        "(that, aided by HIL_SENSOR: flies with the robust profile)")
    p.add_argument("--inertia", choices=("table", "as-simulated"), help="the controller's inertia set")
    p.add_argument("--profile", default="default",
                   help="controller gain profile: default (general use), paper (reproduces the paper), robust, "
                        "or a TOML file")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", default=[],
                   help="controller setting, e.g. estimator.feedback=true (applied over the profile)")
    p.add_argument("--params", metavar="FILE", help="start from this parameter file (NAME VALUE lines, "
                   "MAVProxy's `param save` or QGC's .params); MAV_CMD_PREFLIGHT_STORAGE reads/writes it")
    p.add_argument("--out", help="the log: a file, or a directory to write autopilot.mcap in (as quav-sitl run "
                   "--out takes)")
    p.add_argument("--log-rate", type=float, help="Hz of the control channels in the log (default 1000)")
    p.add_argument("--silence-timeout", type=float, help="wall seconds without HIL data before giving up")
    p.add_argument("--cprofile", metavar="FILE", help="write a cProfile of the run here (development)")
    return p


def main(argv: list[str] | None = None) -> int:
    catch_stop_signals()                 # a stop while starting up is a normal stop, once running
    end_with_parent()                    # started by a tool or test: do not outlive it
    args = build_parser().parse_args(argv)
    try:
        if args.cprofile:
            import cProfile
            prof = cProfile.Profile()
            try:
                return prof.runcall(_run, args)
            finally:
                prof.dump_stats(args.cprofile)
        return _run(args)
    except (ConfigError, ParamFileError) as exc:
        print(f"quav-autopilot: {exc}", file=sys.stderr)
        return 2
    except KeyFileError as exc:
        print(f"quav-autopilot: error: {exc}", file=sys.stderr)
        return 2


def open_signing(key_file: str | None, unix_now: float):
    """The GCS link's signing state: the key file's key (or none: off until a SETUP_SIGNING) and the
    clock its timestamps follow. That clock is UTC, read here once by the I/O shell at start, plus the
    vehicle's time (quav_wire/signing.py:LinkSigning.local_timestamp): the control code reads no wall
    time, lockstep runs stay deterministic, and the timestamps still start near the GCS's UTC-based ones
    (a stream more than a minute behind the receiver's is refused). Lockstep faster than real time runs
    ahead of UTC, which the spec allows; slower, it falls behind, but every accepted GCS frame pulls it
    up (never behind the newest accepted timestamp, as the spec says), and it is +1 per frame sent."""
    from quav_wire.signing import LinkSigning, crc_extras, timestamp_of_unix
    key = read_key_file(key_file) if key_file else None
    return LinkSigning(key, link_id=0, crc_extras=crc_extras(), epoch=timestamp_of_unix(unix_now))


def _run(args) -> int:
    from .config import autopilot_config
    from .control.config import controller_config, load_controller_config, load_profile

    over = {}
    if args.transport:
        over["hil.transport"] = args.transport
    if args.plant_port is not None:
        over["hil.tcp_port" if args.transport == "tcp" else "hil.plant_port"] = args.plant_port
    if args.zenoh_endpoint:
        over["hil.zenoh_endpoint"] = args.zenoh_endpoint
    if args.gcs_port is not None:
        over["gcs.local_port"] = args.gcs_port
    if args.gcs_remote:
        over["gcs.remotes"] = args.gcs_remote
    if args.no_lockstep:
        over["hil.lockstep"] = False
    if args.state_source:
        over["hil.state_source"] = args.state_source
    if args.log_rate is not None:
        over["log.rate_hz"] = args.log_rate
    if args.silence_timeout is not None:
        over["hil.silence_timeout_s"] = args.silence_timeout
    data = load_toml(args.config) if args.config else None
    cfg = autopilot_config(data, args.config or "autopilot.toml", over, args.instance)
    if args.instance and args.plant_port is not None:
        cfg = _replace(cfg, **{"tcp_port" if cfg.transport == "tcp" else "plant_port": args.plant_port})
    if args.instance and args.gcs_port is not None:
        cfg = _replace(cfg, gcs_local_port=args.gcs_port)
    if args.instance and args.zenoh_endpoint:
        cfg = _replace(cfg, zenoh_endpoint=args.zenoh_endpoint)
    if args.instance and args.gcs_remote:       # ports given on the command line are taken as they are
        from .config import _remotes
        cfg = _replace(cfg, gcs_remotes=_remotes(args.gcs_remote, "--gcs-remote"))
    c_over = dict(load_profile(args.profile))
    for item in args.set:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ConfigError("--set", item, "expected NAME=VALUE")
        c_over[key] = _value(raw)
    if args.inertia:
        c_over["model.inertia"] = args.inertia
    ctrl = (load_controller_config(args.controller, c_over) if args.controller
            else controller_config(overrides=c_over))
    import time
    signing = open_signing(args.signing_key, time.time())
    return serve(cfg, ctrl, args.out, " ".join(sys.argv), hil_port=args.hil_port, spin_us=max(0.0, args.spin_us),
                 params_file=args.params, signing=signing, signing_setup=not args.no_signing_setup)


def _replace(cfg, **kw):
    from dataclasses import replace
    return replace(cfg, **kw)


def serve(cfg, ctrl, out: str | None, command_line: str = "", hil_port: int = 0, spin_us: float = 0.0,
          params_file: str | None = None, signing=None, signing_setup: bool = True) -> int:
    """Open the links and the log, run the loop until stopped, write the summary. signing: the GCS link's
    quav_wire.signing.LinkSigning (None: none, SETUP_SIGNING unknown); signing_setup False: SETUP_SIGNING
    is not handled (counted unknown), the key stays the key file's."""
    from quav_wire.transport import TcpLink, UdpLink, ZenohLink

    from .app import Autopilot
    from .gcs_endpoint import GcsEndpoint
    from .link.gcs import GcsLink
    from .runner import Stop, run_lockstep, run_realtime

    log = None
    if out:
        from quav_telemetry import LogWriter, log_path
        path = log_path(out, "autopilot.mcap")
        try:
            log = LogWriter(path)
        except OSError as exc:
            print(f"quav-autopilot: error: cannot write the log {path}: {exc.strerror or exc}", file=sys.stderr)
            return 2
        log.metadata("run", {"process": "autopilot", "sysid": cfg.sysid, "transport": cfg.transport,
                             "lockstep": cfg.lockstep, "state_source": cfg.state_source,
                             "instance": cfg.instance, "command_line": command_line})
        log.metadata("autopilot_config", {k: json.dumps(v) for k, v in cfg.raw.items()})
        log.metadata("controller", ctrl.raw)
    ap = Autopilot(cfg, ctrl, log)
    if params_file:
        from pathlib import Path
        ap.param_service.storage_path = params_file
        if Path(params_file).exists():
            changed = ap.load_params(params_file)
            print(f"quav-autopilot: parameters from {params_file}: {len(changed)} changed", flush=True)
    gcs = GcsLink(ap.vehicle, sysid=cfg.sysid, compid=cfg.compid, params=ap.param_service,
                  signing=signing if signing_setup else None)
    ap.attach_gcs(gcs)
    if cfg.transport == "udp":
        hil = UdpLink(("127.0.0.1", hil_port), (cfg.plant_host, cfg.plant_port), spin_s=spin_us * 1e-6,
                      only_remote=True)    # the plant is paired by its address: strangers are dropped unread
    elif cfg.transport == "tcp":
        hil = TcpLink((cfg.plant_host, cfg.tcp_port), listen=False, connect_timeout_s=cfg.silence_timeout_s)
    else:
        hil = ZenohLink(cfg.sysid, "autopilot", cfg.zenoh_endpoint, listen=False, spin_s=spin_us * 1e-6)
    ep = GcsEndpoint(cfg.gcs_local_port, cfg.gcs_remotes, own_sysid=cfg.sysid, signing=signing)
    stop = Stop()
    stop.install()
    stop.requested = early_stop() is not None
    print(f"quav-autopilot: sysid {cfg.sysid}, HIL {cfg.transport} "
          f"{ {'udp': cfg.plant_port, 'tcp': cfg.tcp_port}.get(cfg.transport, cfg.zenoh_endpoint)}, GCS port {ep.port} -> "
          + ", ".join(f"{h}:{p}" for h, p in cfg.gcs_remotes)
          + ("" if cfg.lockstep else ", real time")
          + (", signed" if signing is not None and signing.key is not None else ""), flush=True)
    try:
        loop = run_lockstep if cfg.lockstep else run_realtime
        code = loop(ap, hil, ep, stop, cfg.silence_timeout_s, log=lambda m: print(m, flush=True))
    finally:
        summary = ap.mission_summary()
        stats = {**ap.stats_dict(), "gcs": gcs.link_stats,
                 "gcs_endpoint": ep.stats,
                 "gcs_signing": None if signing is None else signing.stats,
                 "hil_link": hil.stats.as_dict()}
        if log is not None:
            if summary is not None:
                log.metadata("summary", {k: json.dumps(v) for k, v in summary.items()})
            log.metadata("stats", {k: json.dumps(v) for k, v in stats.items()})
            log.close()
        hil.close()
        ep.close()
        print("AUTOPILOT SUMMARY " + json.dumps(summary), flush=True)
        print("AUTOPILOT STATS " + json.dumps(stats, default=str), flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
