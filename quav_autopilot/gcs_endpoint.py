"""The GCS UDP endpoint: one socket bound on loopback; who gets the telemetry, and who gets answers.

Routing (MAVLink's rule: a system's messages go to the links it was heard on; broadcast goes to every
known link; PX4 and mavlink-router learn a link's systems from what arrives on it):

* telemetry (everything the vehicle sends unasked) goes to the configured remotes and to the peers:
  addresses that sent a valid HEARTBEAT from another system id, each dropped after `peer_timeout_s`
  (5 s) of vehicle time without one (MAVLink's rule of thumb: a system is gone after 5 missed 1 Hz
  heartbeats), at most `max_peers` (8) at once: a HEARTBEAT from a ninth address is refused and counted;
* a datagram from an address that is not a route (a "stranger": no HEARTBEAT, or beyond the cap) is still
  read, and the direct answers to it (the COMMAND_ACK, PARAM_VALUE, MISSION_*, PING or TIMESYNC it asked
  for) go back to it, cut at `reply_ratio` (4) bytes per byte it sent: a request cannot be a lever to send
  a third party more than it sent (whole messages only; the rest is dropped and counted). Nothing else
  goes to it: no stream, no later part of a parameter list.

`now` is the vehicle's time [s], passed in by the caller (the endpoint reads no clock). Malformed
datagrams are counted, never raised.

Signing (`signing`, a quav_wire.signing.LinkSigning shared with the GcsLink that handles SETUP_SIGNING):
once it has a key, every frame is verified before it is decoded; unsigned (but for the accept-unsigned
list), badly signed and replayed frames are dropped and counted there, so they never reach the vehicle,
never make a peer and never count as a GCS heartbeat; verified messages are marked signed
(`get_signed()`); everything sent is signed. Without a key it costs one attribute test per datagram.
"""
from __future__ import annotations

import os
import socket

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from quav_wire.codec import pymavlink_crc_table  # noqa: E402
from quav_wire.framing import FrameParser  # noqa: E402
from quav_wire.transport import check_loopback  # noqa: E402

PEER_TIMEOUT_S = 5.0
MAX_PEERS = 8
REPLY_RATIO = 4


class Datagram:
    """One received datagram: its source, its decoded messages, and what may still go back to it
    (`credit` bytes; None: the source is a route, no limit)."""

    __slots__ = ("source", "messages", "credit")

    def __init__(self, source, messages: list, credit: int | None) -> None:
        self.source, self.messages, self.credit = source, messages, credit


