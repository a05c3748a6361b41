"""The plant process's loop: physics steps, the HIL link, pacing, logging, stopping.

Lockstep (default, PX4 semantics): the plant sends sample k (one datagram, see hil.py) and
integrates step k → k+1 only once the actuator reply to sample k has arrived; that command acts
over [t_k, t_k+1] (zero-order hold). Until the first reply the plant re-sends sample 0 every
``resend_s`` (50 ms) of wall time (over UDP only once the autopilot's first datagram — its
HEARTBEAT kick — has told the plant where it is). No free-wheeling phase: simulated time does not
advance before the autopilot answers.

Pacing is separate from lockstep: ``speed`` 1 = wall-clock real time, N = N× faster, 0 = as fast
as possible. Before sending sample k the loop sleeps (then spins the last ~0.25 ms) until
wall >= wall0 + t_k / speed, wall0 being the arrival of the first reply; so simulated time never
runs ahead of wall·speed. Best effort: lateness is measured (``pacing`` in the STATS line).

Free-running (``lockstep=False``): the plant steps on the wall clock at the physics rate (scaled by
``speed``), polls the link without blocking and applies the latest actuator command received, as
two real machines would. The wall period of every step is measured against the nominal one
(mean, p99, max): a /plant/timing channel in the log (1 s windows), a ``plant.timing`` metadata
record and the STATS line. A step that comes late by up to ``max_catchup_s`` (5 ms) is caught up (the
next steps go at once); after a longer stall of the host the plant re-bases its clock instead, so
simulated time slips as Gazebo's does when it cannot keep real time (counted ``resyncs``). Bursting
through a long stall would step the vehicle tens of times on one stale command while the autopilot,
flooded with samples, falls behind.

Liveness: if no valid message (HEARTBEAT or HIL_ACTUATOR_CONTROLS) arrives for ``timeout_s`` wall
seconds, the run stops with RunOutcome.TIMEOUT (exit 3) and a message saying what it waited for.
SIGTERM/SIGINT: the current step is finished, the log closed, exit 0 (STOPPED). ``duration_s``: the
run ends once simulated time reaches it (COMPLETED; the sample at that time is sent and logged, no more
steps).

Outcomes (quav_config.outcomes): every step's state is judged by an OutcomeMonitor on what the plant
can judge alone: |roll| or |pitch| past the limit (lost), a rotor pinned at omega_max (over-speed), a
NaN/inf state (non-finite), a hard touchdown (ground impact; the HIL link does not say when the
autopilot lands, so every touchdown counts: the autopilot's landings end at rest, far below 1 m/s).
The first trip ends the run with that outcome's exit code, a /plant/events "outcome" record and
``outcome`` in the STATS line and ``plant.stats``. The position error needs the autopilot's reference
and is judged by the orchestrator from the logs (gcs_tools/sitl.py).

Untrusted input: an exception out of the HIL link's ``feed`` for one datagram is caught, counted
(``feed_errors``, ``last_feed_error`` in the STATS line and ``plant.stats``), the first few logged as
/plant/events "feed_error", and the loop goes on as if the datagram had not come (the previous command
is kept).

Hot path per lockstep step: parse the reply, step the plant, build and send the next datagram
(one sendto), and only then log and set the next step's fault terms (while the autopilot computes:
HilLink.prepare). Measured per step and reported as ``step_us`` (work between the reply's arrival and
the sample's send, pacing excluded), ``log_us`` and ``cycle_us`` (reply to reply: the whole lockstep
exchange, both processes; its median is what a burst of the host's other load moves least).

The log (plant.mcap, simulated time): TruthRecorder's /plant/truth_position at every step (packed
float64 rows: an append per step), /plant/truth and /plant/wrench at ``log_rate_hz``, /plant/battery at each
BATTERY_STATUS sent (plus the step after any release/touchdown/lift-off: touchdown and lift-off are
stamped with the first state that shows them, release with the step it took effect at), /plant/events (release, touchdown, lift-off from TruthRecorder; link_up, armed,
disarmed, auto, bad_controls, timeout, stop and fault_command (a MAV_CMD_INJECT_FAILURE from the
autopilot, as answered, at the plant time it arrived) from here), /plant/faults and, only while a sensor
fault acts, /plant/sensor_faults (truth_log.py), metadata ``plant`` (scenario, vehicle,
seed, transport, lockstep, speed, command line, ...), ``sensors`` (the effective sensor config)
and at the end ``plant.stats``. In lockstep the log holds nothing wall-clock dependent
(``record_wall_time`` off) so identical runs give identical logs; wall-clock figures go to the
STATS line.
"""
from __future__ import annotations

