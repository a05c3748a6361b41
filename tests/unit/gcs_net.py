"""The vehicle's GCS side on loopback for the tests (test_untrusted_input.py, test_signing_link.py): a
GcsLink behind a real GcsEndpoint, served by the runner's _service_gcs on simulated time (4 ms ticks),
and GCS sockets around it that keep what reaches them. Nothing reads a clock."""
from __future__ import annotations

import dataclasses
import socket
import types

from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.gcs_endpoint import GcsEndpoint
from quav_autopilot.link.gcs import GcsLink
from quav_autopilot.runner import _service_gcs
from quav_autopilot.runtime.supervisor import Supervisor, SupervisorConfig
from quav_autopilot.vehicle import Vehicle
from quav_wire.transport import free_port

TICK_S = 0.004      # the runner's GCS period (app.GCS_PERIOD_US)


class GcsNet:
    """A vehicle hovering still 2 m up. remotes: how many configured remotes (sockets "remote<port>");
    signing: a quav_wire.signing.LinkSigning for the endpoint, and for the link's SETUP_SIGNING unless
    setup is False (quav-autopilot --no-signing-setup)."""

    def __init__(self, remotes: int = 0, signing=None, setup: bool = True):
        self.sup = Supervisor(SupervisorConfig(), lambda items, start, yaw: None)
        self.vehicle = Vehicle(self.sup)
        self.signing = signing
        self.link = GcsLink(self.vehicle, signing=signing if setup else None)
        self.state = VehicleState(0.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.sup.observe(self.state)
        self.vehicle.publish_state(self.state)
        self.socks: dict[str, socket.socket] = {}
        self.got: dict[str, list[bytes]] = {}
        self.remote_ports = [free_port("udp") for _ in range(remotes)]
        for p in self.remote_ports:
            self.sock(f"remote{p}", p)
        self.ep = GcsEndpoint(0, [("127.0.0.1", p) for p in self.remote_ports], own_sysid=1, signing=signing)
        self.ap = types.SimpleNamespace(gcs=self.link, loop_error=lambda *a: None)
        self.now = 0.0

    def sock(self, name: str, port: int = 0) -> socket.socket:
        """A GCS socket on loopback (`port` 0: any free one); what reaches it goes to got[name]."""
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", port))
        s.setblocking(False)
        self.socks[name] = s
        self.got[name] = []
        return s

    def raw(self, name: str, data: bytes) -> None:
        """A datagram from socket `name` to the vehicle."""
        self.socks[name].sendto(data, ("127.0.0.1", self.ep.port))

    def run(self, seconds: float) -> None:
        """`seconds` of vehicle time in GCS ticks: the state republished, the GCS side served, the sockets read."""
        for _ in range(int(round(seconds / TICK_S))):
            self.now += TICK_S
            self.vehicle.publish_state(dataclasses.replace(self.state, t=self.now))
            _service_gcs(self.ap, self.ep, self.now)
            self.drain()

    def drain(self) -> None:
        for name, s in self.socks.items():
            while True:
                try:
                    self.got[name].append(s.recv(65536))
                except BlockingIOError:
                    break

    def close(self) -> None:
        self.ep.close()
        for s in self.socks.values():
            s.close()
