"""The autopilot's I/O loops: lockstep on HIL time, or real time on the host's monotonic clock."""
from __future__ import annotations

import signal
import time

from quav_config.outcomes import RunOutcome

from .app import GCS_PERIOD_US, Autopilot
from .gcs_endpoint import GcsEndpoint

EXIT_OK, EXIT_SILENT = RunOutcome.STOPPED.code, RunOutcome.TIMEOUT.code   # stopped by a signal; plant silent
DRAIN_MAX = 64      # real time: datagrams already waiting that are taken before one control step, at most

# The loops never die on one message: an exception out of on_hil, the GCS side's handle/tick or an encode
# is counted (Autopilot.loop_errors, by where), logged as an /autopilot/events "loop_error" record (the
# first few of each) and the loop goes on. In lockstep a sample whose on_hil raised after the clock took
# it is still answered, with the last command (what the vehicle does for any sample without a usable
# state): the plant waits for that reply, so the failsafe is to keep the loop alive, not to go silent.


class Stop:
    """Set by SIGTERM/SIGINT; the loops finish the step in hand and return."""

    def __init__(self):
        self.requested = False

    def install(self) -> None:
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._handler)

    def _handler(self, *_):
        self.requested = True


def _service_gcs(ap: Autopilot, ep: GcsEndpoint, now: float) -> None:
    gcs = ap.gcs
    for d in ep.receive(now):
        for m in d.messages:
            try:
                answers = gcs.handle(m, now)
            except Exception as exc:    # GcsLink catches its handlers' errors; this is the net below it
                ap.loop_error("gcs_handle", exc, now)
                continue
            _send_all(ap, ep, answers, now, d)   # answers: to the routes and to their asker (gcs_endpoint.py)
    try:
        out = gcs.tick(now)
    except Exception as exc:
        ap.loop_error("gcs_tick", exc, now)
        return
    _send_all(ap, ep, out, now)


def _send_all(ap: Autopilot, ep: GcsEndpoint, msgs, now: float, reply_to=None) -> None:
    encode = ap.gcs.encode
    for out in msgs:
        try:
            data = encode(out)
        except Exception as exc:    # one message that cannot be packed: the others still go
            ap.loop_error("gcs_encode", exc, now)
            continue
        ep.send(data, reply_to)


def _on_hil_guarded(ap: Autopilot, data: bytes, now_us: int | None = None):
    """ap.on_hil, never raising: (reply or None, whether it raised)."""
    try:
        return ap.on_hil(data, now_us), False
    except Exception as exc:
        ap.loop_error("on_hil", exc, ap.clock.now if now_us is None else now_us * 1e-6)
        return None, True


def run_lockstep(ap: Autopilot, hil, ep: GcsEndpoint, stop: Stop, silence_s: float, log=print) -> int:
    """One actuator reply per sensor sample; the GCS side is served between samples on HIL time."""
    last_data = time.monotonic()
    last_kick = 0.0
    next_gcs_us = 0
    clock = ap.clock
    while not stop.requested:
        if ap.sensor_samples == 0 and time.monotonic() - last_kick > 0.2:
            hil.send(ap.kick())
            last_kick = time.monotonic()
        data = hil.recv(0.05)
        if data is None:
            if time.monotonic() - last_data > silence_s:
                log(f"autopilot: no HIL data from the plant for {silence_s:.1f} s (wall); stopping")
                return EXIT_SILENT
            _service_gcs(ap, ep, ap.clock.now)
            continue
        last_data = time.monotonic()
        before_us = clock.now_us
        try:
            reply = ap.on_hil(data)
        except Exception as exc:
            ap.loop_error("on_hil", exc, clock.now)
            # the clock took the sample: answer it with the last command, or the plant waits for good
            reply = ap.actuator_message(clock.now_us) if clock.now_us != before_us else None
        if reply is not None:
            hil.send(reply)
        now = clock.now
        ap.after_step(now)
        if clock.now_us >= next_gcs_us:
            next_gcs_us = clock.now_us + GCS_PERIOD_US
            _service_gcs(ap, ep, now)
    return EXIT_OK


def run_realtime(ap: Autopilot, hil, ep: GcsEndpoint, stop: Stop, silence_s: float, log=print) -> int:
    """Real time: the control step runs on each new state sample as it arrives (as PX4's rate controller
    runs on each new gyro sample), stamped on our monotonic clock; if none comes within 1.5 control
    periods, the period is ticked anyway (the last command is kept and the supervisor sees the state go
    stale). Time is the state's own (the plant's stamp mapped onto our clock, see SampleClockSync) and,
    between states, the last state's time plus the time since it arrived: a plant that slipped behind
    after a stall does not make the reference or the staleness checks jump. Telemetry and the GCS side
    run on the same time.

    The newest state wins (as a uORB subscriber reads only the latest sample): datagrams already
    waiting when one arrives (the host held us back) are all taken into the state first, and the control
    step runs once, on the newest. Run once per queued sample instead, the loop falls behind for good
    whenever the host gives it a little less than one control period per sample, and the delay it
    adds grows until the attitude loop's margin (about 19 ms) is gone: a free-running flight on a busy
    host was lost that way, its autopilot reading samples 22 -> 56 ms old within 0.5 s. The states
    passed over are counted (`Autopilot.backlog`)."""
    clock = ap.clock_rt
    last_ctrl_us = clock.now_us
    state_t = None          # (state time [s], our clock at its arrival [us]) of the newest state
    state_us = 0
    next_gcs_us = 0
    last_data = time.monotonic()
    last_kick = 0.0
    while not stop.requested:
        if ap.sensor_samples == 0 and time.monotonic() - last_kick > 0.2:
            hil.send(ap.kick())
            last_kick = time.monotonic()
        period_us = ap.control_group.period_us      # a parameter may change the rate
        wait_us = last_ctrl_us + (3 * period_us) // 2 - clock.now_us
        data = hil.recv(max(0.0, wait_us * 1e-6))
        now_us = clock.now_us
        if data is not None:
            last_data = time.monotonic()
            if _on_hil_guarded(ap, data, now_us)[1] or not ap.new_state:
                continue
            state_t, state_us = ap.state.t, now_us
            for _ in range(DRAIN_MAX):
                more = hil.recv(0.0)
                if more is None:
                    break
                now_us = clock.now_us
                if not _on_hil_guarded(ap, more, now_us)[1] and ap.new_state:
                    ap.backlog.passed_over()
                    state_t, state_us = ap.state.t, now_us
            ap.backlog.drained()
            now_us = clock.now_us
        elif time.monotonic() - last_data > silence_s:
            log(f"autopilot: no HIL data from the plant for {silence_s:.1f} s; stopping")
            return EXIT_SILENT
        elif now_us - last_ctrl_us < (3 * period_us) // 2:
            continue
        ap.jitter.add(max(0.0, (now_us - last_ctrl_us - period_us) * 1e-6))
        last_ctrl_us = now_us
        # the step belongs to the measurement: the reference is taken at the state's own time, so the
        # transport's jitter never shows up as a tracking error (0.5 m/s x 0.2 ms is 1e-4 m here)
        t = now_us * 1e-6 if state_t is None else state_t + (now_us - state_us) * 1e-6
        ap.control_tick(t)
        hil.send(ap.actuator_message(now_us))
        ap.after_step(t)
        if now_us >= next_gcs_us:
            next_gcs_us = now_us + GCS_PERIOD_US
            _service_gcs(ap, ep, t)
    return EXIT_OK
