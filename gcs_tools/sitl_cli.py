"""quav-sitl: fly the paper's mission, in one process (`offline`) or as two MAVLink processes (`run`)."""
from __future__ import annotations

import argparse
import json
import sys
import time

from quav_config import ConfigError


def _parse_set(values: list[str]) -> dict:
    out = {}
    for item in values or []:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ConfigError("--set", item, "expected NAME=VALUE")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def cmd_offline(args: argparse.Namespace) -> int:
    from .offline import build_run, fly, record_to

    from quav_autopilot.api import load_profile
    run = build_run(args.scenario, args.inertia, {**load_profile(args.profile), **_parse_set(args.set)}, args.delay)
    started = time.perf_counter()
    if args.out:
        with record_to(args.out, run) as hook:
            summary = fly(run, args.duration, on_step=hook, fdi=True)
    else:
        summary = fly(run, args.duration, fdi=True)
    summary["wall_s"] = round(time.perf_counter() - started, 3)
    if args.json:
        print(json.dumps(summary))
    else:
        from .summary_format import format_summary
        print(format_summary(summary))
        if args.out:
            print(f"log: {args.out}")
    return summary["outcome"]["exit_code"]


def cmd_paper_table(args: argparse.Namespace) -> int:
    from quav_autopilot.api import load_profile
    from .offline import build_run, fly
    from .paper_results import markdown_table

    names = ["S1", "S2", "S3", "S4", "S5"]
    paper = load_profile("paper")             # the paper's table: always the paper's gains
    as_sim = {n: fly(build_run(n, "as-simulated", paper, actuation_delay=args.delay)) for n in names}
    table = {n: fly(build_run(n, "table", paper, actuation_delay=args.delay)) for n in names}
    print(markdown_table(as_sim, table))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from .sitl import SitlOptions, fly as fly_sitl
    from .summary_format import format_summary

    o = SitlOptions(scenario=args.scenario, transport=args.transport, lockstep=not args.no_lockstep,
                    speed=args.speed if args.speed is not None else (0.0 if not args.no_lockstep else 1.0),
                    inertia=args.inertia, out=args.out, instance=args.instance, free_ports=args.free_ports,
                    controller_set=_parse_set(args.set), profile=args.profile, spin_us=args.spin_us,
                    log_rate=args.log_rate if args.log_rate is not None else 100.0,
                    mission=args.mission, quiet=args.json, signing_key=args.signing_key)
    status, summary = fly_sitl(o)
    if args.json:
        print(json.dumps(summary))
    elif "peak" in summary:
        print(format_summary(summary))
        print(f"logs: {o.out}/autopilot.mcap, {o.out}/plant.mcap; summary: {o.out}/summary.json")
    else:
        print(f"quav-sitl: the flight produced no summary ({summary.get('error', 'see the logs in ' + o.out)})")
        if "outcome" in summary:
            o_ = summary["outcome"]
            print(f"outcome: {o_['name']} (exit {o_['exit_code']}): {o_['message']}")
    return status


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quav-sitl", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    off = sub.add_parser("offline", help="fly a scenario in one process (controller and plant wired directly)")
    off.add_argument("--scenario", default="S1", help="S1..S8 or a scenario file (default S1)")
    off.add_argument("--inertia", default="as-simulated", choices=("table", "as-simulated"))
    off.add_argument("--out", help="write the full-rate MCAP log here")
    off.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    off.add_argument("--duration", type=float, help="seconds of mission to fly (default: all of it)")
    off.add_argument("--delay", type=int, default=0, help="extra steps of actuation delay (the paper had 1)")
    off.add_argument("--profile", default="default",
                     help="gain profile: default (general use), paper (reproduces the paper), robust, or a file")
    off.add_argument("--set", action="append", metavar="NAME=VALUE",
                     help="controller setting, e.g. --set estimator.feedback=true --set inner.epsilon=[1,1,1]")
    off.set_defaults(func=cmd_offline)
    run = sub.add_parser("run", help="fly the paper mission with the plant and the autopilot as two MAVLink processes")
    run.add_argument("--scenario", default="S1", help="S1..S8, ground, or a scenario file (default S1)")
    run.add_argument("--transport", default="udp", choices=("udp", "zenoh", "tcp"),
                     help="HIL link: udp (default), zenoh, or tcp (PX4's simulator protocol)")
    run.add_argument("--speed", type=float, help="pacing: 0 = as fast as possible (lockstep default), 1 = real time")
    run.add_argument("--no-lockstep", action="store_true", help="both processes on their own clocks (speed 1)")
    run.add_argument("--inertia", default="as-simulated", choices=("table", "as-simulated"))
    run.add_argument("--out", default="runs/latest", help="directory for the logs and summary.json")
    run.add_argument("--instance", type=int, default=0, help="vehicle instance (ports and sysid offset)")
    run.add_argument("--free-ports", action="store_true", help="use free loopback ports (for tests)")
    run.add_argument("--log-rate", type=float, help="Hz of the state/control log channels (default 100; the summary is always full rate)")
    run.add_argument("--mission", metavar="FILE", help="fly this mission file (WPL, .json, .toml) instead of the paper's")
    run.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    run.add_argument("--set", action="append", metavar="NAME=VALUE", help="controller setting")
    run.add_argument("--spin-us", type=float, default=300.0,
                     help="UDP lockstep: both processes busy-poll this long before sleeping (default 300; 0 off)")
    run.add_argument("--profile", help="gain profile: default (general use; the default), paper, robust, or a file")
    run.add_argument("--signing-key", metavar="FILE",
                     help="MAVLink 2 signing on the GCS link: the autopilot gets --signing-key FILE and the "
                          "run's own ground station signs with it (64 hex digits, or a passphrase)"),
    run.set_defaults(func=cmd_run)
    tab = sub.add_parser("paper-table", help="fly S1..S5 with both inertia sets; print the Markdown table")
    tab.add_argument("--delay", type=int, default=0, help="extra steps of actuation delay")
    tab.set_defaults(func=cmd_paper_table)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, ValueError) as exc:
        print(f"quav-sitl: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