import json
import math
import signal
import sys
import time
from array import array
from dataclasses import dataclass, field
from typing import Any, TextIO

from quav_config.outcomes import Outcome, OutcomeMonitor, RunOutcome
from quav_wire.lifetime import early_stop

from .dynamics import Plant
from .hil import HilLink
from .link import open_link
from .scenario import Scenario
from .sensors import SensorConfig, SensorSuite
from .vehicle import VehicleParams

__all__ = ["RunConfig", "RunOutcome", "Runner", "StepStats", "run", "PAPER_START", "make_plant"]

PAPER_START = (0.0, 0.0, -2.0)
_SPIN_S = 0.00025           # spin this long at the end of a pacing wait (sleep wakes late)
_DRAIN_MAX = 64             # free-run: datagrams taken per step at most (a flood cannot stall it)


@dataclass
class RunConfig:
    scenario: Scenario
    vehicle: VehicleParams
    sensors: SensorConfig
    inertia: str = "as-simulated"
    instance: int = 0
    transport: str = "udp"
    port: int | None = None
    zenoh_endpoint: str | None = None
    lockstep: bool = True
    speed: float = 1.0
    rate_hz: float = 1000.0
    duration_s: float | None = None
    timeout_s: float = 10.0
    out: str | None = "plant.mcap"
    log_rate_hz: float = 1000.0
    integrator: str = "rk4"
    spin_us: float = 0.0
    resend_s: float = 0.05
    max_catchup_s: float = 0.005        # free-run: lateness caught up; beyond it the clock re-bases
    fault_endpoint: str | None = None   # Zenoh endpoint of the live fault service (None: off)
    autopilot_port: int | None = None   # udp: the autopilot's source port, paired from the start
    command_line: list[str] = field(default_factory=list)

    @property
    def sysid(self) -> int:
        return self.instance + 1

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    def describe(self) -> dict[str, Any]:
        sc = self.scenario
        return {"scenario": sc.name, "scenario_source": sc.source, "description": sc.description,
                "start": sc.start, "mass_override": sc.mass,
                "wrench": {"force_world": sc.wrench.force_world, "torque_body": sc.wrench.torque_body,
                           "torque_euler": sc.wrench.torque_euler, "t_start": sc.wrench.t_start,
                           "from_release": sc.wrench.from_release},
                "vehicle": self.vehicle.as_dict(), "inertia": self.inertia,
                "seed": self.sensors["seed"], "instance": self.instance, "sysid": self.sysid,
                "transport": self.transport, "port": self.port, "zenoh_endpoint": self.zenoh_endpoint,
                "lockstep": self.lockstep, "speed": self.speed, "rate_hz": self.rate_hz,
                "dt_s": self.dt, "integrator": self.integrator, "duration_s": self.duration_s,
                "timeout_s": self.timeout_s, "max_catchup_s": self.max_catchup_s, "log_rate_hz": self.log_rate_hz,
                "faults": [f.as_dict() for f in sc.faults], "fault_endpoint": self.fault_endpoint,
                "autopilot_port": self.autopilot_port,
                "command_line": " ".join(self.command_line)}


def make_plant(cfg: RunConfig) -> Plant:
    """The Plant of a scenario: "paper" → held at PAPER_START; "ground" → on the ground at 0."""
    sc = cfg.scenario
    if sc.start == "paper":
        return Plant(cfg.vehicle, cfg.dt, cfg.integrator, position=PAPER_START, held=True,
                     wrench=sc.wrench)
    return Plant(cfg.vehicle, cfg.dt, cfg.integrator, position=(0.0, 0.0, 0.0), wrench=sc.wrench)


