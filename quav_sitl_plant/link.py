"""The plant's transports: one small interface over UDP, Zenoh and TCP.

    link.recv(timeout_s) -> bytes | None   # one datagram / sample / stream chunk; None on timeout
    link.source                            # where the last datagram came from (UDP), else None
    link.send(data, peer) -> bool          # UDP: to `peer` (None: nowhere yet -> False); others ignore it
    link.close()

Ports (instance N; every one overridable):
  udp    the plant binds 127.0.0.1:(14600 + N); replies go to the address the autopilot's valid
         datagrams came from (learned by HilLink from its HEARTBEAT / HIL_ACTUATOR_CONTROLS, so a
         stray datagram from elsewhere cannot steal the link).
  zenoh  quav_wire.ZenohLink role "plant", listening on tcp/127.0.0.1:(7447 + N), keys
         quav/<sysid>/hil/sensor (published) and quav/<sysid>/hil/actuator (subscribed);
         peer mode, multicast scouting off.
  tcp    PX4's default: the simulator listens on 127.0.0.1:(4560 + N), the autopilot connects.

UDP is a plain socket here rather than quav_wire.UdpLink because UdpLink re-targets its replies to
the source of *every* datagram (garbage included) and cannot send to a chosen address.
"""
from __future__ import annotations

import select
import time

from quav_wire.transport import LinkStats, TcpLink, ZenohLink, check_loopback, check_zenoh_endpoint, udp_socket

__all__ = ["UDP_BASE_PORT", "ZENOH_BASE_PORT", "TCP_BASE_PORT", "PlantUdp", "PlantZenoh", "PlantTcp",
           "open_link", "default_port", "default_zenoh_endpoint"]

UDP_BASE_PORT = 14600
ZENOH_BASE_PORT = 7447
TCP_BASE_PORT = 4560


def default_port(transport: str, instance: int) -> int:
    return (UDP_BASE_PORT if transport == "udp" else TCP_BASE_PORT) + instance


def default_zenoh_endpoint(instance: int) -> str:
    return f"tcp/127.0.0.1:{ZENOH_BASE_PORT + instance}"


class PlantUdp:
    """Non-blocking loopback UDP socket bound to (host, port)."""

    kind = "udp"
    stream = False

    def __init__(self, host: str = "127.0.0.1", port: int = UDP_BASE_PORT, buffer_bytes: int = 1 << 20):
        host = check_loopback(host)
        self.stats = LinkStats()
        self.source = None
        sock = udp_socket(host, port, buffer_bytes)
        self._sock = sock
        self._recvfrom = sock.recvfrom
        self._sendto = sock.sendto
        self._poll = select.poll()
        self._poll.register(sock.fileno(), select.POLLIN)
        self.address = sock.getsockname()[:2]
        self.describe = f"udp {self.address[0]}:{self.address[1]}"

    spin_s = 0.0     # > 0: poll the socket this long before sleeping in poll() (lockstep speed-up)

    def recv(self, timeout_s: float | None = 0.0):
        try:
            data, src = self._recvfrom(65536)
        except BlockingIOError:
            if timeout_s is not None and timeout_s <= 0.0:
                return None
            got = self._spin() if self.spin_s > 0.0 else None
            if got is None:
                got = self._wait(timeout_s)
                if got is None:
                    return None
            data, src = got
        except OSError:  # e.g. ECONNREFUSED from an ICMP after a send to a closed port
            self.stats.errors += 1
            return None
        self.source = src
        st = self.stats
        st.received += 1
        st.bytes_received += len(data)
        return data

    def _spin(self):
        """Busy-poll for up to spin_s; (data, source) or None."""
        end = time.perf_counter() + self.spin_s
        recvfrom, pc = self._recvfrom, time.perf_counter
        while pc() < end:
            try:
                return recvfrom(65536)
            except BlockingIOError:
                continue
            except OSError:
                return None
        return None

    def _wait(self, timeout_s: float | None):
        """Sleep in poll() until a datagram or the timeout; (data, source) or None."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0.0:
                return None
            if not self._poll.poll(None if left is None else left * 1000.0):
                continue
            try:
                return self._recvfrom(65536)
            except BlockingIOError:
                continue
            except OSError:
                self.stats.errors += 1
                return None

    def send(self, data: bytes, peer) -> bool:
        if peer is None:
            self.stats.dropped += 1
            return False
        try:
            self._sendto(data, peer)
        except OSError:
            self.stats.errors += 1
            return False
        st = self.stats
        st.sent += 1
        st.bytes_sent += len(data)
        return True

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()


class PlantZenoh:
    """quav_wire.ZenohLink, role plant, listening on `endpoint`."""

    kind = "zenoh"
    stream = False
    source = None

    def __init__(self, sysid: int, endpoint: str, spin_s: float = 0.0):
        self._link = ZenohLink(sysid, "plant", endpoint, listen=True, spin_s=spin_s)
        self.stats = self._link.stats
        self.recv = self._link.recv
        self._put = self._link.send
        self.describe = f"zenoh {endpoint} keys {self._link.pub_key} / {self._link.sub_key}"

    def send(self, data: bytes, peer=None) -> bool:
        return self._put(data)

    def close(self) -> None:
        self._link.close()


class PlantTcp:
    """quav_wire.TcpLink listening (the PX4 simulator role); a byte stream."""

    kind = "tcp"
    stream = True
    source = None

    def __init__(self, host: str, port: int):
        self._link = TcpLink((host, port), listen=True)
        self.stats = self._link.stats
        self.recv = self._link.recv
        self._send = self._link.send
        a = self._link.local_address
        self.describe = f"tcp {a[0]}:{a[1]} (listening)"

    def send(self, data: bytes, peer=None) -> bool:
        return self._send(data)

    def close(self) -> None:
        self._link.close()


def open_link(transport: str, *, sysid: int, instance: int = 0, port: int | None = None,
              zenoh_endpoint: str | None = None, host: str = "127.0.0.1", spin_s: float = 0.0):
    """The plant's link for `transport` ("udp", "zenoh", "tcp"); OSError / ValueError on failure.
    spin_s (UDP and Zenoh): busy-poll this long before sleeping. Waking a sleeping process costs the sender tens
    of microseconds per datagram here; in lockstep the reply comes within that, so spinning doubles the
    real-time factor on an otherwise idle machine (and costs a core while it spins)."""
    if transport == "udp":
        link = PlantUdp(host, default_port("udp", instance) if port is None else port)
        link.spin_s = spin_s
        return link
    if transport == "tcp":
        return PlantTcp(host, default_port("tcp", instance) if port is None else port)
    if transport == "zenoh":
        ep = check_zenoh_endpoint(zenoh_endpoint or default_zenoh_endpoint(instance))
        return PlantZenoh(sysid, ep, spin_s)
    raise ValueError(f"unknown transport {transport!r} (udp, zenoh, tcp)")
