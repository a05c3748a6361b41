"""The GCS UDP endpoint: one socket bound on loopback, telemetry sent to every configured remote, and
replies taken from whoever writes to us. Malformed datagrams are counted, never raised."""
from __future__ import annotations

import os
import socket

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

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
        self.mav.robust_parsing = True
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
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on garbage
                self.bad += 1
                continue
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.bad += 1
                else:
                    out.append(m)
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
