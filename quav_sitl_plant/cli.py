"""`quav-plant`: the simulated quad-rotor as a process speaking the PX4 simulator protocol.

    quav-plant [--scenario S1..S8|ground|FILE] [--inertia table|as-simulated] [--vehicle FILE]
               [--config SENSORS.toml] [--seed N] [--instance N]
               [--transport udp|zenoh|tcp] [--port P] [--zenoh-endpoint tcp/127.0.0.1:P]
               [--no-lockstep] [--speed X] [--rate HZ] [--duration S] [--timeout S]
               [--out plant.mcap|none] [--log-rate HZ] [--integrator rk4|euler]

Ports for instance N (sysid N + 1): UDP 127.0.0.1:(14600 + N), Zenoh listen tcp/127.0.0.1:(7447 + N)
(keys quav/<sysid>/hil/sensor, quav/<sysid>/hil/actuator), TCP 127.0.0.1:(4560 + N).
Exit codes: 0 done (duration reached, or SIGTERM/SIGINT), 2 bad arguments / files / ports,
3 the autopilot stayed silent past --timeout. The last stdout line is `PLANT STATS {json}`.
"""
from __future__ import annotations

import argparse
import math
import sys

from quav_wire.lifetime import catch_stop_signals, end_with_parent

__all__ = ["main", "build_parser", "config_from_args"]


def _positive_float(name: str, allow_zero: bool = False):
    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
            raise argparse.ArgumentTypeError(
                f"{name} must be {'>= 0' if allow_zero else '> 0'} and finite, got {text!r}")
        return v
    return conv


def _int_range(name: str, lo: int, hi: int):
    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{name} must be in {lo}..{hi}, got {v}")
        return v
    return conv


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="quav-plant",
        description="QUAV SITL plant: rigid-body quad-rotor dynamics and sensors over the PX4 "
                    "simulator MAVLink protocol (HIL_SENSOR, ODOMETRY, HIL_GPS, "
                    "HIL_STATE_QUATERNION out; HIL_ACTUATOR_CONTROLS, HEARTBEAT in).",
        epilog="Ports for instance N: udp 127.0.0.1:14600+N, zenoh tcp/127.0.0.1:7447+N, "
               "tcp 127.0.0.1:4560+N. Exit codes: 0 done, 2 bad arguments, 3 autopilot silent.")
    g = p.add_argument_group("vehicle and scenario")
    g.add_argument("--scenario", default="S1",
                   help="built-in scenario (S1..S8, ground) or a scenario TOML file (default S1)")
    g.add_argument("--inertia", default="as-simulated",
                   help="inertia set of the vehicle file: table | as-simulated (default)")
    g.add_argument("--vehicle", default=None, metavar="FILE",
                   help="vehicle TOML file (default: the packaged paper vehicle)")
    g.add_argument("--config", default=None, metavar="FILE",
                   help="sensor configuration TOML (rates, noise, bias, faults, home, seed)")
    g.add_argument("--seed", type=_int_range("--seed", 0, 2**63 - 1), default=None,
                   help="seed of the sensor noise (overrides the config file's; default 0)")
    g.add_argument("--instance", type=_int_range("--instance", 0, 254), default=0,
                   help="vehicle instance N: sysid N+1, every default port + N (default 0)")
    g.add_argument("--integrator", choices=("rk4", "euler"), default="rk4")
    g = p.add_argument_group("link")
    g.add_argument("--transport", choices=("udp", "zenoh", "tcp"), default="udp",
                   help="udp (default), zenoh, or tcp (the plant listens, PX4 style)")
    g.add_argument("--port", type=_int_range("--port", 1, 65535), default=None,
                   help="UDP/TCP port to bind on 127.0.0.1 (default 14600+N for udp, 4560+N for tcp)")
    g.add_argument("--zenoh-endpoint", default=None, metavar="EP",
                   help="Zenoh listen endpoint (default tcp/127.0.0.1:7447+N)")
    g.add_argument("--autopilot-port", type=_int_range("--autopilot-port", 1, 65535), default=None,
                   help="udp: pair with the autopilot sending from 127.0.0.1:PORT from the start (quav-autopilot "
                        "--hil-port; default: the first valid sender)")
    g.add_argument("--fault-endpoint", default=None, metavar="EP",
                   help="serve live fault requests over Zenoh on this listen endpoint, e.g. "
                        "tcp/127.0.0.1:7460 (any HIL transport; default: off)")
    g = p.add_argument_group("time")
    ls = g.add_mutually_exclusive_group()
    ls.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                    help="step only after the actuator reply to the last sample (default)")
    ls.add_argument("--no-lockstep", dest="lockstep", action="store_false",
                    help="free-run on the wall clock, applying the latest command received")
    g.add_argument("--speed", type=_positive_float("--speed", allow_zero=True), default=1.0,
                   help="pacing: 1 = real time (default), N = N x faster, 0 = as fast as possible")
    g.add_argument("--rate", type=_positive_float("--rate"), default=1000.0,
                   help="physics (and HIL_SENSOR) rate [Hz], a whole number of us per step (default 1000)")
    g.add_argument("--duration", type=_positive_float("--duration"), default=None,
                   help="stop after this many simulated seconds (default: run until stopped)")
    g.add_argument("--spin-us", type=float, default=0.0,
                   help="UDP: busy-poll this many us before sleeping while waiting (lockstep speed-up; default 0)")
    g.add_argument("--max-catchup-ms", type=_positive_float("--max-catchup-ms", allow_zero=True), default=5.0,
                   help="free-run: a step this late is caught up; later, the clock re-bases (default 5)")
    g.add_argument("--timeout", type=_positive_float("--timeout"), default=10.0,
                   help="stop (exit 3) if the autopilot is silent this many wall seconds (default 10)")
    g = p.add_argument_group("log")
    g.add_argument("--out", default="plant.mcap",
                   help="MCAP log file, or a directory to write plant.mcap in (default plant.mcap; 'none': no log)")
    g.add_argument("--log-rate", type=_positive_float("--log-rate"), default=1000.0,
                   help="truth logging rate [Hz] (default 1000)")
    return p