class StepStats:
    """Bounded-memory distribution of per-step durations [us]: 0.1 us bins below 1 ms, 10 us bins
    up to 100 ms, exact values above (rare stalls). add() is the hot-path call."""

    __slots__ = ("bins", "over", "n", "total", "max")

    _FINE = 10000          # 0..1000 us in 0.1 us
    _COARSE = 9900         # 1000..100000 us in 10 us

    def __init__(self) -> None:
        self.bins = [0] * (self._FINE + self._COARSE)
        self.over: list[float] = []
        self.n = 0
        self.total = 0.0
        self.max = 0.0

    def add(self, us: float) -> None:
        self.n += 1
        self.total += us
        if us > self.max:
            self.max = us
        if us < 1000.0:
            self.bins[int(us * 10.0) if us > 0.0 else 0] += 1
        elif us < 100000.0:
            self.bins[10000 + int((us - 1000.0) * 0.1)] += 1
        else:
            self.over.append(us)

    def quantile(self, q: float) -> float:
        """Upper edge of the bin holding the q-quantile [us]."""
        if not self.n:
            return 0.0
        rank = min(self.n, max(1, math.ceil(q * self.n)))
        acc = 0
        for i, c in enumerate(self.bins):
            acc += c
            if acc >= rank:
                return min(self.max, (i + 1) * 0.1 if i < 10000 else 1000.0 + (i - 9999) * 10.0)
        over = sorted(self.over)
        return over[min(len(over) - 1, rank - acc - 1)]

    def summary(self) -> dict[str, float]:
        if not self.n:
            return {"n": 0}
        return {"n": self.n, "mean": round(self.total / self.n, 2), "p50": round(self.quantile(0.5), 2),
                "p99": round(self.quantile(0.99), 2), "max": round(self.max, 2)}


