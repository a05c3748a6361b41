"""`quav-plant` as a process, driven over loopback by a tiny scripted "autopilot" built on quav_wire.

Every test uses its own free ports; every process started here is stopped by PID and waited for.
Timing: wall clock is never asserted as a deadline; only "simulated time never ran ahead of wall
time × speed" (a lower bound on wall time) is checked.
"""
from __future__ import annotations

import json
import math
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from quav_telemetry import read_log
from quav_wire import Encoder, FrameParser
from quav_wire.codec import MSG_ID_HIL_SENSOR
from quav_wire.lifetime import parent_env
from quav_wire.transport import ZenohLink, free_port

ARMED, AUTO, LOCKSTEP = 128, 4, 1
HOVER_OMEGA = math.sqrt(0.65 * 9.81 / (4 * 3.13e-5))      # the paper's vehicle (S1)
HOVER_U = HOVER_OMEGA / 1000.0                           # omega_max = 1000 rad/s


def plant_command() -> list[str]:
    exe = Path(sys.executable).with_name("quav-plant")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "quav_sitl_plant.cli"]


@contextmanager
def plant_process(*args: str):
    """Start quav-plant; on exit make sure it is gone (SIGTERM, then SIGKILL) and reaped."""
    proc = subprocess.Popen(plant_command() + list(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, **parent_env()})     # gone with us, whatever happens
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        for f in (proc.stdout, proc.stderr):
            if f is not None:
                f.close()


def finish(proc, timeout=15.0) -> tuple[int, dict, str]:
    out, err = proc.communicate(timeout=timeout)
    lines = [ln for ln in out.splitlines() if ln.startswith("PLANT STATS ")]
    assert lines, f"no STATS line; stdout={out!r} stderr={err!r}"
    return proc.returncode, json.loads(lines[-1][len("PLANT STATS "):]), err


class ScriptedAutopilot:
    """Replies to every HIL_SENSOR with HIL_ACTUATOR_CONTROLS(time_usec echoed, LOCKSTEP flag).

    `mode_of(k)` and `u_of(k)` choose mode and command for sample k. Records every sensor time it
    saw, in arrival order, and checks lockstep: a sample newer than the one just answered never
    arrives before that answer was sent."""

    def __init__(self, send, recv, mode_of, u_of=lambda k: HOVER_U, dt_us=1000):
        self.send, self.recv = send, recv
        self.mode_of, self.u_of = mode_of, u_of
        self.dt_us = dt_us
        self.enc = Encoder(1, 1)
        self.parser = FrameParser()
        self.times: list[int] = []
        self.replied = -1          # last sample index answered
        self.violations: list[str] = []
        self.kicking = False
        self.stopped = False       # set from another thread to end run()

    def kick(self) -> None:
        """HEARTBEAT: tells a UDP plant where the autopilot is; repeated until sample 0 arrives."""
        self.kicking = True
        self.send(self.enc.heartbeat(2, 12, 0, 0, 3))

    def next_sample(self, timeout: float = 5.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not self.stopped:
            data = self.recv(0.1)
            if data is None:
                if self.kicking and not self.times:
                    self.kick()          # the plant may not be up yet: kick again (1 per 0.1 s)
                continue
            for f in self.parser.feed(data):
                if f.msgid == MSG_ID_HIL_SENSOR:
                    t = f.msg.time_usec
                    self.times.append(t)
                    k = t // self.dt_us
                    if k > self.replied + 1:
                        self.violations.append(f"sample {k} arrived before the reply to {k - 1}")
                    return k, t, data
        return None

    def reply(self, k: int, t: int) -> None:
        u = self.u_of(k)
        self.send(self.enc.hil_actuator_controls(t, [u] * 4 + [0.0] * 12, self.mode_of(k), LOCKSTEP))
        self.replied = max(self.replied, k)

    def run(self, n_replies: int, on_sample=None) -> None:
        """Answer samples until n_replies new samples were answered (or the plant stops)."""
        while self.replied + 1 < n_replies:
            got = self.next_sample()
            if got is None:
                return
            k, t, data = got
            if k <= self.replied:          # a re-sent sample 0: already answered
                continue
            if on_sample is not None:
                on_sample(k, t, data)
            self.reply(k, t)


def udp_pair(port: int):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))

    def send(data):
        sock.sendto(data, ("127.0.0.1", port))

    def recv(timeout):
        r, _, _ = select.select([sock], [], [], timeout)
        return sock.recv(65536) if r else None
    return sock, send, recv


