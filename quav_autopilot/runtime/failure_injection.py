"""MAV_CMD_INJECT_FAILURE: the vehicle hands the failure to the plant, which simulates it physically.

The autopilot never fakes a failure inside itself (a sensor it pretends is off, a motor it stops): the
command goes to the plant over the HIL link, and the ground station gets the plant's verdict. Where we
differ from PX4: its SITL simulates these failures in the autopilot's own simulator and sensor modules;
here the simulated vehicle does, physically. Gated by `SYS_FAILURE_EN` (PX4's parameter, 0 by default:
DENIED with a STATUSTEXT naming it, as PX4 does).

A sans-IO state machine, one request at a time, on the vehicle's clock:

    IDLE --request(params, now)--> QUEUED     the COMMAND_LONG waits in `outbox` (payloads the HIL side
                                              puts in the datagram of its next HIL_ACTUATOR_CONTROLS)
    QUEUED --sent(now)--> SENT                it went out with that reply
    SENT --from_plant(COMMAND_ACK)--> ANSWERED   the plant's result (and the STATUSTEXT before it: why)
    ANSWERED --poll(now)--> IDLE              the final result for the GCS
    QUEUED/SENT --poll(now >= deadline)--> IDLE   FAILED: "plant did not answer in 0.5 s"

`request` answers IN_PROGRESS when it forwarded (the command service then polls `poll` as a long-running
command: IN_PROGRESS at once, the final COMMAND_ACK when the plant has answered), DENIED when disabled
or a parameter is not a whole number, TEMPORARILY_REJECTED while another request is under way. Which
units and types exist, and what each becomes, is the plant's to say (quav_sitl_plant/faults/mavlink_map.py).
The forwarded command carries a request number in `confirmation`, which the plant echoes in the ACK's
`result_param2`, so a late answer is never taken for the next request's.
"""
from __future__ import annotations

import math
from typing import Callable

from quav_wire.hil_commands import (MSG_ID_COMMAND_ACK, MSG_ID_STATUSTEXT, pack_command_long,
                                    unpack_command_ack, unpack_statustext)

from ..link.mavlink_ids import (MAV_CMD_INJECT_FAILURE, MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED,
                                MAV_RESULT_FAILED, MAV_RESULT_IN_PROGRESS, MAV_RESULT_TEMPORARILY_REJECTED,
                                MAV_SEVERITY_INFO, MAV_SEVERITY_WARNING, RESULT_NAMES)

IDLE, QUEUED, SENT, ANSWERED = "idle", "queued", "sent", "answered"
PLANT_COMPID = 200          # the plant's component id on the HIL link (as Gazebo's mavlink interface)
DISABLED_TEXT = "failure injection disabled (SYS_FAILURE_EN = 0)"   # fits one STATUSTEXT


