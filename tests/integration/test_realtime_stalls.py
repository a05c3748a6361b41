"""The real-time (free-running) autopilot loop through host stalls, deterministically.

`quav_autopilot.runner.run_realtime` itself runs here, with its clock and its HIL link replaced by a
discrete-event world: a free-running plant (quav_sitl_plant's HilLink, the S5 disturbance) produces a
sample every millisecond of a simulated host clock, and either process can be paused, as a loaded
machine pauses them:

- the plant paused 40 ms: no samples meanwhile; afterwards its clock re-bases (simulated time slips
  40 ms behind the host's), as quav_sitl_plant.runner does after a stall;
- the autopilot paused 40 ms: the plant flies on with the last command and the autopilot finds the
  40 samples queued when it resumes;
- a slow host: for a while each control step costs the autopilot more than one sample period of host
  time (a busy machine's share of the CPU), while the plant keeps its pace.

A clean twin flies the same mission. No sockets, no wall clock: the same result every run.
"""
import dataclasses
import math

import pytest

from gcs_tools.mission_files import mission_items
from quav_autopilot.app import Autopilot
from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config, load_profile
from quav_autopilot.link.gcs import GcsLink
from quav_autopilot.runner import Stop, run_realtime
from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.hil import HilLink
from quav_sitl_plant.runner import PAPER_START
from quav_sitl_plant.scenario import load_scenario
from quav_sitl_plant.vehicle import load_vehicle

pytestmark = pytest.mark.serial   # in-process, at wall-clock speed

INERTIA = "as-simulated"
LATENCY_US = 150          # plant -> autopilot delivery
STEP_US = 1000


class HostClock:
    """Stands in for the autopilot's MonotonicClock."""

    def __init__(self):
        self.now_us = 0

    @property
    def now(self) -> float:
        return self.now_us * 1e-6


class World:
    """The plant process and the host's scheduler, as the autopilot's HIL link sees them."""

    def __init__(self, ap: Autopilot, clock: HostClock, stop: Stop, items, stalls: dict[int, str],
                 slow: tuple[int, int, int, int] | None = None):
        sc = load_scenario("S5")
        vehicle = load_vehicle(inertia=INERTIA, overrides=sc.vehicle_overrides())
        self.plant = Plant(vehicle, STEP_US * 1e-6, position=PAPER_START, held=True, wrench=sc.wrench)
        self.hil = HilLink(self.plant, sysid=ap.cfg.sysid)
        self.ap, self.clock, self.stop, self.items = ap, clock, stop, items
        self.stalls = dict(stalls)       # host time [us] -> "plant" | "autopilot": a 40 ms pause
        self.next_us = 0                 # host time of the plant's next sample
        self.queue: list[bytes] = []     # samples waiting in the autopilot's socket
        self.started = False
        self.slipped_us = 0
        # (from [us], to [us], control step [us], datagram [us]): host time the autopilot's work costs
        self.slow = slow
        self._owed_us = 0
        self.oldest_used_us = 0          # the oldest sample a command was computed from, by its age [us]

    def _cost(self, which: int) -> int:
        sl = self.slow
        return sl[which] if sl is not None and sl[0] <= self.clock.now_us < sl[1] else 0

    def _catch_up(self) -> None:
        """The plant keeps its pace while we work: every sample due by now is sent (and queued) with the
        command it had, before a command computed later can reach it."""
        while self.next_us + LATENCY_US <= self.clock.now_us:
            self.queue.append(self._produce())

    def _produce(self) -> bytes:
        if self.next_us > 0:
            self.hil.advance()
        self.next_us += STEP_US
        return self.hil.sample()

    def recv(self, timeout_s: float):
        if self._owed_us:
            self.clock.now_us += self._owed_us
            self._owed_us = 0
            self._catch_up()
        if self.queue:
            self._owed_us = self._cost(3)
            return self.queue.pop(0)
        deadline = self.clock.now_us + int(timeout_s * 1e6)
        due = self.next_us + LATENCY_US
        for at in sorted(self.stalls):
            if at <= min(due, deadline):
                kind = self.stalls.pop(at)
                if kind == "plant":               # no samples for 40 ms, then a re-based clock
                    self.next_us = max(self.next_us, at) + 40_000
                    self.slipped_us += 40_000
                else:                             # we sleep 40 ms; the plant flies on, samples pile up
                    self.clock.now_us = max(self.clock.now_us, at) + 40_000
                    while self.next_us + LATENCY_US <= self.clock.now_us:
                        self.queue.append(self._produce())
                    return self.queue.pop(0) if self.queue else None
                return None
        if due > deadline:
            self.clock.now_us = max(self.clock.now_us, deadline)
            return None
        self.clock.now_us = max(self.clock.now_us, due)
        data = self._produce()
        self._owed_us = self._cost(3)
        self._script()
        return data

    def send(self, data: bytes) -> None:
        cost = self._cost(2)
        if cost:
            self.clock.now_us += cost
            self._catch_up()
            # the command acts from the plant's next step: how old the newest sample it has seen is then
            age = self.next_us - STEP_US - self._newest_sample_seen()
            self.oldest_used_us = max(self.oldest_used_us, age)
        self.hil.feed(data, "autopilot", None)

    def _newest_sample_seen(self) -> int:
        """Host time of the newest sample the autopilot has taken (those still queued it has not)."""
        return self.next_us - STEP_US * (len(self.queue) + 1)

    def _script(self) -> None:
        """Arm and start the mission once the state is up; stop when it ends."""
        ap = self.ap
        sup = ap.supervisor
        if not self.started and ap.state is not None and self.clock.now_us > 50_000:
            sup.set_plan(self.items)
            t = ap.state.t
            assert sup.arm(t, ap.state)[0].name == "ACCEPTED"
            assert sup.start_mission(t, ap.state)[0].name == "ACCEPTED"
            self.started = True
        if self.started and sup.mission_done:
            self.stop.requested = True
        if self.clock.now_us > 60_000_000:
            self.stop.requested = True