def paper_modes(k: int) -> int:
    return ARMED if k < 100 else ARMED | AUTO        # armed while held, then start the mission


# ------------------------------------------------------------------------------------------------


def test_lockstep_held_start_release_and_hover(tmp_path):
    port = free_port("udp")
    out = tmp_path / "plant.mcap"
    u_of = lambda k: HOVER_U if k < 400 else HOVER_U * 1.1            # noqa: E731 — climb at the end
    with plant_process("--port", str(port), "--speed", "0", "--duration", "0.5", "--timeout", "5",
                       "--out", str(out), "--seed", "42") as proc:
        sock, send, recv = udp_pair(port)
        with sock:
            ap = ScriptedAutopilot(send, recv, paper_modes, u_of)
            resent = []
            quiet = []

            def on_sample(k, t, data):
                if k == 0:                       # answer late: the plant re-sends sample 0
                    end = time.monotonic() + 0.15
                    while time.monotonic() < end:
                        d = recv(0.02)
                        if d is not None:
                            resent.append(d)
                elif k in (50, 250, 450):        # dawdle: nothing may arrive before our reply
                    quiet.append(recv(0.02))

            time.sleep(0.05)
            ap.kick()
            ap.run(500, on_sample)
            # the plant stops itself at 0.5 s: the last sample (t = 0.5 s) needs no answer
            last = ap.next_sample(5.0)
        code, stats, err = finish(proc)
    assert code == 0, err
    assert last is not None and last[0] == 500
    assert not ap.violations
    assert quiet == [None, None, None]
    assert resent and all(d == resent[0] for d in resent)     # sample 0, byte for byte
    assert ap.times[0] == 0 and [t for t in ap.times if t > 0] == [k * 1000 for k in range(1, 501)]
    assert stats["status"] == "completed" and stats["steps"] == 500 and stats["sim_s"] == 0.5
    assert stats["received"]["replies"] == 500 and stats["release_s"] == pytest.approx(0.1)
    assert stats["sample0_resent"] >= 1
    assert all(v == 0 for k, v in stats["dropped"].items())
    assert stats["step_us"]["n"] == 500 and stats["step_us"]["p50"] > 0

    log = read_log(out)
    meta = log.metadata_json("plant")
    assert meta["scenario"] == "S1" and meta["seed"] == 42 and meta["lockstep"] is True
    assert meta["transport"] == "udp" and "--duration 0.5" in meta["command_line"]
    assert log.metadata_json("sensors")["seed"] == 42
    s = log.series("/plant/truth")
    t, p, v = s["t"], s["p"], s["v"]
    assert len(t) == 501 and t[0] == 0.0 and t[-1] == pytest.approx(0.5)
    held = t <= 0.1 + 1e-9
    assert (p[held] == (0.0, 0.0, -2.0)).all() and (v[held] == 0.0).all()      # held until release
    hover = (t > 0.1) & (t <= 0.4 + 1e-9)
    assert abs(p[hover] - (0.0, 0.0, -2.0)).max() < 1e-4                        # hover holds
    assert p[-1][2] < -2.005 and v[-1][2] < -0.1                                # 10 % more: climbs
    kinds = [m["kind"] for _, m in log.messages("/plant/events")]
    assert kinds[:1] == ["link_up"] and "release" in kinds and "armed" in kinds and "auto" in kinds
    rel = [tt for tt, m in log.messages("/plant/events") if m["kind"] == "release"][0]
    assert 0.1 <= rel <= 0.1001 and rel == log.metadata_json("plant.stats")["release_s"]    # the very step
    assert log.metadata_json("plant.stats")["steps"] == 500


