"""The SITL orchestrator: start the plant and the autopilot as two processes, fly the paper mission over
MAVLink like a ground station, stop both cleanly, and summarise the flight.

Steps: start `quav-plant` and `quav-autopilot` (own ports), wait for the vehicle's heartbeat, upload the
mission, arm, start it, wait (in the vehicle's time) for the end, stop the autopilot then the plant by
PID (SIGTERM, then SIGKILL after a grace period), and collect the autopilot's mission summary. The
result has the offline summary's shape plus "transport", "sim_s" and "wall_s" of the flight itself.

The run's outcome (quav_config.outcomes) is the earliest of: what the plant judged on its own and
stopped at (lost by attitude, over-speed, non-finite, ground impact; its STATS line), the truth
position check from the logs (gcs_tools.truth_check: lost), then timeout (the vehicle or the
autopilot went silent, or the mission was not done in time), else completed. Its exit code is the
run's exit status ("outcome" in summary.json); 1 when the run could not fly at all (e.g. the vehicle
refused the mission), with "error" saying why.

Beside the autopilot's own (estimate-based) numbers, summary.json has a "truth" block: peak and RMS of
the plant's true position minus the autopilot's reference at the full rate, over the same mission window,
and a "faults" block: per fault, the truth after its onset and the wrench estimator's error against the
true disturbance (gcs_tools/truth_score.py).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from quav_config.outcomes import Outcome, RunOutcome, earliest
from quav_sitl_plant.scenario import load_scenario

#: the gain profile a SITL run flies unless told otherwise (quav_autopilot/data/profiles/default.toml)
DEFAULT_PROFILE = "default"
from quav_wire.lifetime import parent_env
from quav_wire.transport import free_port

from .connection import CommandFailed, LinkLost, VehicleConnection


@dataclass
class SitlOptions:
    scenario: str = "S1"
    transport: str = "udp"
    lockstep: bool = True
    speed: float = 0.0                  # 0 = as fast as possible (lockstep only)
    inertia: str = "as-simulated"
    out: str = "runs/latest"
    instance: int = 0
    free_ports: bool = False            # pick free loopback ports (tests) instead of the instance's defaults
    controller_set: dict = field(default_factory=dict)
    profile: str | None = None              # gain profile; None: DEFAULT_PROFILE (pin "paper" to reproduce it)
    spin_us: float = 300.0                  # lockstep: busy-poll before sleeping (see quav_sitl_plant.link)
    autopilot_args: list = field(default_factory=list)
    plant_args: list = field(default_factory=list)
    log_rate: float | None = 100.0           # Hz of the logs' full-state channels (the summary is full rate)
    mission_timeout_s: float | None = None   # vehicle seconds after the start (default: mission + 60 s)
    mission: str | None = None               # a mission file or packaged name instead of the paper mission
    quiet: bool = False
    ports: "Ports | None" = None             # explicit ports (tests that talk to the processes themselves)
    during_flight: "object | None" = None    # f(VehicleConnection, {"plant": pid, "autopilot": pid}) as it flies
    signing_key: str | None = None           # a key file: the autopilot signs (--signing-key) and so do we


@dataclass
class Ports:
    plant: int
    zenoh: int
    gcs_vehicle: int
    gcs_listen: int
    hil_autopilot: int = 0      # the autopilot's own HIL port (0: any free one)
    tcp: int = 0                # the plant's TCP port (PX4 simulator protocol); 0: 4560 + instance


def _ports(o: SitlOptions) -> Ports:
    n = o.instance
    if o.ports is not None:
        return o.ports
    if o.free_ports:
        return Ports(free_port("udp"), free_port("tcp"), free_port("udp"), free_port("udp"), tcp=free_port("tcp"))
    return Ports(14600 + n, 7447 + n, 18570 + n, 14540 + n, tcp=4560 + n)


def _bin(name: str) -> list[str]:
    exe = Path(sys.executable).with_name(name)
    return [str(exe)] if exe.exists() else [sys.executable, "-m",
                                             {"quav-plant": "quav_sitl_plant.cli",
                                              "quav-autopilot": "quav_autopilot.cli"}[name]]


class Process:
    """A child process we started and will stop (by PID) and wait for."""

    def __init__(self, name: str, argv: list[str], log_path: Path):
        self.name = name
        self.log_path = log_path
        self.log = open(log_path, "w")
        # the child ends with us even if we die without stopping it (quav_wire.lifetime)
        self.proc = subprocess.Popen(argv, stdout=self.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     env={**os.environ, **parent_env()})

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, grace_s: float = 10.0) -> int:
        if self.alive():
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(grace_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        return self.proc.returncode

    def output(self) -> str:
        return self.log_path.read_text() if self.log_path.exists() else ""

    def tagged(self, tag: str):
        for line in reversed(self.output().splitlines()):
            if line.startswith(tag + " "):
                try:
                    return json.loads(line[len(tag) + 1:])
                except json.JSONDecodeError:
                    return None
        return None


class SitlError(RuntimeError):
    pass


def fly(o: SitlOptions) -> tuple[int, dict]:
    """Fly one SITL run; returns (exit status, summary). Status 0 only when the outcome is completed."""
    sc = load_scenario(o.scenario)
    out = Path(o.out)
    out.mkdir(parents=True, exist_ok=True)
    ports = _ports(o)
    say = (lambda *a: None) if o.quiet else (lambda *a: print("quav-sitl:", *a, flush=True))
    plant_argv = _bin("quav-plant") + [
        "--scenario", o.scenario, "--inertia", o.inertia, "--transport", o.transport,
        "--speed", str(o.speed if o.lockstep else max(o.speed, 1.0)), "--out", str(out / "plant.mcap"),
        "--instance", str(o.instance), "--timeout", "30"]
    plant_argv += {"udp": ["--port", str(ports.plant)], "tcp": ["--port", str(ports.tcp)]}.get(
        o.transport, ["--zenoh-endpoint", f"tcp/127.0.0.1:{ports.zenoh}"])
    plant_argv += [] if o.lockstep else ["--no-lockstep"]
    spin = o.spin_us if o.lockstep else 0.0
    plant_argv += ["--spin-us", str(spin)]
    if o.log_rate:
        plant_argv += ["--log-rate", str(o.log_rate)]
    plant_argv += list(o.plant_args)
    ap_argv = _bin("quav-autopilot") + [
        "--instance", str(o.instance), "--transport", o.transport, "--inertia", o.inertia,
        "--profile", o.profile or DEFAULT_PROFILE,
        "--gcs-port", str(ports.gcs_vehicle), "--gcs-remote", f"127.0.0.1:{ports.gcs_listen}",
        "--out", str(out / "autopilot.mcap"), "--silence-timeout", "30", "--hil-port", str(ports.hil_autopilot)]
    if not o.free_ports:
        ap_argv += ["--gcs-remote", "127.0.0.1:14550"]
    ap_argv += {"udp": ["--plant-port", str(ports.plant)], "tcp": ["--plant-port", str(ports.tcp)]}.get(
        o.transport, ["--zenoh-endpoint", f"tcp/127.0.0.1:{ports.zenoh}"])
    ap_argv += [] if o.lockstep else ["--no-lockstep"]
    signing_key = None
    if o.signing_key:
        from quav_wire.keyfile import KeyFileError, read_key_file
        try:
            signing_key = read_key_file(o.signing_key)   # a bad file is said before anything starts
        except KeyFileError as exc:
            raise ValueError(str(exc)) from None
        ap_argv += ["--signing-key", str(o.signing_key)]
    ap_argv += ["--spin-us", str(spin)]
    if o.log_rate is not None:
        ap_argv += ["--log-rate", str(o.log_rate)]
    for key, value in {**sc.autopilot, **o.controller_set}.items():
        ap_argv += ["--set", f"{key}={json.dumps(value)}"]
    ap_argv += list(o.autopilot_args)

    from quav_autopilot.api import paper_mission
    from .mission_files import mission_items
    if o.mission is not None:
        items = mission_items(o.mission)
        timeout = o.mission_timeout_s or 600.0
    else:
        items = mission_items("ground" if sc.start == "ground" else "paper")
        timeout = o.mission_timeout_s or (paper_mission().duration + 60.0)

    summary: dict = {"scenario": sc.name, "inertia": o.inertia, "transport": o.transport,
                     "lockstep": o.lockstep, "speed": o.speed,
                     "profile": o.profile or DEFAULT_PROFILE}
    wall0 = time.monotonic()
    plant = Process("plant", plant_argv, out / "plant.log")
    ap = Process("autopilot", ap_argv, out / "autopilot.log")
    status = 1
    done = False
    t_end: float | None = None       # vehicle time at the mission's end
    silent: str | None = None        # why the vehicle or a process went quiet, if it did
    error: str | None = None
    try:
        # a watcher: no GCS HEARTBEAT of its own (the link-loss failsafe must not count on it)
        with VehicleConnection(("127.0.0.1", ports.gcs_listen), target_system=o.instance + 1,
                               heartbeat_period_s=None, signing_key=signing_key) as v:
            v.check = lambda: next((f"the {p.name} exited early with status {p.proc.returncode} "
                                    f"(see {p.log_path})" for p in (plant, ap) if not p.alive()), None)
            if not v.wait_heartbeat(30.0):
                raise SitlError("no heartbeat from the autopilot within 30 s (see autopilot.log)")
            t_ready = time.monotonic() - wall0
            say(f"vehicle up after {t_ready:.2f} s (plant pid {plant.pid}, autopilot pid {ap.pid})")
            v.upload_mission(items)
            say(f"mission uploaded: {len(items)} items")
            if not v.wait(lambda: "LOCAL_POSITION_NED" in v.latest, 10.0):
                raise SitlError("no position from the vehicle")
            _arm(v, say)
            wall_start, sim_start = time.monotonic(), v.vehicle_time
            v.start_mission(0)
            say(f"mission started at vehicle time {sim_start:.3f} s")
            finished = (lambda: v.mission_complete() and not v.armed) if sc.start == "ground" else v.mission_complete
            if o.during_flight is not None:
                o.during_flight(v, {"plant": plant.pid, "autopilot": ap.pid})
            armed_seen = [False]

            def ended() -> bool:
                """The mission finished, or the vehicle disarmed after it was armed (a failsafe's landing or
                termination, a GCS's disarm): it cannot finish the mission any more."""
                if finished():
                    return True
                armed_seen[0] = armed_seen[0] or v.armed
                return armed_seen[0] and not v.armed

            done = bool(v.wait(ended, timeout)) and (finished() or bool(v.wait(finished, 0.5)))
            t_end = v.vehicle_time
            sim_s, wall_s = v.vehicle_time - sim_start, time.monotonic() - wall_start
            summary.update(sim_s=round(sim_s, 3), wall_s=round(wall_s, 3),
                           real_time_factor=round(sim_s / wall_s, 2) if wall_s > 0 else None,
                           ready_s=round(t_ready, 3))
            if not done:
                silent = f"mission not done within {timeout:g} s of vehicle time"
    except (SitlError, LinkLost) as exc:
        silent = error = str(exc)
    except (CommandFailed, RuntimeError) as exc:
        error = str(exc)
    finally:
        ap_code = ap.stop()
        plant_code = plant.stop()
    ap_summary = ap.tagged("AUTOPILOT SUMMARY")
    summary["autopilot_exit"] = ap_code
    summary["plant_exit"] = plant_code
    summary["plant_stats"] = plant.tagged("PLANT STATS")
    summary["autopilot_stats"] = ap.tagged("AUTOPILOT STATS")
    if ap_summary:
        flight = {k: summary[k] for k in ("sim_s", "wall_s") if k in summary}
        summary.update(ap_summary)
        summary.update(flight)
    if error is not None:
        summary["error"] = error
    errors = _truth_errors(out, summary)
    outcome, summary["truth_check"] = _outcome(out, sc, summary, t_end if done else None, silent, error, errors)
    summary["truth"], summary["faults"] = _truth_scores(out, summary, errors)
    summary["completed"] = outcome is not None and outcome.kind is RunOutcome.COMPLETED
    if outcome is None:
        say(f"error: {error}")
        status = 1
    else:
        summary["outcome"] = outcome.as_dict()
        status = outcome.code
        if summary["completed"]:
            say(f"mission complete: {summary['sim_s']:.1f} s simulated in {summary['wall_s']:.1f} s wall")
        else:
            say(f"mission did NOT complete: {outcome.message}" + (f" ({error})" if error and error not in
                                                                 outcome.message else ""))
        if status == 0 and (ap_code not in (0, None) or plant_code not in (0, None)):
            status = 1
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return status, summary


def _offset(summary: dict) -> float:
    """The autopilot's clock minus the plant's (0 in lockstep; free-running, what its STATS line says)."""
    clock = (summary.get("autopilot_stats") or {}).get("clock_sync") or {}
    return clock.get("offset_s") or 0.0


def _truth_errors(out: Path, summary: dict):
    """truth_score.truth_errors of the run (aligned once, for the check and the scores), or None."""
    from .truth_score import truth_errors
    try:
        return truth_errors(out, _offset(summary))
    except (OSError, ValueError, KeyError):
        return None


def _truth_scores(out: Path, summary: dict, errors) -> tuple[dict, dict]:
    """summary.json's "truth" block (over the mission the estimate-based numbers cover, when the autopilot
    reported one) and its "faults" block (gcs_tools/truth_score.py)."""
    from .truth_score import fault_blocks, truth_block
    offset = _offset(summary)
    window = (None, None)
    if "mission_start_s" in summary and "duration_s" in summary:
        t0 = float(summary["mission_start_s"]) - offset
        window = (t0, t0 + float(summary["duration_s"]))
    truth = truth_block(out, offset, window, errors) if errors is not None else truth_block(out, offset, window)
    return truth, fault_blocks(out, offset, errors)


def _outcome(out: Path, sc, summary: dict, done_at: float | None, silent: str | None,
             error: str | None, errors=None) -> tuple[Outcome | None, dict]:
    """The run's outcome (see the module doc) and what the truth check judged."""
    from .truth_check import judge_truth

    stats = summary.get("plant_stats") or {}
    plant = Outcome.from_dict(stats["outcome"]) if stats.get("outcome") else None
    lost, check = judge_truth(out, sc.outcome, _offset(summary), errors)
    tripped = earliest(plant if plant is not None and plant.kind not in
                       (RunOutcome.COMPLETED, RunOutcome.STOPPED, RunOutcome.TIMEOUT) else None, lost)
    if tripped is not None:
        return tripped, check
    taken = (summary.get("autopilot_stats") or {}).get("failsafes_taken") or []
    if done_at is None and taken:
        first = taken[0]
        later = ", ".join(f"{f['name']} -> {f['action']}" for f in taken[1:])
        more = f" (then {later})" if later else ""
        return Outcome(RunOutcome.FAILSAFE, first["t"],
                       f"failsafe: {first['name']} -> {first['action']} at {first['t']:.3f} s{more}"), check
    if plant is not None and plant.kind is RunOutcome.TIMEOUT:
        return plant, check
    if silent is not None:
        return Outcome(RunOutcome.TIMEOUT, None, f"timeout: {silent}"), check
    if error is not None:
        return None, check
    if done_at is not None:
        return Outcome(RunOutcome.COMPLETED, done_at, "completed: the mission was flown"), check
    return Outcome(RunOutcome.TIMEOUT, None, "timeout: the mission was not done"), check


def _arm(v: VehicleConnection, say) -> None:
    """Arm, retrying while the vehicle is not ready yet (pre-arm checks), for up to 5 s vehicle time."""
    deadline = v.vehicle_time + 5.0
    while True:
        try:
            v.arm()
            return
        except CommandFailed as exc:
            if v.vehicle_time > deadline:
                raise
            say(f"arming refused ({exc}); retrying")
            v.wait(lambda: False, 0.5)
