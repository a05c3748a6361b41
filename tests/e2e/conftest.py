"""End-to-end helpers: the plant and the autopilot as real processes on free loopback ports.

`sitl` (fixture) starts them with `gcs_tools.sitl`'s `Process` / `_bin` and stops every process it
started by PID (SIGTERM, then SIGKILL after a grace period), waiting for each, autopilot first. The
autopilot's telemetry goes to the UDP ports the test chooses (one per ground tool: a VehicleConnection,
MAVProxy, MAVSDK, ...); its own GCS port is free too, so tests never collide with each other or with a
SITL someone runs on the default ports.

    def test_x(sitl):
        mine = free_port("udp")
        vehicle = sitl(scenario="S1", speed=1.0, gcs_ports=[free_port("udp"), mine])
        with vehicle.connection(mine) as v:      # a VehicleConnection that fails fast if a process died
            ...

`ManagedProcess` (and the `processes` fixture) does the same stop-by-PID for any other tool a test
starts (e.g. MAVProxy), with stdin and a line reader on its output.
"""
from __future__ import annotations

import fcntl
import json
import os
import queue
import re
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from gcs_tools.connection import VehicleConnection
from gcs_tools.sitl import Process, _bin
from quav_wire.transport import free_port


def pytest_configure(config):
    config.addinivalue_line("markers", "e2e: end-to-end test with real processes (and third-party tools)")


@dataclass
class SitlVehicle:
    """A plant + autopilot pair started by the `sitl` fixture."""

    plant: Process
    autopilot: Process
    plant_port: int
    gcs_vehicle_port: int             # the autopilot's own GCS port (ground tools' replies go here)
    gcs_ports: list[int]              # where its telemetry goes
    out: Path
    sysid: int = 1
    _stopped: bool = field(default=False, repr=False)

    @property
    def processes(self) -> list[Process]:
        return [self.autopilot, self.plant]

    def dead(self) -> str | None:
        """Why the vehicle is gone (a process exited), else None."""
        for p in self.processes:
            if not p.alive():
                tail = "\n".join(p.output().splitlines()[-15:])
                return f"the {p.name} exited with status {p.proc.returncode}:\n{tail}"
        return None

    def connection(self, port: int, silence_cap_s: float = 15.0) -> VehicleConnection:
        """A VehicleConnection on one of `gcs_ports` that gives up as soon as a process dies."""
        if port not in self.gcs_ports:
            raise ValueError(f"port {port} is not one the autopilot sends to ({self.gcs_ports})")
        v = VehicleConnection(("127.0.0.1", port), target_system=self.sysid, silence_cap_s=silence_cap_s)
        v.check = self.dead
        return v

    def stop(self) -> dict[str, int]:
        """Stop the autopilot, then the plant (by PID), waiting for both; returns the exit codes."""
        codes: dict[str, int] = {}
        if not self._stopped:
            self._stopped = True
            for p in self.processes:
                codes[p.name] = p.stop(grace_s=10.0)
        return codes

    def autopilot_stats(self) -> dict | None:
        return self.autopilot.tagged("AUTOPILOT STATS")


@pytest.fixture
def sitl(tmp_path):
    """Factory: sitl(scenario="S1", speed=0.0, gcs_ports=[...], lockstep=True, plant_args=(),
    autopilot_args=()) -> SitlVehicle. speed 1 = wall-clock real time (for wall-clock ground tools such
    as MAVProxy and QGC), 0 = as fast as lockstep goes. Everything started is stopped at teardown."""
    started: list[SitlVehicle] = []

    def start(scenario: str = "S1", speed: float = 0.0, gcs_ports=None, lockstep: bool = True,
              plant_args=(), autopilot_args=(), log_rate: float = 50.0, name: str = "") -> SitlVehicle:
        from quav_sitl_plant.scenario import load_scenario

        out = tmp_path / (name or f"sitl{len(started)}")
        out.mkdir(parents=True, exist_ok=True)
        ports = list(gcs_ports) if gcs_ports else [free_port("udp")]
        plant_port, gcs_vehicle = free_port("udp"), free_port("udp")
        plant_argv = _bin("quav-plant") + [
            "--scenario", scenario, "--speed", str(speed), "--port", str(plant_port),
            "--out", "none", "--timeout", "30"] + ([] if lockstep else ["--no-lockstep"]) + list(plant_args)
        ap_argv = _bin("quav-autopilot") + [
            "--plant-port", str(plant_port), "--gcs-port", str(gcs_vehicle), "--silence-timeout", "30",
            "--log-rate", str(log_rate)] + ([] if lockstep else ["--no-lockstep"])
        for p in ports:
            ap_argv += ["--gcs-remote", f"127.0.0.1:{p}"]
        for key, value in load_scenario(scenario).autopilot.items():
            ap_argv += ["--set", f"{key}={json.dumps(value)}"]
        ap_argv += list(autopilot_args)
        plant = Process("plant", plant_argv, out / "plant.log")
        try:
            ap = Process("autopilot", ap_argv, out / "autopilot.log")
        except BaseException:
            plant.stop()
            raise
        vehicle = SitlVehicle(plant, ap, plant_port, gcs_vehicle, ports, out)
        started.append(vehicle)
        return vehicle

    yield start
    for vehicle in reversed(started):
        vehicle.stop()