def test_silence_timeout_before_the_first_message(tmp_path):
    port = free_port("udp")
    out = tmp_path / "plant.mcap"
    with plant_process("--port", str(port), "--timeout", "1", "--out", str(out)) as proc:
        code, stats, err = finish(proc)
    assert code == 3
    assert "no message from the autopilot for 1 s" in err and "HEARTBEAT" in err
    assert stats["status"] == "timeout" and stats["steps"] == 0
    log = read_log(out)
    assert [m["kind"] for _, m in log.messages("/plant/events")] == ["timeout"]


def test_rotors_pinned_at_full_speed_end_the_run_as_over_speed(tmp_path):
    """The plant judges over-speed on its own: every rotor at u = 1 (omega_max) from the release at
    0.1 s for more than 1 s ends the run at t = 1.101 s with exit 5 and the outcome named."""
    port = free_port("udp")
    out = tmp_path / "plant.mcap"
    with plant_process("--port", str(port), "--speed", "0", "--timeout", "5", "--out", str(out)) as proc:
        sock, send, recv = udp_pair(port)
        with sock:
            ap = ScriptedAutopilot(send, recv, paper_modes, lambda k: HOVER_U if k < 100 else 1.0)
            ap.kick()
            ap.run(3000)                           # the plant stops well before: run() returns
            code, stats, err = finish(proc)
    assert code == 5, err
    o = stats["outcome"]
    assert stats["status"] == "over-speed" and o["name"] == "over-speed" and o["exit_code"] == 5
    assert o["t_s"] == pytest.approx(1.102) and "rotor 1 pinned at 1000.0 rad/s" in o["message"]
    assert "over-speed: rotor 1 pinned" in err and stats["steps"] == 1102
    log = read_log(out)
    assert log.metadata_json("plant.stats")["outcome"] == o
    assert [m["kind"] for _, m in log.messages("/plant/events")][-1] == "outcome"


def test_silence_timeout_mid_run(tmp_path):
    port = free_port("udp")
    with plant_process("--port", str(port), "--timeout", "0.5", "--speed", "0", "--scenario", "ground",
                       "--out", str(tmp_path / "p.mcap")) as proc:
        sock, send, recv = udp_pair(port)
        with sock:
            ap = ScriptedAutopilot(send, recv, lambda k: 0)
            ap.kick()
            ap.run(20)                                   # then fall silent
            code, stats, err = finish(proc)
    assert code == 3
    assert "waiting for the reply to sample 20" in err
    assert stats["steps"] == 20 and stats["status"] == "timeout"


def test_sigterm_stops_cleanly_in_real_time(tmp_path):
    port = free_port("udp")
    out = tmp_path / "plant.mcap"
    with plant_process("--port", str(port), "--speed", "1", "--out", str(out), "--timeout", "5") as proc:
        sock, send, recv = udp_pair(port)
        with sock:
            ap = ScriptedAutopilot(send, recv, paper_modes)
            th = threading.Thread(target=ap.run, args=(10**9,), daemon=True)
            ap.kick()
            th.start()
            deadline = time.monotonic() + 10
            while ap.replied < 200 and time.monotonic() < deadline:
                time.sleep(0.01)
            proc.send_signal(signal.SIGTERM)
            code, stats, err = finish(proc)
            ap.stopped = True
            th.join(10)
    assert code == 0, err
    assert stats["status"] == "stopped" and stats["steps"] >= 200
    assert not ap.violations
    # paced to real time: simulated time never runs ahead of wall time (x speed 1)
    assert stats["real_time_factor"] <= 1.02
    log = read_log(out)                                     # complete, valid file
    assert log.series("/plant/truth")["t"][-1] == pytest.approx(stats["sim_s"])
    assert [m["kind"] for _, m in log.messages("/plant/events")][-1] == "stop"