def config_from_args(args: argparse.Namespace, argv: list[str]):
    """RunConfig from parsed arguments; raises ConfigError / ValueError with a clear message."""
    from quav_config import ConfigError

    from .runner import RunConfig
    from .scenario import load_scenario
    from .sensors import load_sensor_config
    from .vehicle import INERTIA_SETS, load_vehicle

    dt_us = 1e6 / args.rate
    if abs(dt_us - round(dt_us)) > 1e-6:
        raise ValueError(f"--rate {args.rate:g} Hz: the step must be a whole number of microseconds "
                         f"(e.g. 1000, 500, 400, 250 Hz), got {dt_us:g} us")
    if args.log_rate > args.rate:
        raise ValueError(f"--log-rate {args.log_rate:g} Hz exceeds the physics rate {args.rate:g} Hz")
    if args.vehicle is None and args.inertia not in INERTIA_SETS:
        raise ValueError(f"--inertia must be one of {', '.join(INERTIA_SETS)}, got {args.inertia!r}")
    scenario = load_scenario(args.scenario)
    vehicle = load_vehicle(args.vehicle, inertia=args.inertia, overrides=scenario.vehicle_overrides())
    sensors = load_sensor_config(args.config, seed=args.seed)
    for name in ("mag", "baro", "gps", "ground_truth"):
        if sensors[name]["rate_hz"] > args.rate:
            raise ConfigError(sensors.source, f"{name}.rate_hz",
                              f"{sensors[name]['rate_hz']:g} Hz exceeds the physics rate {args.rate:g} Hz")
    if args.zenoh_endpoint is not None:
        from quav_wire.transport import check_zenoh_endpoint

        check_zenoh_endpoint(args.zenoh_endpoint)
        if args.transport != "zenoh":
            raise ValueError("--zenoh-endpoint needs --transport zenoh")
    if args.fault_endpoint is not None:
        from quav_wire.transport import check_zenoh_endpoint

        check_zenoh_endpoint(args.fault_endpoint)
    if args.autopilot_port is not None and args.transport != "udp":
        raise ValueError("--autopilot-port is for --transport udp (TCP takes one connection, Zenoh has no address)")
    if args.port is not None and args.transport == "zenoh":
        raise ValueError("--port is for udp/tcp; use --zenoh-endpoint with --transport zenoh")
    from quav_telemetry import log_path
    out = None if args.out.strip().lower() in ("", "none") else log_path(args.out, "plant.mcap")
    return RunConfig(scenario=scenario, vehicle=vehicle, sensors=sensors, inertia=vehicle.inertia_set,
                     instance=args.instance, transport=args.transport, port=args.port,
                     zenoh_endpoint=args.zenoh_endpoint, lockstep=args.lockstep, speed=args.speed,
                     rate_hz=args.rate, duration_s=args.duration, timeout_s=args.timeout, out=out,
                     log_rate_hz=args.log_rate, integrator=args.integrator, spin_us=max(0.0, args.spin_us),
                     max_catchup_s=args.max_catchup_ms * 1e-3, fault_endpoint=args.fault_endpoint,
                     autopilot_port=args.autopilot_port, command_line=["quav-plant", *argv])


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    catch_stop_signals()                 # a stop while starting up is a normal stop, once running
    end_with_parent()                    # started by a tool or test: do not outlive it
    parser = build_parser()
    args = parser.parse_args(argv)       # exits 2 with a usage message on bad arguments
    try:
        cfg = config_from_args(args, argv)
    except ValueError as exc:            # ConfigError is a ValueError: names the file and field
        print(f"quav-plant: error: {exc}", file=sys.stderr)
        return 2
    from .runner import Runner

    try:
        runner = Runner(cfg)
    except OSError as exc:
        if exc.filename is not None:        # the log, not the socket
            print(f"quav-plant: error: cannot write the log {cfg.out}: {exc.strerror or exc}", file=sys.stderr)
            return 2
        from .link import default_port

        port = default_port(cfg.transport, cfg.instance) if cfg.port is None else cfg.port
        print(f"quav-plant: error: cannot open the {cfg.transport} link on 127.0.0.1:{port}: {exc}",
              file=sys.stderr)
        return 2
    except Exception as exc:  # e.g. zenoh.ZError "Address already in use", an unwritable --out
        print(f"quav-plant: error: cannot start: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    return runner.run().code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
