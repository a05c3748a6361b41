"""The telemetry service: runs the streams (streams.py) at their rates and answers the commands and
messages that ask for telemetry.

  REQUEST_MESSAGE 512                   p1 message id: AUTOPILOT_VERSION, HOME_POSITION, GPS_GLOBAL_ORIGIN
                                        and every stream
  SET_MESSAGE_INTERVAL 511              p1 message id, p2 interval [us], -1 disable, 0 default; clamped
                                        (said in a STATUSTEXT) to streams.OUTPUT_BUDGET_BYTES_S and 250 Hz
  GET_MESSAGE_INTERVAL 510              -> MESSAGE_INTERVAL
  REQUEST_AUTOPILOT_CAPABILITIES 520    -> AUTOPILOT_VERSION
  GET_HOME_POSITION 410                 -> HOME_POSITION (MAVProxy asks every 2 s until it has one)

REQUEST_DATA_STREAM (the legacy stream request) -> DATA_STREAM with the group's current rate; rates are
not changed by it, as on PX4 (SET_MESSAGE_INTERVAL sets them; MAVProxy asks for every group at 4 Hz on
connect, which would throttle the 50 Hz state streams).
"""
from __future__ import annotations

import math

from quav_wire.ints import INT32, clamp_int

from . import streams
from .commands import Command, Outcome, Peer
from .mavlink_ids import (MAV_CMD_GET_HOME_POSITION, MAV_CMD_GET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                          MAV_CMD_REQUEST_MESSAGE, MAV_CMD_SET_MESSAGE_INTERVAL, MAV_RESULT_ACCEPTED,
                          MAV_RESULT_DENIED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_UNSUPPORTED,
                          MAV_SEVERITY_WARNING, UINT16_MAX)
from .vehicle_commands import as_int

#: Commands that only read: always answered afresh (never from the retransmission cache), no STATUSTEXT.
QUERY_COMMANDS = frozenset({MAV_CMD_REQUEST_MESSAGE, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                            MAV_CMD_GET_HOME_POSITION, MAV_CMD_GET_MESSAGE_INTERVAL})


class Telemetry:
    """Streams over `link` (the GcsLink: its `snap` and the facts the builders read); rates_hz as
    `streams.StreamTable`."""

    def __init__(self, mav, link, rates_hz=None) -> None:
        self._mav = mav
        self.link = link
        self.table = streams.StreamTable(rates_hz)

    def build(self, msgid: int, now: float):
        return streams.ONE_SHOT[msgid](self._mav, now, self.link.snap, self.link)

    def due(self, now: float, sent_now: set) -> list:
        """The streams whose grid point has come (skipping ids in `sent_now`, already out this tick)."""
        out = []
        now_us = int(round(now * 1e6))
        for msgid, group in self.table.groups.items():
            if group is None or not group.due(now_us) or msgid in sent_now:
                continue
            msg = self.build(msgid, now)
            if isinstance(msg, list):          # a group sent together (the DEBUG_VECTs)
                out.extend(msg)
            elif msg is not None:
                out.append(msg)
        return out

    def handlers(self) -> dict:
        return {
            MAV_CMD_REQUEST_MESSAGE: self.request_message,
            MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            MAV_CMD_GET_MESSAGE_INTERVAL: self.get_message_interval,
            MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self.capabilities,
            MAV_CMD_GET_HOME_POSITION: self.get_home,
        }

    def request_message(self, cmd: Command, now: float, src: Peer) -> Outcome:
        msgid = as_int(cmd.params[0])
        if msgid is None or msgid < 0:
            return MAV_RESULT_DENIED, "", []
        if msgid not in streams.ONE_SHOT:
            return MAV_RESULT_UNSUPPORTED, "", []
        msg = self.build(msgid, now)
        if msg is None:                # e.g. attitude before the first state estimate
            return MAV_RESULT_TEMPORARILY_REJECTED, "", []
        return MAV_RESULT_ACCEPTED, "", msg if isinstance(msg, list) else [msg]

    def capabilities(self, cmd: Command, now: float, src: Peer) -> Outcome:
        return MAV_RESULT_ACCEPTED, "", [self.build(streams.MSG_AUTOPILOT_VERSION, now)]

    def get_home(self, cmd: Command, now: float, src: Peer) -> Outcome:
        return MAV_RESULT_ACCEPTED, "", [self.build(streams.MSG_HOME_POSITION, now)]

    def set_message_interval(self, cmd: Command, now: float, src: Peer) -> Outcome:
        msgid, interval = as_int(cmd.params[0]), cmd.params[1]
        if msgid is None or not math.isfinite(interval) or (interval < 0 and interval != -1):
            return MAV_RESULT_DENIED, f"message interval: bad parameters {cmd.params[0]}, {interval}", []
        ok, said = self.table.request(msgid, interval)      # held to the output budget (streams.py)
        if not ok:
            return (MAV_RESULT_DENIED, said, []) if said else (MAV_RESULT_UNSUPPORTED, "", [])
        return MAV_RESULT_ACCEPTED, "", (self.link.say(said, MAV_SEVERITY_WARNING) if said else [])

    def get_message_interval(self, cmd: Command, now: float, src: Peer) -> Outcome:
        msgid = as_int(cmd.params[0])
        if msgid is None or not 0 <= msgid <= 0xFFFF:
            return MAV_RESULT_DENIED, "", []
        if msgid in self.table.groups:
            interval = self.table.interval_us(msgid)
            interval = -1 if interval is None else interval
        else:
            interval = 0               # not available
        return MAV_RESULT_ACCEPTED, "", [self._mav.message_interval_encode(msgid, clamp_int(interval, *INT32))]

    def data_streams(self, msg) -> list:
        """DATA_STREAM for the requested group (every group for MAV_DATA_STREAM_ALL): its fastest rate."""
        ids = sorted(streams.DATA_STREAM_GROUPS) if msg.req_stream_id == 0 else [msg.req_stream_id]
        out = []
        for sid in ids:
            rate = self.table.data_stream_rate(sid)
            if rate is None:
                continue
            hz, on = rate
            out.append(self._mav.data_stream_encode(sid, min(hz, UINT16_MAX), 1 if on else 0))
        return out