class Runner:
    """One run of the plant process (see the module doc). ``run()`` returns the RunOutcome."""

    def __init__(self, cfg: RunConfig, stdout: TextIO | None = None, stderr: TextIO | None = None):
        self.cfg = cfg
        self.out = stdout or sys.stdout
        self.err = stderr or sys.stderr
        self.plant = make_plant(cfg)
        self.sensors = SensorSuite(cfg.sensors)
        self.link = open_link(cfg.transport, sysid=cfg.sysid, instance=cfg.instance, port=cfg.port,
                              spin_s=cfg.spin_us * 1e-6,
                              zenoh_endpoint=cfg.zenoh_endpoint)
        try:
            peer = None if cfg.autopilot_port is None else ("127.0.0.1", cfg.autopilot_port)
            self.hil = HilLink(self.plant, self.sensors, sysid=cfg.sysid, stream=self.link.stream, peer=peer)
            self.log = None
            self.rec = None
            if cfg.out:
                from quav_telemetry import LogWriter

                from .truth_log import TruthRecorder

                self.log = LogWriter(cfg.out, record_wall_time=not cfg.lockstep)
                self.log.metadata("plant", cfg.describe())
                self.log.metadata("sensors", cfg.sensors.as_dict())
                self.rec = TruthRecorder(self.log)
            self._truth_add = None if self.rec is None else self.rec.positions.add
            if self.rec is not None:        # faulted sensor samples go to the log (/plant/sensor_faults)
                self.sensors.fault_samples = []
            self.fault_server = None
            self._setup_faults()
        except BaseException:
            self.link.close()
            raise
        self.stop_signal: int | None = None
        self.hot_us = StepStats()
        self.log_us = StepStats()
        self.send_us = StepStats()
        self.late_us = StepStats()
        self.cycle_us = StepStats()     # lockstep: reply to reply, the whole exchange (both processes)
        self.period_us = StepStats()
        self.resent = 0
        self.resyncs = 0
        self.wall0: float | None = None
        self.wall_start = time.perf_counter()
        self.wall_end: float | None = None
        self.wait_first_s: float | None = None
        self.status: RunOutcome | None = None
        self.monitor = OutcomeMonitor(cfg.scenario.outcome, cfg.vehicle.omega_max)
        self._judge = self.monitor.step
        self.timeout_text = ""
        self._next_log_us = 0
        self._log_period_us = max(1, int(round(1e6 / cfg.log_rate_hz)))
        self._held = self.plant.held
        self._ground = self.plant.on_ground
        self._armed = False
        self._auto = False
        self._bad_seen = 0
        self._timing_window = array("f")
        self._timing_late = 0.0
        self._timing_next_us = 1_000_000
        self._timing_ch = None
        self.feed_errors = 0
        self.last_feed_error: str | None = None
        self._peer = None
        if self.hil.peer is not None:       # paired from the command line: samples go there at once
            self._peer = self.link.peer = self.hil.peer

    # ------------------------------------------------------------------ helpers

    def _setup_faults(self) -> None:
        """The scenario's fault timeline and, when asked for, the live fault service (faults/). With
        neither, nothing is attached and the step is the fault-free one."""
        cfg = self.cfg
        self.hil.fault_seed = int(cfg.sensors["seed"])     # for a model the first MAVLink command attaches
        if not cfg.scenario.faults and cfg.fault_endpoint is None:
            return
        from .faults import FaultSchedule
        from .faults.apply import PlantFaults
        schedule = FaultSchedule(cfg.scenario.faults, seed=int(cfg.sensors["seed"]), dt=cfg.dt)
        self.hil.attach_faults(PlantFaults(schedule, cfg.vehicle))
        if cfg.fault_endpoint is not None:
            from .faults.service import FaultService, ZenohFaultServer
            self.fault_server = ZenohFaultServer(FaultService(schedule), cfg.fault_endpoint, cfg.sysid)

    def _faults_step(self) -> None:
        """Once per step, off the critical path: answer live requests, log what took effect."""
        hil = self.hil
        if self.fault_server is not None:
            self.fault_server.poll(self.plant.t)
        samples = hil.sensors.fault_samples
        if samples:                         # a sensor fault acts: its unit's samples, clean and as sent
            self.rec.sensor_faults(samples)
            samples.clear()
        if hil.command_events:              # MAV_CMD_INJECT_FAILURE over the HIL link, as answered
            events, hil.command_events = hil.command_events, []
            for e in events:
                self._event("fault_command", e.pop("t"), **e)
        if hil.fault_events:
            events, hil.fault_events = hil.fault_events, []
            for e in events:
                if self.log is not None:
                    self.log.event("/plant/faults", e["t"], e)
            if self.fault_server is not None:
                self.fault_server.publish(events)

    def _send_sample(self, send, t_us: int, data: bytes) -> int | None:
        """Send this step's sample through the sensor link's faults: the time of the newest sample sent
        (the one a lockstep reply must answer), or None when the faults let none out this step."""
        ch = self.hil.sensor_link
        if ch is None:
            send(data)
            return t_us
        newest = None
        for t, d in ch.push((t_us, data)):
            send(d)
            newest = t if newest is None or t > newest else newest
        return newest

    _LOGGED_FEED_ERRORS = 10

    def _feed(self, raw: bytes, source, awaiting_us: int | None) -> bool:
        """hil.feed, never raising: a datagram whose handling raised is counted, logged and dropped."""
        hil = self.hil
        try:
            got = hil.feed(raw, source, awaiting_us)
        except Exception as exc:
            self.feed_errors += 1
            self.last_feed_error = repr(exc)
            if self.feed_errors <= self._LOGGED_FEED_ERRORS:
                self._event("feed_error", error=repr(exc), count=self.feed_errors)
            got = False
        if hil.peer != self._peer:          # UDP: replies go where the autopilot's valid messages came from
            self._peer = self.link.peer = hil.peer
        return got

    def _say(self, text: str) -> None:
        print(f"quav-plant: {text}", file=self.err, flush=True)

    def _on_signal(self, signum, frame) -> None:
        self.stop_signal = signum

    def _event(self, kind: str, t: float | None = None, **detail) -> None:
        if self.rec is not None:
            self.rec.event(self.plant.t if t is None else t, kind, **detail)

    def _after_send(self) -> None:
        """Logging and change detection for the sample just sent (off the critical path)."""
        plant = self.plant
        hil = self.hil
        if hil.faults is not None:
            self._faults_step()
        if hil.armed != self._armed or hil.auto_enabled != self._auto or \
                hil.counters.bad_controls != self._bad_seen:
            # command-derived events: the message answered the previous sample (t_k)
            t_cmd = max(0, plant.step_count - 1) * hil.dt_us * 1e-6
            if hil.armed != self._armed:
                self._armed = hil.armed
                self._event("armed" if hil.armed else "disarmed", t_cmd, mode=hil.mode)
            if hil.auto_enabled != self._auto:
                self._auto = hil.auto_enabled
                self._event("auto", t_cmd, enabled=hil.auto_enabled, mode=hil.mode)
            bad = hil.counters.bad_controls
            if bad != self._bad_seen:
                if self._bad_seen == 0:
                    self._event("bad_controls", t_cmd, text="actuator message with NaN/inf/out-of-range "
                                "controls: previous command kept (further ones only counted)")
                self._bad_seen = bad
        t_us = plant.step_count * hil.dt_us
        if hil.battery_reported and self.rec is not None:
            self.rec.battery(t_us * 1e-6, hil.pack)
        x = plant.state
        t = t_us * 1e-6
        self._judge(t, x[0:3], x[6:10], x[5], plant.rotor_speeds, plant.on_ground)
        if self._truth_add is not None:             # every step: the truth the orchestrator scores
            self._truth_add(t, x[0], x[1], x[2])
        changed = plant.held != self._held or plant.on_ground != self._ground
        if self.rec is not None and (t_us >= self._next_log_us or changed):
            self.rec.record(plant, hil.omega_cmd)
            if t_us >= self._next_log_us:
                self._next_log_us += self._log_period_us
                if self._next_log_us <= t_us:
                    self._next_log_us = t_us + self._log_period_us
        if changed:
            self._held = plant.held
            self._ground = plant.on_ground

    def _timing_window_flush(self, t_us: int) -> None:
        w = self._timing_window
        if self._timing_ch is not None and len(w):
            s = sorted(w)
            n = len(s)
            self._timing_ch.write(t_us * 1e-6, (t_us * 1e-6, n, sum(s) / n, s[min(n - 1, int(0.99 * n))],
                                                s[-1], self._timing_late))
        self._timing_window = array("f")
        self._timing_late = 0.0

    # ------------------------------------------------------------------ run

    def run(self) -> RunOutcome:
        cfg = self.cfg
        old = {}
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                old[sig] = signal.signal(sig, self._on_signal)
            except ValueError:  # not the main thread (tests): no signal handling
                pass
        if self.stop_signal is None:
            self.stop_signal = early_stop()   # a stop that came while the process was starting up
        sc = cfg.scenario
        where = (f"held at {PAPER_START} until armed + auto" if sc.start == "paper"
                 else "on the ground at (0, 0, 0)")
        self._say(f"scenario {sc.name} ({where}), {'lockstep' if cfg.lockstep else 'free-running'}, "
                  f"speed {cfg.speed:g}, {cfg.rate_hz:g} Hz, sysid {cfg.sysid}, {self.link.describe}; "
                  f"waiting for the autopilot (timeout {cfg.timeout_s:g} s)")
        try:
            if cfg.lockstep:
                self.status = self._run_lockstep()
            else:
                self.status = self._run_free()
        finally:
            self.wall_end = time.perf_counter()
            for sig, handler in old.items():
                signal.signal(sig, handler)
            self._finish()
        return self.status

    def _stop_status(self) -> RunOutcome:
        self._say(f"signal {self.stop_signal}: stopping after step {self.plant.step_count}")
        self._event("stop", signal=int(self.stop_signal))
        self.monitor.trip(RunOutcome.STOPPED, self.plant.t, f"stopped by signal {int(self.stop_signal)}")
        return RunOutcome.STOPPED

    def _timeout_status(self, waiting_for: str) -> RunOutcome:
        self.timeout_text = (f"no message from the autopilot for {self.cfg.timeout_s:g} s "
                             f"(wall clock) while waiting for {waiting_for}; stopping")
        self._say(self.timeout_text)
        self._event("timeout", text=self.timeout_text, timeout_s=self.cfg.timeout_s)
        self.monitor.trip(RunOutcome.TIMEOUT, self.plant.t, "timeout: " + self.timeout_text)
        return RunOutcome.TIMEOUT

    def _tripped(self) -> RunOutcome:
        """The monitor found an outcome in this step's state: say so and end the run with it."""
        o = self.monitor.outcome
        self._say(f"{o.message}; stopping")
        self._event("outcome", **o.as_dict())
        return o.kind

    def _completed(self) -> RunOutcome:
        self.monitor.trip(RunOutcome.COMPLETED, self.plant.t, f"completed: duration {self.cfg.duration_s:g} s reached")
        return RunOutcome.COMPLETED

    def _wait_first_reply(self, data: bytes) -> RunOutcome | None:
        """Send sample 0 until the first reply arrives (re-sent every resend_s)."""
        cfg, hil, link = self.cfg, self.hil, self.link
        pc = time.perf_counter
        t_start = pc()
        last_heard = t_start
        heard = hil.valid_messages
        sent = link.send(data)
        last_send = pc()
        while True:
            if self.stop_signal is not None:
                return self._stop_status()
            now = pc()
            if now - last_heard > cfg.timeout_s:
                return self._timeout_status("its first reply (HIL_ACTUATOR_CONTROLS to sample 0)"
                                            if heard else "its first message (HEARTBEAT kick)")
            raw = link.recv(min(0.01, cfg.resend_s))
            if raw is not None:
                peer_before = hil.peer
                got = self._feed(raw, link.last_source, 0)
                if hil.valid_messages != heard:
                    heard = hil.valid_messages
                    last_heard = pc()
                if got:
                    self.wait_first_s = pc() - t_start
                    self._say(f"autopilot answered (peer {hil.peer}, lockstep flag "
                              f"{hil.autopilot_lockstep}) after {self.wait_first_s:.2f} s; running")
                    # no peer address or wall time in the lockstep log: identical runs, identical logs
                    self._event("link_up", autopilot_lockstep=hil.autopilot_lockstep)
                    if hil.autopilot_lockstep is False:
                        self._event("lockstep_mismatch", text="plant in lockstep, autopilot's "
                                    "HIL_ACTUATOR_CONTROLS lacks the LOCKSTEP flag")
                    return None
                if hil.peer != peer_before and hil.peer is not None:
                    sent = link.send(data)   # the kick told us where to send: at once
                    last_send = pc()
                    continue
            if pc() - last_send >= cfg.resend_s:
                if link.send(data):
                    if sent:
                        self.resent += 1
                    sent = True
                last_send = pc()

    def _run_lockstep(self) -> RunOutcome:
        cfg = self.cfg
        plant, hil, link = self.plant, self.hil, self.link
        pc = time.perf_counter
        sleep = time.sleep
        dt_us = hil.dt_us
        dur_us = None if cfg.duration_s is None else int(round(cfg.duration_s * 1e6))
        speed = cfg.speed
        inv_speed_s = 0.0 if speed <= 0.0 else 1e-6 / speed       # wall s per sim µs
        timeout = cfg.timeout_s
        hot_append = self.hot_us.add
        log_append = self.log_us.add
        send_append = self.send_us.add
        late_append = self.late_us.add
        cycle_append = self.cycle_us.add
        after_send = self._after_send
        recv = link.recv
        send = link.send
        feed = self._feed
        advance = hil.advance
        sample = hil.sample
        prepare = hil.prepare
        send_sample = self._send_sample
        monitor = self.monitor

        data = sample()
        after_send()                                  # log sample 0 once
        status = self._wait_first_reply(data)
        if status is not None:
            return status
        wall0 = self.wall0 = pc()
        last_heard = wall0
        heard = hil.valid_messages
        t_us = 0
        t_a = wall0
        t_prev = None
        while True:
            # ---- the reply to sample k (t_us) has arrived at t_a: step, build and send k+1
            advance()
            t_us += dt_us
            data = sample()
            t_w = pc()
            hot_append((t_w - t_a) * 1e6)
            if inv_speed_s:
                target = wall0 + t_us * inv_speed_s
                d = target - t_w
                if d > 0.0:
                    if d > _SPIN_S + 0.0001:
                        sleep(d - _SPIN_S)
                    while pc() < target:
                        pass
                    late_append(0.0)
                else:
                    late_append(-d * 1e6)
                t_s = pc()
                if hil.sensor_link is None:
                    send(data)
                    awaiting = t_us
                else:
                    awaiting = send_sample(send, t_us, data)
                t_b = pc()
            else:
                if hil.sensor_link is None:
                    send(data)
                    awaiting = t_us
                else:
                    awaiting = send_sample(send, t_us, data)
                t_s = t_w
                t_b = pc()
            send_append((t_b - t_s) * 1e6)
            after_send()
            log_append((pc() - t_b) * 1e6)
            if t_prev is not None:
                cycle_append((t_a - t_prev) * 1e6)
            t_prev = t_a
            if monitor.outcome is not None:
                return self._tripped()
            if dur_us is not None and t_us >= dur_us:
                return self._completed()
            if self.stop_signal is not None:
                return self._stop_status()
            if awaiting is None:                      # a link fault let no sample out: hold the command
                t_a = pc()
                continue
            prepare()                                 # the next step's fault terms, while the autopilot computes
            # ---- wait for the reply to this sample
            while True:
                raw = recv(0.05)
                if raw is not None:
                    t_a = pc()
                    got = feed(raw, link.last_source, awaiting)
                    if hil.valid_messages != heard:
                        heard = hil.valid_messages
                        last_heard = t_a
                    if got:
                        break
                    now = t_a
                else:
                    now = pc()
                if self.stop_signal is not None:
                    return self._stop_status()
                if now - last_heard > timeout:     # checked under a flood of garbage too
                    return self._timeout_status(f"the reply to sample {t_us // dt_us} "
                                                f"(t = {t_us * 1e-6:.3f} s)")

    def _run_free(self) -> RunOutcome:
        cfg = self.cfg
        plant, hil, link = self.plant, self.hil, self.link
        pc = time.perf_counter
        sleep = time.sleep
        dt_us = hil.dt_us
        dur_us = None if cfg.duration_s is None else int(round(cfg.duration_s * 1e6))
        speed = cfg.speed
        inv_speed_s = 0.0 if speed <= 0.0 else 1e-6 / speed
        nominal_us = dt_us / speed if speed > 0.0 else 0.0
        max_catchup = cfg.max_catchup_s
        timeout = cfg.timeout_s
        recv = link.recv
        send = link.send
        feed = self._feed
        after_send = self._after_send
        period_append = self.period_us.add
        hot_append = self.hot_us.add
        if self.log is not None:
            self._timing_ch = self.log.channel(
                "/plant/timing", {"t": "float", "n": "int", "period_mean_us": "float",
                                  "period_p99_us": "float", "period_max_us": "float",
                                  "late_max_us": "float"},
                description=f"free-run step period over 1 s windows (nominal {nominal_us:g} us)",
                units={"t": "s"})
        wall0 = self.wall0 = pc()
        last_heard = wall0
        heard = hil.valid_messages
        linked = False
        t_us = 0
        last_send = None
        data = hil.sample()
        while True:
            if inv_speed_s:
                target = wall0 + t_us * inv_speed_s
                now = pc()
                d = target - now
                if d > 0.0:
                    if d > _SPIN_S + 0.0001:
                        sleep(d - _SPIN_S)
                    while pc() < target:
                        pass
                elif d < -max_catchup:
                    wall0 -= d                      # a stall: re-base rather than burst
                    self.resyncs += 1
                elif -d * 1e6 > self._timing_late:
                    self._timing_late = -d * 1e6
            t_send = pc()
            if hil.sensor_link is None:
                send(data)
            else:
                self._send_sample(send, t_us, data)
            if last_send is not None:
                p = (t_send - last_send) * 1e6
                period_append(p)
                self._timing_window.append(p)
            last_send = t_send
            after_send()
            if self.monitor.outcome is not None:
                return self._tripped()
            if t_us >= self._timing_next_us:
                self._timing_window_flush(t_us)
                self._timing_next_us += 1_000_000
            if dur_us is not None and t_us >= dur_us:
                return self._completed()
            if self.stop_signal is not None:
                return self._stop_status()
            hil.prepare()
            # ---- poll: apply the latest command received
            t_a = pc()
            for _ in range(_DRAIN_MAX):
                raw = recv(0.0)
                if raw is None:
                    break
                feed(raw, link.last_source, None)
            if hil.valid_messages != heard:
                heard = hil.valid_messages
                last_heard = pc()
                if not linked:
                    linked = True
                    self.wait_first_s = last_heard - wall0
                    self._say(f"autopilot heard (peer {hil.peer}); free-running")
                    self._event("link_up", peer=str(hil.peer), autopilot_lockstep=hil.autopilot_lockstep)
            elif t_a - last_heard > timeout:
                return self._timeout_status("any message (free-running)")
            hil.advance()
            t_us += dt_us
            data = hil.sample()
            hot_append((pc() - t_a) * 1e6)

    # ------------------------------------------------------------------ end of run

    def stats(self) -> dict[str, Any]:
        cfg = self.cfg
        plant = self.plant
        end = self.wall_end if self.wall_end is not None else time.perf_counter()
        wall_s = 0.0 if self.wall0 is None else end - self.wall0
        sim_s = plant.step_count * self.hil.dt_us * 1e-6
        counts = self.hil.counts()
        st = self.status or RunOutcome.STOPPED
        outcome = self.monitor.outcome or Outcome(st, None, st.text)
        out: dict[str, Any] = {
            "status": st.label, "exit_code": st.code, "outcome": outcome.as_dict(), "scenario": cfg.scenario.name,
            "transport": cfg.transport, "lockstep": cfg.lockstep, "speed": cfg.speed,
            "steps": plant.step_count, "sim_s": round(sim_s, 6), "wall_s": round(wall_s, 4),
            "real_time_factor": round(sim_s / wall_s, 3) if wall_s > 0 else None,
            "wait_first_s": None if self.wait_first_s is None else round(self.wait_first_s, 3),
            "release_s": None if plant.release_time is None or self.cfg.scenario.start != "paper"
            or plant.held else round(plant.release_time, 6),
            "received": counts["received"], "dropped": counts["dropped"], "notes": counts["notes"],
            "sample0_resent": self.resent,
            "feed_errors": self.feed_errors, "last_feed_error": self.last_feed_error,
            "link": self.link.stats.as_dict(),
            "step_us": self.hot_us.summary(), "send_us": self.send_us.summary(),
            "log_us": self.log_us.summary(), "cycle_us": self.cycle_us.summary(),
        }
        if cfg.lockstep:
            out["pacing_late_us"] = self.late_us.summary()
        else:
            per = self.period_us.summary()
            nominal = self.hil.dt_us / cfg.speed if cfg.speed > 0 else 0.0
            out["jitter"] = {"nominal_us": nominal, "period_us": per, "resyncs": self.resyncs}
        if self.timeout_text:
            out["timeout"] = self.timeout_text
        if self.hil.faults is not None:
            sch = self.hil.faults.schedule
            fc = self.hil.fault_commands
            out["faults"] = {"active": sorted(sch.active), "pending": [f.id for f, _ in sch.pending],
                             "requests": None if self.fault_server is None else {
                                 "accepted": self.fault_server.service.accepted,
                                 "refused": self.fault_server.service.refused},
                             "mavlink": None if fc is None else {"accepted": fc.accepted, "refused": fc.refused}}
        return out

    def _finish(self) -> None:
        stats = self.stats()
        try:
            if self.log is not None:
                if self._timing_ch is not None:
                    self._timing_window_flush(self.plant.step_count * self.hil.dt_us)
                    self.log.metadata("plant.timing", {"wall_s": stats["wall_s"],
                                                       "real_time_factor": stats["real_time_factor"],
                                                       "jitter": stats["jitter"],
                                                       "step_us": stats["step_us"]})
                # what follows from the simulated run alone (the STATS line has the link-level
                # counts, which depend on wall-clock events such as re-sent kicks and samples)
                c = self.hil.counters
                self.log.metadata("plant.stats", {
                    "status": stats["status"], "exit_code": stats["exit_code"], "outcome": stats["outcome"],
                    "steps": stats["steps"],
                    "sim_s": stats["sim_s"], "release_s": stats["release_s"], "replies": c.replies,
                    "applied": c.applied, "bad_controls": c.bad_controls, "feed_errors": self.feed_errors})
                self.log.close()
        finally:
            self.link.close()
            if self.fault_server is not None:
                self.fault_server.close()
            print("PLANT STATS " + json.dumps(stats, separators=(",", ":")), file=self.out, flush=True)


def run(cfg: RunConfig, stdout: TextIO | None = None, stderr: TextIO | None = None) -> int:
    """Run the plant process; returns the exit code."""
    runner = Runner(cfg, stdout, stderr)
    return runner.run().code
