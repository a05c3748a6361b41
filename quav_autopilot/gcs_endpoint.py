"""The GCS UDP endpoint: one socket bound on loopback, telemetry sent to every configured remote, and
replies taken from whoever writes to us. Malformed datagrams are counted, never raised."""
from __future__ import annotations

import os
import socket

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from quav_wire.codec import pymavlink_crc_table  # noqa: E402
from quav_wire.framing import FrameParser  # noqa: E402
from quav_wire.transport import check_loopback  # noqa: E402


class GcsEndpoint:
    def __init__(self, local_port: int, remotes, host: str = "127.0.0.1"):
        check_loopback(host)
        for h, _ in remotes:
            check_loopback(h)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, local_port))
        self.sock.setblocking(False)
        self.remotes = list(remotes)
        self.peers: set[tuple[str, int]] = set()   # GCSs that wrote to us (answered too)
        self.mav = mavlink.MAVLink(None)
        # Frames are split per datagram by quav_wire (CRC-checked against every common message), so a
        # garbage datagram can never swallow the next one; pymavlink decodes the frames that pass.
        self.frames = FrameParser(decode=False, extra_messages=pymavlink_crc_table(), pass_unknown=False)
        self.sent = self.received = self.send_errors = self.bad = 0

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def poll(self, limit: int = 64) -> list:
        """Messages received since the last poll (never blocks)."""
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
            self.peers.add(addr)
            before = self.frames.stats.garbage_bytes + self.frames.stats.bad_crc + self.frames.stats.truncated
            for frame in self.frames.feed(data):
                try:
                    out.append(self.mav.decode(bytearray(frame.raw)))
                except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on bad payloads
                    self.bad += 1
            if self.frames.stats.garbage_bytes + self.frames.stats.bad_crc + self.frames.stats.truncated > before:
                self.bad += 1
        return out

    def send(self, data: bytes) -> None:
        for addr in {*self.remotes, *self.peers}:
            try:
                self.sock.sendto(data, addr)
                self.sent += 1
            except OSError:
                self.send_errors += 1

    def close(self) -> None:
        self.sock.close()