def test_zenoh_transport(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port('tcp')}"
    with plant_process("--transport", "zenoh", "--zenoh-endpoint", ep, "--speed", "0", "--duration", "0.2",
                       "--timeout", "10", "--out", str(tmp_path / "p.mcap")) as proc:
        link = ZenohLink(1, "autopilot", ep, listen=False)
        try:
            ap = ScriptedAutopilot(link.send, link.recv, paper_modes)
            ap.run(200)
            last = ap.next_sample(5.0)
        finally:
            link.close()
        code, stats, err = finish(proc)
    assert code == 0, err
    assert last is not None and last[0] == 200 and not ap.violations
    assert stats["transport"] == "zenoh" and stats["steps"] == 200 and stats["received"]["replies"] == 200


def test_tcp_transport(tmp_path):
    port = free_port("tcp")
    with plant_process("--transport", "tcp", "--port", str(port), "--speed", "0", "--duration", "0.1",
                       "--out", "none") as proc:
        deadline = time.monotonic() + 10
        while True:
            try:
                sock = socket.create_connection(("127.0.0.1", port), timeout=1)
                break
            except OSError:
                assert time.monotonic() < deadline, "plant never listened"
                time.sleep(0.05)
        with sock:
            parser = FrameParser(stream=True)
            pending: list = []

            def recv(timeout):
                r, _, _ = select.select([sock], [], [], timeout)
                return sock.recv(65536) if r else None
            ap = ScriptedAutopilot(sock.sendall, recv, paper_modes)
            ap.parser = parser
            ap.run(100)
            last = ap.next_sample(5.0)
        code, stats, err = finish(proc)
    assert code == 0, err
    assert last is not None and last[0] == 100 and stats["steps"] == 100 and not ap.violations


@pytest.mark.serial
def test_free_running_measures_jitter(tmp_path):
    port = free_port("udp")
    out = tmp_path / "plant.mcap"
    with plant_process("--port", str(port), "--no-lockstep", "--duration", "1.2", "--timeout", "5",
                       "--out", str(out)) as proc:
        sock, send, recv = udp_pair(port)
        with sock:
            enc, parser = Encoder(1, 1), FrameParser()
            send(enc.heartbeat(2, 12, 0, 0, 3))
            replies = 0
            while proc.poll() is None:
                data = recv(0.1)
                if data is None:
                    send(enc.heartbeat(2, 12, 0, 0, 3))
                    continue
                for f in parser.feed(data):
                    if f.msgid == MSG_ID_HIL_SENSOR:
                        send(enc.hil_actuator_controls(f.msg.time_usec, [HOVER_U] * 4, ARMED | AUTO, 0))
                        replies += 1
        code, stats, err = finish(proc)
    assert code == 0, err
    assert stats["lockstep"] is False and stats["steps"] == 1200 and replies > 0
    j = stats["jitter"]
    assert j["nominal_us"] == 1000.0 and j["period_us"]["n"] == 1200
    assert j["period_us"]["mean"] > 0 and j["period_us"]["p99"] >= j["period_us"]["p50"]
    assert stats["real_time_factor"] <= 1.02
    log = read_log(out)
    timing = log.series("/plant/timing")
    assert len(timing["t"]) >= 1 and (timing["period_mean_us"] > 0).all()
    assert "jitter" in log.metadata_json("plant.timing")
    assert not log.metadata_json("plant")["lockstep"]