class ManagedProcess:
    """A third-party process driven through stdin, its merged stdout/stderr read line by line in a
    thread (kept in `lines` with wall seconds since start, also written to `log_path`). Stopped by PID:
    stdin closed (EOF), then SIGTERM, then SIGKILL, each after a grace period, and waited for."""

    def __init__(self, name: str, argv: list[str], log_path: Path, cwd: Path | None = None,
                 env: dict | None = None):
        self.name = name
        self.log_path = log_path
        self.lines: list[tuple[float, str]] = []
        self._new: queue.Queue = queue.Queue()
        self._log = open(log_path, "w")
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1, cwd=cwd,
                                     env={**os.environ, **(env or {})})
        self._reader = threading.Thread(target=self._read, name=f"{name}-reader", daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def _read(self) -> None:
        for line in self.proc.stdout:
            entry = (time.monotonic() - self.t0, line.rstrip("\n"))
            self.lines.append(entry)
            self._log.write(f"{entry[0]:8.3f} {entry[1]}\n")
            self._log.flush()
            self._new.put(None)

    def send(self, line: str) -> None:
        t = time.monotonic() - self.t0
        self.lines.append((t, f">>> {line}"))
        self._log.write(f"{t:8.3f} >>> {line}\n")
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def find(self, pattern: str, since: int = 0) -> re.Match | None:
        """The first output line (from index `since` of `lines`) matching `pattern`, or None."""
        rx = re.compile(pattern)
        for _, line in self.lines[since:]:
            if not line.startswith(">>> "):
                mt = rx.search(line)
                if mt:
                    return mt
        return None

    def expect(self, pattern: str, wall_timeout: float, since: int = 0, idle=None) -> re.Match:
        """The first output line (from index `since`) matching `pattern`; fails the test with the
        process's recent output if none comes within wall_timeout (a guard, not a deadline under test:
        the tool is a wall-clock program). `idle()` is called while waiting (e.g. to pump a socket);
        without it the wait blocks on new output for up to 0.1 s at a time."""
        end = time.monotonic() + wall_timeout
        while True:
            mt = self.find(pattern, since)
            if mt:
                return mt
            if time.monotonic() > end or not self._reader.is_alive():
                tail = "\n".join(f"{t:8.3f} {ln}" for t, ln in self.lines[-30:])
                state = "running" if self.alive() else f"exited {self.proc.returncode}"
                pytest.fail(f"{self.name} ({state}): no output matching {pattern!r} within "
                            f"{wall_timeout:g} s; last lines:\n{tail}")
            if idle is not None:
                idle()
            else:
                try:
                    self._new.get(timeout=0.1)
                except queue.Empty:
                    pass

    def stop(self, grace_s: float = 5.0) -> int:
        if self.alive():
            try:
                self.proc.stdin.close()          # EOF: MAVProxy's input loop stops cleanly
            except OSError:
                pass
            try:
                self.proc.wait(grace_s)
            except subprocess.TimeoutExpired:
                self.proc.send_signal(signal.SIGTERM)
                try:
                    self.proc.wait(grace_s)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait()
        self._reader.join(2.0)
        for f in (self.proc.stdin, self.proc.stdout):
            try:
                f.close()
            except (OSError, ValueError):
                pass
        self._log.close()
        return self.proc.returncode


@pytest.fixture
def processes():
    """Factory for ManagedProcess; every process is stopped (by PID) and waited for at teardown."""
    started: list[ManagedProcess] = []

    def start(name: str, argv: list[str], log_path: Path, **kw) -> ManagedProcess:
        p = ManagedProcess(name, argv, log_path, **kw)
        started.append(p)
        return p

    yield start
    for p in reversed(started):
        p.stop()


@pytest.fixture(scope="session")
def shared_flight(tmp_path_factory):
    """f(name, run) -> (run's JSON-able result, its directory): `run(out_dir)` called once per test session
    whichever pytest-xdist worker asks first (the others wait on a file lock and read its result), so two
    tests can share one flight, e.g. the fuzzed flight and its clean twin's own test."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base

    def get(name: str, run):
        out = root / f"shared-{name}"
        result = out / "shared.json"
        with open(root / f"shared-{name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                if not result.exists():
                    out.mkdir(parents=True, exist_ok=True)
                    result.write_text(json.dumps(run(out)))
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
        return json.loads(result.read_text()), out
    return get