class NoGcs:
    """A GCS endpoint nobody talks to (gcs_endpoint.GcsEndpoint's interface as the runner uses it)."""

    def receive(self, now: float, limit: int = 64) -> list:
        return []

    def send(self, data, reply_to=None) -> None:
        pass


def fly(stalls: dict[int, str], slow: tuple[int, int, int, int] | None = None):
    cfg = dataclasses.replace(autopilot_config(), lockstep=False)
    sc = load_scenario("S5")
    ctrl = controller_config(overrides={"model.inertia": INERTIA, **sc.autopilot, **load_profile("robust")})
    ap = Autopilot(cfg, ctrl)
    ap.attach_gcs(GcsLink(ap.vehicle, sysid=cfg.sysid, compid=cfg.compid))
    clock = HostClock()
    ap.clock_rt = clock
    stop = Stop()
    # the paper's first helix at twice its speed (20 s of motion) and 1 s of hold
    first = dataclasses.replace(mission_items("paper")[0], param1=20.0, param2=1.0)
    world = World(ap, clock, stop, [first], stalls, slow)
    assert run_realtime(ap, world, NoGcs(), stop, silence_s=1e9, log=lambda *_: None) == 0
    assert world.started and ap.supervisor.mission_done
    return ap, world


@pytest.fixture(scope="module")
def clean():
    return fly({})


def test_the_clean_real_time_flight_tracks_the_helix(clean):
    ap, world = clean
    s = ap.mission_summary()
    assert s["duration_s"] == pytest.approx(21.0, abs=0.01)
    assert max(s["after_2s_peak"]["pos"]) < 1e-3 and max(s["after_2s_peak"]["att"]) < 1e-3
    assert ap.held_commands == 0 and world.slipped_us == 0 and ap.holds.as_dict()["longest_s"] == 0.0


def test_stalls_of_either_process_leave_the_flight_on_its_path(clean):
    """Ten 40 ms pauses of each process in 21 s. Before the fixes in app/runner/clock, this flight
    re-ran the cascade on the stale state through every plant pause (0.2-0.5 rad on the real machine)."""
    stalls = {}
    for k in range(10):
        stalls[1_000_000 + 1_800_000 * k] = "plant"
        stalls[1_900_000 + 1_800_000 * k] = "autopilot"
    ap, world = fly(stalls)
    base = clean[0].mission_summary()
    s = ap.mission_summary()
    assert world.slipped_us == 400_000 and not world.stalls
    # each plant pause: ~27 control periods ticked without a new state, the last command kept
    assert ap.held_commands >= 10 * 25
    # ...in ten stretches, one per plant pause, each ending when the state was 40 ms (+ latency) old;
    # the autopilot's own pauses hold nothing (their periods are skipped, and the queue is fresh)
    h = ap.holds
    assert h.over_10ms == h.over_30ms == 10 and 0.040 <= h.longest_s <= 0.042
    assert ap.sync.resets == 0 and ap.sync.lag_us == pytest.approx(400_000, abs=2_000)   # less 50 ppm drift
    # the mission took its own 21 s of the plant's time, not 21.4 s of the host's
    assert s["duration_s"] == pytest.approx(21.0, abs=0.01)
    # axis by axis, the peaks are the clean flight's plus a little: a paused autopilot leaves the vehicle
    # on its last command for 40 ms (measured: +5e-5 rad, +1e-8 m; the old loop: +0.16 rad, +0.03 m)
    for key, extra in (("pos", 1e-4), ("att", 5e-4)):
        for ours, theirs in zip(s["after_2s_peak"][key], base["after_2s_peak"][key]):
            assert ours <= theirs + extra, (key, s["after_2s_peak"], base["after_2s_peak"])
    assert max(s["rms"]["pos"]) < 5 * max(base["rms"]["pos"]) + 2e-5
    assert math.isfinite(sum(s["final"]["f_e"]))


def test_a_slow_host_does_not_pile_up_delay(clean):
    """For 4 s each control step costs 1.3 control periods of host time (a datagram 40 us) while the
    plant keeps its pace. The loop takes the samples that piled up meanwhile and runs the cascade once, on
    the newest, so what it acts on stays a few periods old. Run once per queued sample (the loop before
    runner.DRAIN_MAX), the delay grew by 0.3 ms every period: 1.2 s by the end, the vehicle lost."""
    ap, world = fly({}, slow=(3_000_000, 7_000_000, 1300, 40))
    s, base = ap.mission_summary(), clean[0].mission_summary()
    assert world.oldest_used_us <= 3 * STEP_US, world.oldest_used_us
    b = ap.backlog.as_dict()
    # about 0.3 extra samples per control step over 4000 periods, never more than 2 at a time
    assert 800 <= b["passed_over"] <= 1500 and b["deepest"] <= 2, b
    assert s["duration_s"] == pytest.approx(21.0, abs=0.01)
    for key, extra in (("pos", 1e-3), ("att", 5e-3)):
        for ours, theirs in zip(s["after_2s_peak"][key], base["after_2s_peak"][key]):
            assert ours <= theirs + extra, (key, s["after_2s_peak"], base["after_2s_peak"])