def test_port_in_use_is_a_clear_error(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        with plant_process("--port", str(port), "--out", "none") as proc:
            out, err = proc.communicate(timeout=15)
    assert proc.returncode == 2
    assert f"127.0.0.1:{port}" in err and "in use" in err


def _log_content(path) -> tuple[list, dict]:
    """Every message (topic, log time, payload) and the metadata, minus where the run listened (its
    own port, so two runs need no shared port) - the rest must repeat to the byte."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        msgs = [(ch.topic, m.log_time, m.sequence, bytes(m.data))
                for _, ch, m in reader.iter_messages(log_time_order=False)]
    with open(path, "rb") as f:
        meta = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    for key in ("port", "command_line"):
        assert key in meta["plant"]
        del meta["plant"][key]
    return msgs, meta


def test_lockstep_log_is_reproducible(tmp_path):
    """Same configuration and seed, lockstep: the same plant.mcap, message for message and byte for byte
    (noise on); only the port each run listened on differs."""
    cfg = tmp_path / "sensors.toml"
    cfg.write_text("[imu]\naccel_noise = 0.05\ngyro_noise = 0.01\n[gps]\npos_noise_m = 0.5\n")
    logs = []
    for k in range(2):
        port = free_port("udp")
        out = tmp_path / f"plant{k}.mcap"
        with plant_process("--port", str(port), "--speed", "0", "--duration", "0.3", "--seed", "9",
                           "--config", str(cfg), "--out", str(out), "--scenario", "S4") as proc:
            sock, send, recv = udp_pair(port)
            with sock:
                ap = ScriptedAutopilot(send, recv, paper_modes)
                ap.kick()
                ap.run(300)
            code, stats, err = finish(proc)
        assert code == 0, err
        logs.append(_log_content(out))
    (msgs0, meta0), (msgs1, meta1) = logs
    assert len(msgs0) > 300 and msgs0 == msgs1
    assert meta0 == meta1


def _gone(pid: int) -> bool:
    """Exited (no such process, or a zombie nobody reaps)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            return any(line.startswith("State:") and "Z" in line.split()[1] for line in f)
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_plant_started_by_a_tool_ends_when_the_tool_dies(tmp_path):
    """gcs_tools.sitl.Process gives its children QUAV_PARENT_PID: killed with SIGKILL (no chance to stop
    them), the tool still takes its plant with it. (A crashed test once left six SITL pairs running.)"""
    import textwrap

    port = free_port("udp")
    script = textwrap.dedent(f"""
        import time
        from pathlib import Path
        from gcs_tools.sitl import Process, _bin
        p = Process("plant", _bin("quav-plant") + ["--port", "{port}", "--out", "none", "--timeout", "600"],
                    Path({str(tmp_path)!r}) / "plant.log")
        print(p.pid, flush=True)
        time.sleep(600)
    """)
    tool = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    child = None
    try:
        child = int(tool.stdout.readline())
        # until the plant says it waits for the autopilot, its SIGTERM handler may not be installed yet
        # (a loaded host takes seconds to import it): a kill before then would be a default death
        log = tmp_path / "plant.log"
        end = time.monotonic() + 60.0
        while "waiting for the autopilot" not in (log.read_text() if log.exists() else "") and \
                time.monotonic() < end and not _gone(child):
            time.sleep(0.05)
        assert not _gone(child), log.read_text()
        os.kill(tool.pid, signal.SIGKILL)
        tool.wait(10)
        end = time.monotonic() + 10.0
        while not _gone(child) and time.monotonic() < end:
            time.sleep(0.05)
        assert _gone(child), "the plant outlived the tool that started it"
        assert "signal 15" in (tmp_path / "plant.log").read_text()       # a normal stop, on SIGTERM
    finally:
        if tool.poll() is None:
            tool.kill()
            tool.wait(10)
        if child is not None and not _gone(child):
            os.kill(child, signal.SIGKILL)


@pytest.mark.parametrize("tool", ["quav_sitl_plant", "quav_autopilot"])
def test_a_stop_while_starting_up_is_a_normal_stop(tmp_path, tool):
    """A SIGTERM that arrives while the CLI is still importing and opening its links (seconds on a loaded
    host; a fast ground tool's stop once landed there) is a normal stop once the run loop is up: exit 0,
    the STATS line. Before, it killed the process (exit -15, no STATS)."""
    import textwrap
    args = {"quav_sitl_plant": ["--port", str(free_port("udp")), "--out", "none", "--timeout", "60"],
            "quav_autopilot": ["--plant-port", str(free_port("udp")), "--gcs-port", "0",
                               "--out", str(tmp_path / "autopilot.mcap"), "--silence-timeout", "60"]}[tool]
    script = textwrap.dedent(f"""
        import os, signal, sys
        from quav_wire.lifetime import catch_stop_signals
        catch_stop_signals()                         # what the CLI's first line does
        os.kill(os.getpid(), signal.SIGTERM)         # the stop, before anything else is imported
        from {tool}.cli import main
        sys.exit(main({args!r}))
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "STATS" in out