class FailureInjection:
    """enabled(): SYS_FAILURE_EN; say(text, severity): a STATUSTEXT to the ground stations; timeout_s:
    vehicle seconds to wait for the plant; plant: the (sysid, compid) the command is addressed to."""

    def __init__(self, enabled: Callable[[], bool], say: Callable[[str, int], None], *, timeout_s: float = 0.5,
                 plant: tuple[int, int] = (1, PLANT_COMPID)) -> None:
        self.enabled = enabled
        self.say = say
        self.timeout_s = timeout_s
        self.plant = plant
        self.outbox: list[bytes] = []       # COMMAND_LONG payloads for the HIL link (the HIL side drains it)
        self.state = IDLE
        self.events: list[dict] = []        # for /autopilot/events (the autopilot drains them)
        self.counts = {"requests": 0, "forwarded": 0, "accepted": 0, "refused": 0, "timeouts": 0,
                       "stray_answers": 0}
        self._seq = 0
        self._params: tuple = ()
        self._deadline = 0.0
        self._texts: list[str] = []
        self._answer: tuple[int, str] | None = None

    # ------------------------------------------------------------------ the GCS side

    def request(self, params, now: float) -> tuple[int, str]:
        """One INJECT_FAILURE (params p1 unit, p2 type, p3 instance): (MAV_RESULT, reason)."""
        self.counts["requests"] += 1
        if not self.enabled():
            self._log(now, "refused", result="DENIED", text=DISABLED_TEXT, params=_jsonable(params[:3]))
            return MAV_RESULT_DENIED, DISABLED_TEXT
        if self.state != IDLE:
            return MAV_RESULT_TEMPORARILY_REJECTED, "INJECT_FAILURE: the previous one is still waiting for the plant"
        for i, what in enumerate(("param1 (unit)", "param2 (type)", "param3 (instance)")):
            x = params[i]
            if not (math.isfinite(x) and x == math.floor(x) and 0 <= x <= 255):
                return MAV_RESULT_DENIED, f"INJECT_FAILURE: {what} must be a whole number 0..255, got {x:g}"
        self._seq = self._seq % 255 + 1
        self._params = tuple(int(x) for x in params[:3])
        self.outbox.append(pack_command_long(MAV_CMD_INJECT_FAILURE, self._params, *self.plant, self._seq))
        self._deadline = now + self.timeout_s
        self._texts = []
        self._answer = None
        self.state = QUEUED
        self._log(now, "requested")
        return MAV_RESULT_IN_PROGRESS, ""

    def poll(self, now: float) -> tuple[int | None, int]:
        """The command service's job poll: (final MAV_RESULT or None while waiting, progress 0..100)."""
        if self.state == ANSWERED:
            result, text = self._answer
            self.state = IDLE
            if result == MAV_RESULT_ACCEPTED:
                self.counts["accepted"] += 1
                if text:
                    self.say(f"plant: {text}", MAV_SEVERITY_INFO)
            else:
                self.counts["refused"] += 1
                self.say(f"plant: {text or RESULT_NAMES.get(result, result)}", MAV_SEVERITY_WARNING)
            return result, 100
        if self.state in (QUEUED, SENT) and now >= self._deadline:
            self.state = IDLE
            self.outbox.clear()
            self.counts["timeouts"] += 1
            text = f"INJECT_FAILURE: plant did not answer in {self.timeout_s:g} s"
            self._log(now, "timeout", text=text)
            self.say(text, MAV_SEVERITY_WARNING)
            return MAV_RESULT_FAILED, 0
        return None, 0

    # ------------------------------------------------------------------ the HIL side

    def sent(self, now: float) -> None:
        """The outbox went out on the HIL link (with the actuator reply of vehicle time `now`)."""
        self.outbox.clear()
        if self.state == QUEUED:
            self.state = SENT
            self.counts["forwarded"] += 1
            self._log(now, "forwarded")

    def from_plant(self, msgid: int, payload: bytes, now: float) -> None:
        """A COMMAND_ACK or STATUSTEXT frame from the plant (already CRC-checked by the parser)."""
        if msgid == MSG_ID_STATUSTEXT:
            if self.state == SENT:
                self._texts.append(unpack_statustext(payload)[1])
            return
        if msgid != MSG_ID_COMMAND_ACK:
            return
        ack = unpack_command_ack(payload)
        if self.state != SENT or ack.command != MAV_CMD_INJECT_FAILURE or ack.result_param2 != self._seq:
            self.counts["stray_answers"] += 1
            return
        text = "".join(self._texts)
        self._answer = (ack.result, text)
        self.state = ANSWERED
        self._log(now, "answered", result=RESULT_NAMES.get(ack.result, str(ack.result)), text=text)

    def take_events(self) -> list[dict]:
        out, self.events = self.events, []
        return out

    def _log(self, now: float, stage: str, params=None, **detail) -> None:
        p = self._params if params is None else params
        self.events.append({"t": now, "kind": "failure_injection", "stage": stage, "unit": p[0] if p else None,
                            "type": p[1] if p else None, "instance": p[2] if p else None, **detail})


def _jsonable(params) -> list:
    return [x if math.isfinite(x) else None for x in params]