class GcsEndpoint:
    def __init__(self, local_port: int, remotes, host: str = "127.0.0.1", *, own_sysid: int | None = None,
                 peer_timeout_s: float = PEER_TIMEOUT_S, max_peers: int = MAX_PEERS,
                 reply_ratio: float = REPLY_RATIO, signing=None):
        check_loopback(host)
        for h, _ in remotes:
            check_loopback(h)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, local_port))
        self.sock.setblocking(False)
        self.remotes = list(dict.fromkeys(tuple(r) for r in remotes))
        self.own_sysid = own_sysid
        self.peer_timeout_s, self.max_peers, self.reply_ratio = peer_timeout_s, max_peers, reply_ratio
        self.peers: dict[tuple[str, int], float] = {}   # HEARTBEAT senders -> vehicle time of the last one
        self.routes: tuple = tuple(self.remotes)        # where telemetry goes: remotes, then peers
        self.mav = mavlink.MAVLink(None)
        # Frames are split per datagram by quav_wire (CRC-checked against every common message), so a
        # garbage datagram can never swallow the next one; pymavlink decodes the frames that pass.
        self.frames = FrameParser(decode=False, extra_messages=pymavlink_crc_table(), pass_unknown=False)
        self.sent = self.received = self.send_errors = self.bad = 0
        self.peers_refused = self.peers_expired = 0
        self.stranger_datagrams = self.stranger_bytes_in = self.stranger_bytes_out = 0
        self.stranger_refused = 0           # answers to strangers dropped beyond their credit
        self.signing = signing              # quav_wire.signing.LinkSigning, or None
        self.undecodable = 0                # CRC-valid frames pymavlink could not decode (also in `bad`)

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    @property
    def stats(self) -> dict:
        return {"sent": self.sent, "received": self.received, "bad": self.bad, "send_errors": self.send_errors,
                "routes": len(self.routes), "peers": len(self.peers), "peers_refused": self.peers_refused,
                "peers_expired": self.peers_expired, "stranger_datagrams": self.stranger_datagrams,
                "stranger_bytes_in": self.stranger_bytes_in, "stranger_bytes_out": self.stranger_bytes_out,
                "stranger_refused": self.stranger_refused, "undecodable": self.undecodable,
                "frames": self.frames.stats.as_dict()}

    def receive(self, now: float, limit: int = 64) -> list[Datagram]:
        """The datagrams received since the last call (never blocks); expires silent peers first."""
        if self.peers:
            self._expire(now)
        if self.signing is not None:
            self.signing.now = now          # the vehicle time outgoing signatures are stamped with
        out = []
        for _ in range(limit):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.send_errors += 1       # an ICMP error from an earlier send surfaces here
                continue
            self.received += 1
            msgs = self._decode(data)
            own = self.own_sysid
            if any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() != own for m in msgs):
                if addr in self.peers:
                    self.peers[addr] = now
                elif addr not in self.remotes:
                    self._admit(addr, now)
            if addr in self.peers or addr in self.remotes:
                out.append(Datagram(addr, msgs, None))
            else:
                self.stranger_datagrams += 1
                self.stranger_bytes_in += len(data)
                out.append(Datagram(addr, msgs, int(len(data) * self.reply_ratio)))
        return out

    def poll(self, limit: int = 64, now: float | None = None) -> list:
        """The messages of `receive` (vehicle time `now`; None: peers never expire here)."""
        return [m for d in self.receive(float("-inf") if now is None else now, limit) for m in d.messages]

    def _decode(self, data: bytes) -> list:
        st = self.frames.stats
        before = st.garbage_bytes + st.bad_crc + st.truncated
        msgs = []
        sig = self.signing
        if sig is not None and sig.key is None:
            sig = None
        for frame in self.frames.feed(data):
            if sig is not None and sig.check(frame.raw, frame.msgid, frame.sysid, frame.compid, frame.version):
                continue                    # refused: counted by reason in sig.refused
            try:
                m = self.mav.decode(bytearray(frame.raw))
            except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on bad payloads
                self.bad += 1
                self.undecodable += 1
                continue
            if sig is not None and frame.signed:
                m._signed, m._link_id = True, frame.raw[-13]    # verified above (pymavlink has no key)
            msgs.append(m)
        if st.garbage_bytes + st.bad_crc + st.truncated > before:
            self.bad += 1
        return msgs

    def _admit(self, addr, now: float) -> None:
        if len(self.peers) >= self.max_peers:
            self.peers_refused += 1
            return
        self.peers[addr] = now
        self._reroute()

    def _expire(self, now: float) -> None:
        gone = [a for a, t in self.peers.items() if now - t > self.peer_timeout_s]
        if gone:
            for a in gone:
                del self.peers[a]
            self.peers_expired += len(gone)
            self._reroute()

    def _reroute(self) -> None:
        self.routes = (*self.remotes, *self.peers)

    def send(self, data: bytes, reply_to: Datagram | None = None) -> None:
        """To every route; and, answering a stranger's datagram, to it while its credit lasts."""
        sig = self.signing
        if sig is not None and sig.key is not None:
            data = sig.sign(data)
        for addr in self.routes:
            self._sendto(data, addr)
        if reply_to is not None and reply_to.credit is not None:
            n = len(data)
            if n > reply_to.credit:
                self.stranger_refused += 1
                return
            reply_to.credit -= n
            if self._sendto(data, reply_to.source):
                self.stranger_bytes_out += n

    def _sendto(self, data: bytes, addr) -> bool:
        try:
            self.sock.sendto(data, addr)
        except OSError:
            self.send_errors += 1
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        self.sock.close()
