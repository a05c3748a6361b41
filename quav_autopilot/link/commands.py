"""The MAVLink command protocol (COMMAND_LONG / COMMAND_INT -> COMMAND_ACK), as a sans-IO server.

`CommandServer.handle(cmd, now, src)` runs the handler registered for the command and answers the sender;
`tick(now)` reports the long-running jobs. Handlers are `handler(cmd, now, src) -> (MAV_RESULT, reason,
messages that follow the ACK)`; a handler that starts a long-running job returns IN_PROGRESS and calls
`start_job`.

* Unknown commands -> UNSUPPORTED. A refusal (anything but ACCEPTED, UNSUPPORTED, IN_PROGRESS) with a
  reason also goes out as a STATUSTEXT warning, except for the query commands (`queries`), which are
  always answered afresh.
* A COMMAND_LONG retransmission (confirmation > 0, same parameters, within `confirm_window_s` of the
  first) is answered with the first answer and not executed again.
* Long-running commands answer IN_PROGRESS at once, then again every `progress_period_s` with
  COMMAND_ACK.progress (0..100), and finally their result to the sender, as the MAVLink command protocol
  has it. A retransmission of the running command is answered IN_PROGRESS with its progress; once it
  has finished, with its final result.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Callable

from .mavlink_ids import (MAV_RESULT_ACCEPTED, MAV_RESULT_FAILED, MAV_RESULT_IN_PROGRESS, MAV_RESULT_UNSUPPORTED,
                          MAV_SEVERITY_WARNING, RESULT_NAMES)

Peer = tuple[int, int]
Outcome = tuple[int, str, list]      # (MAV_RESULT, reason, messages that follow the ACK)


@dataclass(frozen=True, slots=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT, normalised: params p1..p7 (COMMAND_INT: p5 = x, p6 = y raw int32,
    p7 = z), frame None for COMMAND_LONG."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None = None
    confirmation: int = 0

    @classmethod
    def from_message(cls, msg) -> Command:
        if msg.get_type() == "COMMAND_INT":
            return cls(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4,
                                     float(msg.x), float(msg.y), msg.z), msg.frame, 0)
        return cls(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                 msg.param6, msg.param7), None, msg.confirmation)

    def key(self) -> bytes:
        """Identity of the parameters (NaN-safe) for retransmission detection."""
        return struct.pack("<i7d", -1 if self.frame is None else self.frame, *self.params)


@dataclass(slots=True)
class Job:
    """A long-running command: `poll(now)` -> (final MAV_RESULT or None, progress 0..100)."""

    command: int
    dst: Peer
    key: bytes
    poll: Callable[[float], tuple[int | None, int]]
    next_report: float
    progress: int = 0


class CommandServer:
    """handlers: command id -> handler; queries: the command ids that only read.
    say(text, severity) -> STATUSTEXT messages."""

    def __init__(self, mav, handlers: dict, queries: frozenset, say: Callable[[str, int], list], *,
                 confirm_window_s: float = 5.0, progress_period_s: float = 0.5) -> None:
        self._mav = mav
        self.handlers = dict(handlers)
        self.queries = queries
        self._say = say
        self.confirm_window_s = confirm_window_s
        self.progress_period_s = progress_period_s
        # COMMAND_LONG answers, for retransmissions: (sender, command) -> (key, result, time)
        self._answered: dict[tuple[Peer, int], tuple[bytes, int, float]] = {}
        self.jobs: dict[int, Job] = {}   # long-running commands by command id
        self.by_result: dict[str, int] = {}
        self.repeated = 0

    def ack(self, command: int, result: int, dst: Peer, progress: int = 0):
        return self._mav.command_ack_encode(command, int(result), progress, 0, dst[0], dst[1])

    def count(self, result: int) -> None:
        key = RESULT_NAMES.get(int(result), str(int(result)))
        self.by_result[key] = self.by_result.get(key, 0) + 1

    def failed(self, command: int, dst: Peer) -> list:
        """The answer to a command whose handler raised."""
        self.count(MAV_RESULT_FAILED)
        return [self.ack(command, MAV_RESULT_FAILED, dst)]

    def handle(self, cmd: Command, now: float, src: Peer) -> list:
        handler = self.handlers.get(cmd.command)
        if handler is None:
            self.count(MAV_RESULT_UNSUPPORTED)
            return [self.ack(cmd.command, MAV_RESULT_UNSUPPORTED, src)]
        query = cmd.command in self.queries
        slot = (src, cmd.command)
        if not query and cmd.frame is None and cmd.confirmation > 0:
            prev = self._answered.get(slot)
            if prev is not None and prev[0] == cmd.key() and now - prev[2] <= self.confirm_window_s:
                self.repeated += 1
                self.count(prev[1])
                job = self.jobs.get(cmd.command)
                progress = job.progress if prev[1] == MAV_RESULT_IN_PROGRESS and job is not None else 0
                return [self.ack(cmd.command, prev[1], src, progress)]
        result, reason, extra = handler(cmd, now, src)
        result = int(result)
        self.count(result)
        if not query:
            self._answered[slot] = (cmd.key(), result, now)
        out = []
        if result not in (MAV_RESULT_ACCEPTED, MAV_RESULT_UNSUPPORTED, MAV_RESULT_IN_PROGRESS) and reason \
                and not query:
            out.extend(self._say(reason, MAV_SEVERITY_WARNING))     # the reason before the answer
        out.append(self.ack(cmd.command, result, src))
        out.extend(extra)
        return out

    def start_job(self, cmd: Command, src: Peer, poll: Callable[[float], tuple[int | None, int]],
                  now: float) -> None:
        self.jobs[cmd.command] = Job(cmd.command, src, cmd.key(), poll, now + self.progress_period_s)

    def tick(self, now: float) -> list:
        """Progress and final answers of the long-running commands."""
        out = []
        for cid, job in list(self.jobs.items()):
            final, job.progress = job.poll(now)
            if final is not None:
                del self.jobs[cid]
                self.count(final)
                slot = (job.dst, cid)
                prev = self._answered.get(slot)
                if prev is not None and prev[0] == job.key:     # a late retransmission gets the result
                    self._answered[slot] = (job.key, final, now)
                out.append(self.ack(cid, final, job.dst, 100 if final == MAV_RESULT_ACCEPTED else job.progress))
            elif now >= job.next_report:
                job.next_report = now + self.progress_period_s
                out.append(self.ack(cid, MAV_RESULT_IN_PROGRESS, job.dst, job.progress))
        return out
