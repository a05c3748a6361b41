"""The plant's end of the simulator link: which quav_wire transport, on which loopback port.

``open_link`` returns a quav_wire link (see quav_wire/transport.py for the interface: send(data),
recv(timeout_s), last_source, stream, describe, stats, close()), set up for the simulator's role:

  udp    UdpLink bound to 127.0.0.1:(14600 + N) for instance N, with follow_source=False: its
         peer is set by the runner to the address HilLink learned from the autopilot's valid
         HEARTBEAT / HIL_ACTUATOR_CONTROLS, so a stray datagram from elsewhere cannot steal the link.
  zenoh  ZenohLink role "plant", listening on tcp/127.0.0.1:(7447 + N), keys
         quav/<sysid>/hil/sensor (published) and quav/<sysid>/hil/actuator (subscribed);
         peer mode, multicast scouting off.
  tcp    PX4's default: TcpLink listening on 127.0.0.1:(4560 + N), the autopilot connects.

Every port is overridable.
"""
from __future__ import annotations

from quav_wire.transport import TcpLink, UdpLink, ZenohLink, check_zenoh_endpoint

__all__ = ["UDP_BASE_PORT", "ZENOH_BASE_PORT", "TCP_BASE_PORT", "open_link", "default_port",
           "default_zenoh_endpoint"]

UDP_BASE_PORT = 14600
ZENOH_BASE_PORT = 7447
TCP_BASE_PORT = 4560
_UDP_BUFFER_BYTES = 1 << 20


def default_port(transport: str, instance: int) -> int:
    return (UDP_BASE_PORT if transport == "udp" else TCP_BASE_PORT) + instance


def default_zenoh_endpoint(instance: int) -> str:
    return f"tcp/127.0.0.1:{ZENOH_BASE_PORT + instance}"


def open_link(transport: str, *, sysid: int, instance: int = 0, port: int | None = None,
              zenoh_endpoint: str | None = None, host: str = "127.0.0.1", spin_s: float = 0.0):
    """The plant's link for `transport` ("udp", "zenoh", "tcp"); OSError / ValueError on failure.
    spin_s (UDP and Zenoh): busy-poll this long before sleeping. Waking a sleeping process costs the sender tens
    of microseconds per datagram here; in lockstep the reply comes within that, so spinning doubles the
    real-time factor on an otherwise idle machine (and costs a core while it spins)."""
    if transport == "udp":
        local = (host, default_port("udp", instance) if port is None else port)
        return UdpLink(local, None, follow_source=False, buffer_bytes=_UDP_BUFFER_BYTES, spin_s=spin_s)
    if transport == "tcp":
        return TcpLink((host, default_port("tcp", instance) if port is None else port), listen=True)
    if transport == "zenoh":
        ep = check_zenoh_endpoint(zenoh_endpoint or default_zenoh_endpoint(instance))
        return ZenohLink(sysid, "plant", ep, listen=True, spin_s=spin_s)
    raise ValueError(f"unknown transport {transport!r} (udp, zenoh, tcp)")
