"""Loopback links carrying MAVLink bytes between the autopilot and the plant.

One small interface, implemented by UdpLink, TcpLink and ZenohLink:

    link.send(data: bytes) -> bool          # False: nowhere to send yet (counted in stats.dropped)
    link.recv(timeout_s: float | None) -> bytes | None
                                            # None after timeout_s (0 = poll, None = wait forever)
    link.close(); with link: ...; link.stats (LinkStats: sent, received, bytes_sent, ...)
    link.wait_connected(timeout_s) -> bool  # a peer is known / connected / matched
    link.stream                             # True: a byte stream (TCP), else datagrams
    link.last_source                        # UDP: where the last datagram came from; else None
    link.describe                           # one line for logs: "udp 127.0.0.1:14600", ...

Datagram links (UDP, Zenoh) return one datagram/sample per recv (several MAVLink frames may be in
it); TcpLink returns whatever bytes arrived (feed them to a stream-mode FrameParser). recv waits on
wall time: that is I/O; the simulation itself advances in lockstep on simulated time. Both ends use
these classes: the autopilot connects (UDP to a fixed remote, TCP connecting, Zenoh connecting), the
plant listens (UDP with its peer chosen by the HIL protocol, TCP listening, Zenoh listening).

Loopback only: every address (and Zenoh endpoint) must be a loopback literal or "localhost";
anything else raises ValueError. Zenoh sessions never use the default config: peer mode, multicast
scouting off, explicit loopback listen endpoint on one side and connect endpoint on the other
(the connecting side explicitly listens nowhere, since a peer's default is to listen on all
interfaces).
"""
from __future__ import annotations

import ipaddress
import re
import select
import socket
import threading
import time
from typing import Any

__all__ = ["LinkStats", "UdpLink", "TcpLink", "ZenohLink", "check_loopback", "free_port"]

_POLLIN = select.POLLIN | select.POLLPRI
_POLLOUT = select.POLLOUT
_SEND_BLOCK_S = 1.0   # longest a send waits for socket buffer space before giving up


class LinkStats:
    """Per-link counters. `bytes` = bytes_sent + bytes_received."""

    __slots__ = ("sent", "received", "bytes_sent", "bytes_received", "dropped", "errors", "foreign")

    def __init__(self) -> None:
        self.sent = self.received = self.bytes_sent = self.bytes_received = 0
        self.dropped = self.errors = 0
        self.foreign = 0        # datagrams from another address than the paired one, dropped unread

    @property
    def bytes(self) -> int:
        return self.bytes_sent + self.bytes_received

    def as_dict(self) -> dict[str, int]:
        return {k: getattr(self, k) for k in self.__slots__}

    def __repr__(self) -> str:
        return "LinkStats(" + ", ".join(f"{k}={v}" for k, v in self.as_dict().items()) + ")"


def check_loopback(host: str) -> str:
    """The numeric loopback address for `host` ("localhost" -> 127.0.0.1); ValueError otherwise."""
    if not isinstance(host, str):
        raise ValueError(f"address must be a string, got {host!r}")
    h = host.strip()
    if h.startswith("[") and h.endswith("]"):
        h = h[1:-1]
    if h.lower() == "localhost":
        return "127.0.0.1"
    try:
        ip = ipaddress.ip_address(h)
    except ValueError:
        raise ValueError(f"{host!r} is not a loopback address: quav_wire links are loopback only "
                         "(use 127.0.0.1, ::1 or localhost)") from None
    if not ip.is_loopback:
        raise ValueError(f"{host!r} is not a loopback address: quav_wire links are loopback only")
    return str(ip)


def _addr(addr: Any, what: str) -> tuple[str, int]:
    try:
        host, port = addr
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (host, port) pair, got {addr!r}") from None
    port = int(port)
    if not 0 <= port <= 65535:
        raise ValueError(f"{what} port {port} out of range")
    return check_loopback(host), port


def _family(host: str) -> int:
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def free_port(kind: str = "udp") -> int:
    """A currently free loopback port (binds port 0 and releases it; for tests and tools)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM if kind == "udp" else socket.SOCK_STREAM)
    try:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
    finally:
        s.close()


class _Link:
    stats: LinkStats
    stream = False
    last_source = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # best effort; close() is the contract
        try:
            self.close()
        except Exception:
            pass


def _wait_writable(sock: socket.socket) -> bool:
    p = select.poll()
    p.register(sock.fileno(), _POLLOUT)
    return bool(p.poll(_SEND_BLOCK_S * 1000.0))


# --------------------------------------------------------------------------------------------
# UDP
# --------------------------------------------------------------------------------------------


def udp_socket(host: str, port: int, buffer_bytes: int) -> socket.socket:
    """A non-blocking UDP socket bound to (host, port), its buffers asked for `buffer_bytes` (the kernel
    caps them at net.core.[rw]mem_max; a refusal is not an error)."""
    sock = socket.socket(_family(host), socket.SOCK_DGRAM)
    try:
        for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
            try:
                sock.setsockopt(socket.SOL_SOCKET, opt, buffer_bytes)
            except OSError:
                pass
        sock.bind((host, port))
        sock.setblocking(False)
    except BaseException:
        sock.close()
        raise
    return sock


class UdpLink(_Link):
    """A UDP socket bound to a loopback `local` address.

    remote=None: replies go to the source of the last received datagram (PX4 `-u`): send() before
    the first datagram arrives returns False. remote=(host, port): always send there.
    follow_source=False (with remote=None): send() goes to ``peer``, which only the owner sets
    (the plant points it at the source of the autopilot's *valid* messages, so a stray datagram
    from elsewhere cannot steal the link). only_remote=True (with a fixed remote: the autopilot,
    whose plant's address it is given): recv() drops every datagram from another source address
    unread, counted in ``stats.foreign``, and waits on for the rest of its timeout. The socket is
    non-blocking (fileno() can go into a selector); recv(timeout) polls it. Socket buffers are
    asked for `buffer_bytes` (the kernel caps them at net.core.[rw]mem_max). `spin_s` > 0 makes
    recv busy-poll that long before sleeping in poll(); on this project's shared 2-vCPU machines
    spinning measured slower (it takes the core the peer needs), hence off by default.
    """

    def __init__(self, local: tuple[str, int] = ("127.0.0.1", 0),
                 remote: tuple[str, int] | None = None, *, buffer_bytes: int = 4 << 20,
                 spin_s: float = 0.0, follow_source: bool = True, only_remote: bool = False) -> None:
        self._sock = None
        self.spin_s = float(spin_s)
        lhost, lport = _addr(local, "local")
        self.remote = None if remote is None else _addr(remote, "remote")
        self.stats = LinkStats()
        sock = udp_socket(lhost, lport, buffer_bytes)
        self._sock = sock
        self._peer = self.remote
        self._reply_to_source = remote is None and follow_source
        if only_remote and self.remote is None:
            raise ValueError("only_remote needs a fixed remote address")
        self._only = self.remote if only_remote else None
        self._poll = select.poll()
        self._poll.register(sock.fileno(), _POLLIN)
        self.last_source: tuple | None = None

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()[:2]

    @property
    def peer(self) -> tuple | None:
        """Where send() goes: the fixed remote, the last datagram's source, or what the owner set."""
        return self._peer

    @peer.setter
    def peer(self, address: tuple | None) -> None:
        self._peer = address

    @property
    def describe(self) -> str:
        host, port = self.local_address
        return f"udp {host}:{port}"

    def fileno(self) -> int:
        return self._sock.fileno()

    def wait_connected(self, timeout_s: float | None = None) -> bool:
        """True once there is somewhere to send (immediately with a fixed remote). Does not
        consume datagrams: with remote=None it only reports whether one has been received."""
        return self._peer is not None

    def send(self, data: bytes) -> bool:
        peer = self._peer
        if peer is None:
            self.stats.dropped += 1
            return False
        try:
            self._sock.sendto(data, peer)
        except BlockingIOError:
            if not (_wait_writable(self._sock) and self._retry_send(data, peer)):
                self.stats.dropped += 1
                return False
        except OSError:  # e.g. ECONNREFUSED reported from an earlier ICMP
            self.stats.errors += 1
            return False
        st = self.stats
        st.sent += 1
        st.bytes_sent += len(data)
        return True

    def _retry_send(self, data: bytes, peer) -> bool:
        try:
            self._sock.sendto(data, peer)
            return True
        except OSError:
            return False

    def recv(self, timeout_s: float | None = None) -> bytes | None:
        sock = self._sock
        if sock is None:
            return None
        # spinning: look at once (the reply is often there by now), then busy-poll; not spinning:
        # poll first, since in lockstep the reply is rarely there yet and a failing non-blocking
        # recvfrom costs more (an exception) than a poll that finds data ready
        got = None
        if self.spin_s > 0.0 and timeout_s != 0.0:
            try:
                got = sock.recvfrom(65536)
            except OSError:
                got = self._spin(sock, self.spin_s if timeout_s is None else min(self.spin_s, timeout_s))
        if got is None:
            got = self._wait(sock, timeout_s)
            if got is None:
                return None
        data, src = got
        only = self._only
        if only is not None and (src[1] != only[1] or src[0] != only[0]):
            return self._recv_from_remote(timeout_s)
        if self._reply_to_source:
            self._peer = src
        self.last_source = src
        st = self.stats
        st.received += 1
        st.bytes_received += len(data)
        return data

    def _recv_from_remote(self, timeout_s: float | None) -> bytes | None:
        """recv() after a stranger's datagram: count it, then drop strangers until the remote's datagram
        or the end of the timeout (wall time: this is I/O, not control)."""
        sock, only, st = self._sock, self._only, self.stats
        st.foreign += 1
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            got = self._wait(sock, left)
            if got is None:
                return None
            data, src = got
            if src[1] == only[1] and src[0] == only[0]:
                break
            st.foreign += 1
        self.last_source = src
        st.received += 1
        st.bytes_received += len(data)
        return data

    def _wait(self, sock: socket.socket, timeout_s: float | None):
        """Sleep in poll() until a datagram or the timeout: (data, source) or None."""
        poll = self._poll.poll
        if timeout_s is None:
            ms = None
        else:
            deadline = time.monotonic() + timeout_s
            ms = timeout_s * 1000.0 if timeout_s > 0.0 else 0
        while True:
            try:
                if not poll(ms):
                    return None          # timed out (EINTR is retried inside poll)
                return sock.recvfrom(65536)
            except BlockingIOError:      # spurious readiness: wait for the rest of the time
                if ms is not None:
                    left = deadline - time.monotonic()
                    if left <= 0.0:
                        return None
                    ms = left * 1000.0
            except (OSError, ValueError):  # closed under us, or a socket error
                self.stats.errors += 1
                return None

    @staticmethod
    def _spin(sock: socket.socket, spin_s: float):
        """Busy-poll for up to spin_s: (data, source) or None."""
        recvfrom = sock.recvfrom
        pc = time.perf_counter
        end = pc() + spin_s
        while pc() < end:
            try:
                return recvfrom(65536)
            except BlockingIOError:
                continue
            except OSError:
                break
        return None

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()


# --------------------------------------------------------------------------------------------
# TCP (PX4 simulator protocol: the simulator listens on 4560, the autopilot connects and retries)
# --------------------------------------------------------------------------------------------


class TcpLink(_Link):
    """A MAVLink byte stream over loopback TCP (TCP_NODELAY).

    listen=True (simulator side): bind `address` and accept one connection, lazily (in recv, send
    or wait_connected); when the peer closes, the next one is accepted. listen=False (autopilot
    side): connect to `address`, retrying every `retry_interval_s` for up to `connect_timeout_s`
    (TimeoutError after that). recv returns whatever bytes arrived (frame boundaries are the
    parser's job); None on timeout or when the peer closed (then `peer_closed` is True).
    """

    stream = True

    def __init__(self, address: tuple[str, int] = ("127.0.0.1", 4560), *, listen: bool,
                 connect_timeout_s: float = 10.0, retry_interval_s: float = 0.0005,
                 buffer_bytes: int = 1 << 20) -> None:
        self._sock: socket.socket | None = None
        self._server: socket.socket | None = None
        self.stats = LinkStats()
        self.listen = listen
        self.peer_closed = False
        self._buffer_bytes = buffer_bytes
        self._closed = False
        host, port = _addr(address, "address")
        self._family = _family(host)
        if listen:
            srv = socket.socket(self._family, socket.SOCK_STREAM)
            try:
                srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                srv.bind((host, port))
                srv.listen(1)
                srv.setblocking(False)
            except BaseException:
                srv.close()
                raise
            self._server = srv
            self.address = srv.getsockname()[:2]
        else:
            self.address = (host, port)
            self._connect(connect_timeout_s, retry_interval_s)

    def _setup(self, sock: socket.socket) -> None:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
            try:
                sock.setsockopt(socket.SOL_SOCKET, opt, self._buffer_bytes)
            except OSError:
                pass
        sock.setblocking(False)
        self._sock = sock
        self._poll = select.poll()
        self._poll.register(sock.fileno(), _POLLIN)
        self.peer_closed = False

    def _connect(self, timeout_s: float, retry_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        last_err: OSError | None = None
        while True:
            sock = socket.socket(self._family, socket.SOCK_STREAM)
            sock.settimeout(max(0.05, min(1.0, timeout_s)))
            try:
                sock.connect(self.address)
            except OSError as e:
                sock.close()
                last_err = e
                if time.monotonic() >= deadline:
                    raise TimeoutError(f"no TCP server at {self.address} within {timeout_s} s "
                                       f"({last_err})") from None
                time.sleep(retry_s)
                continue
            self._setup(sock)
            return

    @property
    def local_address(self) -> tuple[str, int]:
        s = self._server if self._server is not None else self._sock
        return s.getsockname()[:2]

    @property
    def connected(self) -> bool:
        return self._sock is not None

    @property
    def describe(self) -> str:
        host, port = self.local_address if self.listen else self.address
        return f"tcp {host}:{port} ({'listening' if self.listen else 'connecting'})"

    def _try_accept(self, timeout_s: float | None) -> bool:
        srv = self._server
        if srv is None:
            return False
        if timeout_s is None or timeout_s > 0.0:
            p = select.poll()
            p.register(srv.fileno(), _POLLIN)
            p.poll(None if timeout_s is None else timeout_s * 1000.0)
        try:
            sock, _ = srv.accept()
        except (BlockingIOError, OSError):
            return False
        self._setup(sock)
        return True

    def wait_connected(self, timeout_s: float | None = None) -> bool:
        if self._sock is not None:
            return True
        return self._try_accept(timeout_s)

    def _drop_connection(self) -> None:
        sock, self._sock = self._sock, None
        self.peer_closed = True
        if sock is not None:
            sock.close()

    def send(self, data: bytes) -> bool:
        sock = self._sock
        if sock is None and not (self._server is not None and self._try_accept(0.0)):
            self.stats.dropped += 1
            return False
        sock = self._sock
        view = memoryview(data)
        total = len(view)
        sent = 0
        try:
            while sent < total:
                try:
                    sent += sock.send(view[sent:])
                except BlockingIOError:
                    if not _wait_writable(sock):
                        self.stats.dropped += 1
                        return False
        except OSError:  # peer reset / broken pipe
            self.stats.errors += 1
            self._drop_connection()
            return False
        st = self.stats
        st.sent += 1
        st.bytes_sent += total
        return True

    def recv(self, timeout_s: float | None = None) -> bytes | None:
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        if self._sock is None:
            if self._server is None or self._closed:
                return None
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not self._try_accept(left):
                return None
        sock = self._sock
        poll = self._poll.poll
        ms = None if timeout_s is None else max(0.0, deadline - time.monotonic()) * 1000.0
        while True:
            try:
                if not poll(ms):
                    return None
                data = sock.recv(65536)
            except BlockingIOError:
                if ms is not None:
                    left = deadline - time.monotonic()
                    if left <= 0.0:
                        return None
                    ms = left * 1000.0
                continue
            except (OSError, ValueError):
                self.stats.errors += 1
                self._drop_connection()
                return None
            if not data:  # orderly close by the peer
                self._drop_connection()
                return None
            st = self.stats
            st.received += 1
            st.bytes_received += len(data)
            return data

    def fileno(self) -> int:
        s = self._sock if self._sock is not None else self._server
        return -1 if s is None else s.fileno()

    def close(self) -> None:
        self._closed = True
        for name in ("_sock", "_server"):
            s = getattr(self, name, None)
            if s is not None:
                setattr(self, name, None)
                try:
                    s.close()
                except OSError:
                    pass


# --------------------------------------------------------------------------------------------
# Zenoh
# --------------------------------------------------------------------------------------------

_ENDPOINT_RE = re.compile(r"^(tcp|udp)/(\[[0-9A-Fa-f:.]+\]|[^:/\[\]]+):(\d{1,5})$")
_ROLES = {"plant": ("sensor", "actuator"), "autopilot": ("actuator", "sensor")}
_WATCHDOG_PERIOD_S = 0.002


def check_zenoh_endpoint(endpoint: str) -> str:
    """Validate a Zenoh locator "tcp/127.0.0.1:7447" (tcp or udp, loopback host); ValueError."""
    m = _ENDPOINT_RE.match(endpoint.strip()) if isinstance(endpoint, str) else None
    if m is None:
        raise ValueError(f"bad Zenoh endpoint {endpoint!r}: expected e.g. 'tcp/127.0.0.1:7447'")
    proto, host, port = m.groups()
    host = check_loopback(host)
    if not 0 < int(port) <= 65535:
        raise ValueError(f"bad port in Zenoh endpoint {endpoint!r}")
    return f"{proto}/[{host}]:{port}" if ":" in host else f"{proto}/{host}:{port}"


def zenoh_config(endpoint: str, listen: bool, low_latency: bool = False) -> Any:
    """The only Zenoh config this project uses: peer, no multicast scouting, one loopback endpoint.

    low_latency=True adds zenoh's LowLatency unicast transport (no batching; needs QoS off)."""
    import zenoh

    ep = check_zenoh_endpoint(endpoint)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    if low_latency:
        conf.insert_json5("transport/unicast/lowlatency", "true")
        conf.insert_json5("transport/unicast/qos/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", f'["{ep}"]')
        conf.insert_json5("connect/endpoints", "[]")
    else:
        conf.insert_json5("connect/endpoints", f'["{ep}"]')
        conf.insert_json5("listen/endpoints", "[]")   # a peer would otherwise listen on [::]:0
    return conf


class ZenohLink(_Link):
    """MAVLink datagrams as Zenoh samples on `<prefix>/<sysid>/hil/<direction>`.

    role "plant" publishes `.../hil/sensor` and subscribes `.../hil/actuator`; role "autopilot" the
    reverse. One side listens on `endpoint` (listen=True), the other connects to it (it retries, so
    start order does not matter). Publisher: express (no batching), congestion control BLOCK
    (lockstep must not lose a message). Subscriber: a FIFO channel. zenoh's FIFO has no timed
    receive, so recv(timeout) blocks in the FIFO's recv() while a watchdog thread (period 2 ms)
    pushes a session-local empty wake-up sample when the deadline passes; timeouts are therefore
    accurate to a few ms. Empty samples are never returned as data.

    low_latency (default True) selects zenoh's LowLatency unicast transport (no batching, QoS off;
    fine for sub-kB MAVLink datagrams): in benchmarks/bench_wire.py it cut the lockstep exchange
    time by roughly a quarter. Set it the same on both sides (a mismatch still connects).
    """

    def __init__(self, sysid: int, role: str, endpoint: str, listen: bool, *,
                 key_prefix: str = "quav", capacity: int = 4096, low_latency: bool = True,
                 spin_s: float = 0.0) -> None:
        self._session = None
        self.spin_s = float(spin_s)     # > 0: poll the FIFO this long before blocking (lockstep speed-up)
        if role not in _ROLES:
            raise ValueError(f"role must be 'plant' or 'autopilot', got {role!r}")
        if not 0 <= int(sysid) <= 255:
            raise ValueError("sysid must be 0..255")
        conf = zenoh_config(endpoint, listen, low_latency)
        import zenoh

        self._zenoh = zenoh
        pub_dir, sub_dir = _ROLES[role]
        self.role = role
        self.endpoint = endpoint
        self.pub_key = f"{key_prefix}/{int(sysid)}/hil/{pub_dir}"
        self.sub_key = f"{key_prefix}/{int(sysid)}/hil/{sub_dir}"
        self.stats = LinkStats()
        self._session = zenoh.open(conf)
        try:
            self._pub = self._session.declare_publisher(
                self.pub_key, express=True, congestion_control=zenoh.CongestionControl.BLOCK)
            self._sub = self._session.declare_subscriber(self.sub_key,
                                                         zenoh.handlers.FifoChannel(capacity))
        except BaseException:
            self._session.close()
            self._session = None
            raise
        self._put = self._pub.put
        self._deadline: float | None = None   # set while recv() blocks with a timeout
        self._woken = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._watchdog = threading.Thread(target=self._watch, name=f"zenoh-link-{role}-watchdog",
                                          daemon=True)
        self._watchdog.start()

    def _watch(self) -> None:
        wake = None
        local = self._zenoh.Locality.SESSION_LOCAL
        while not self._stop.wait(_WATCHDOG_PERIOD_S):
            d = self._deadline
            if d is None or self._woken or time.monotonic() < d:
                continue
            with self._lock:
                if self._session is None:
                    return
                self._woken = True
                try:
                    if wake is None:
                        wake = self._session.declare_publisher(self.sub_key,
                                                               allowed_destination=local)
                    wake.put(b"")
                except Exception:
                    pass

    @property
    def describe(self) -> str:
        return f"zenoh {self.endpoint} keys {self.pub_key} / {self.sub_key}"

    def wait_connected(self, timeout_s: float | None = None) -> bool:
        """True once a subscriber (the peer) matches our publisher."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            try:
                if self._pub.matching_status.matching:
                    return True
            except Exception:
                return False
            if deadline is not None and time.monotonic() >= deadline:
                return False
            time.sleep(0.002)

    def send(self, data: bytes) -> bool:
        if self._session is None:
            self.stats.dropped += 1
            return False
        try:
            self._put(data)
        except Exception:
            self.stats.errors += 1
            return False
        st = self.stats
        st.sent += 1
        st.bytes_sent += len(data)
        return True

    def recv(self, timeout_s: float | None = None) -> bytes | None:
        sub = self._sub if self._session is not None else None
        if sub is None:
            return None
        s = sub.try_recv()
        if s is None and self.spin_s > 0.0 and timeout_s != 0.0:
            end = time.perf_counter() + self.spin_s
            try_recv, pc = sub.try_recv, time.perf_counter
            while s is None and pc() < end:
                s = try_recv()
        if s is None:
            if timeout_s is not None and timeout_s <= 0.0:
                return None
            start = time.monotonic()
            while True:
                self._woken = False
                # timeout None: still wake every 0.5 s so Python signal handlers (Ctrl-C) run
                self._deadline = time.monotonic() + (0.5 if timeout_s is None else
                                                     max(0.0, start + timeout_s - time.monotonic()))
                try:
                    s = sub.recv()
                except Exception:
                    self._deadline = None
                    return None
                self._deadline = None
                data = s.payload.to_bytes()
                if data:
                    break
                if timeout_s is not None and time.monotonic() - start >= timeout_s:
                    return None
        else:
            data = s.payload.to_bytes()
            if not data:  # a stale wake-up sample
                return self.recv(timeout_s)
        st = self.stats
        st.received += 1
        st.bytes_received += len(data)
        return data

    def close(self) -> None:
        session = getattr(self, "_session", None)
        if session is None:
            return
        self._stop.set()
        with self._lock:
            self._session = None
        self._watchdog.join(timeout=1.0)
        for obj in (getattr(self, "_sub", None), getattr(self, "_pub", None)):
            try:
                obj.undeclare()
            except Exception:
                pass
        try:
            session.close()
        except Exception:
            pass
