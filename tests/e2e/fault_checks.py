"""What each fault kind must do, read from the plant's own log (plant.mcap): one check per kind, shared by
the timeline, Zenoh and MAVLink flights of test_fault_injection.py.

A fault acts on the plant steps that begin in [t_on, t_off) (t_on, t_off: its /plant/faults events); a
logged row at t is the state after the step that ended at t, so its rows are those with t in
(t_on, t_off]. Each check gets the log's series (`Plant`) and one fault's window and parameters and
asserts its effect there; `check_gone` asserts that nothing acts outside the windows.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from quav_sitl_plant.faults.catalogue import KINDS
from quav_telemetry import read_log

EPS = 1e-9
SENSOR_PERIOD_S = {"accel": 0.001, "gyro": 0.001, "odometry": 0.001, "mag": 0.01, "baro": 0.02, "gps": 0.1}


@dataclass
class Window:
    id: str
    kind: str
    target: str
    params: dict
    t_on: float
    t_off: float          # the step it stopped at (the log's end when it never did)
    end_event: dict | None


class Plant:
    """The series of plant.mcap the checks read."""

    def __init__(self, path):
        log = self.log = read_log(path)
        meta = log.metadata_json("plant")
        veh = meta["vehicle"]
        self.dt = meta["dt_s"]
        self.c_t, self.mass0, self.omega_max = veh["c_t"], veh["mass"], veh["omega_max"]
        self.capacity_mah, self.cells = veh["battery"]["capacity_mah"], veh["battery"]["cells"]
        w = log.series("/plant/wrench")
        self.wt = np.asarray(w["t"])
        self.rotors, self.commanded = np.asarray(w["rotors"]), np.asarray(w["commanded"])
        self.deficit = np.asarray(w["deficit_thrust"])
        self.f_ext, self.tau_ext = np.asarray(w["f_ext"]), np.asarray(w["tau_ext"])
        self.mass = np.asarray(w["mass"])
        b = log.series("/plant/battery")
        self.bt = np.asarray(b["t"])
        self.used, self.charge = np.asarray(b["used_mah"]), np.asarray(b["charge"])
        self.current, self.live_cells = np.asarray(b["current_a"]), np.asarray(b["live_cells"])
        self.sensors: dict[str, list] = {}
        for topic in log.channels:
            if topic.startswith("/plant/sensor_faults/"):
                s = log.series(topic)
                self.sensors[topic.rsplit("/", 1)[1]] = [
                    (float(t), clean, sent, bool(fresh), int(fix), int(sats))
                    for t, clean, sent, fresh, fix, sats in zip(s["t"], s["clean"], s["sent"], s["fresh"],
                                                                 s["fix_type"], s["satellites"])]
        self.events = [m for _, m in log.messages("/plant/faults")]
        self.t_end = float(self.wt[-1])

    def windows(self) -> list[Window]:
        """Every fault's window, in the order they were injected (an id may come again once it ended)."""
        out: list[Window] = []
        acting: dict[str, Window] = {}
        for e in self.events:
            if e["event"] == "injected":
                assert e["id"] not in acting, e
                w = acting[e["id"]] = Window(e["id"], e["kind"], e["target"], e["params"], e["t"], self.t_end, None)
                out.append(w)
            elif e["event"] in ("expired", "cleared"):
                w = acting.pop(e["id"])
                w.t_off, w.end_event = e["t"], e
        return out

    def windows_by_id(self) -> dict[str, Window]:
        ws = self.windows()
        by_id = {w.id: w for w in ws}
        assert len(by_id) == len(ws), "an id came twice"
        return by_id

    def rows(self, t, w: Window):
        return (t > w.t_on + EPS) & (t <= w.t_off + EPS)

    def sensor_rows(self, w: Window):
        rows = [r for r in self.sensors.get(w.target, []) if w.t_on + EPS < r[0] <= w.t_off + EPS]
        assert rows, f"{w.id}: no {w.target} sample in its window ({w.t_on}, {w.t_off}]"
        first = rows[0][0]
        # the first sample after the onset is faulted (a rate of its own: within one period of it)
        assert first - w.t_on <= SENSOR_PERIOD_S[w.target] + EPS, (w.id, first, w.t_on)
        return rows


# ------------------------------------------------------------------ rotors and wrenches

def _wrench_rows(p: Plant, w: Window, at_least: int = 2):
    on = p.rows(p.wt, w)
    assert on.sum() >= at_least, f"{w.id}: {on.sum()} /plant/wrench rows in its window"
    return on


def check_rotor_loss(p, w):
    on = _wrench_rows(p, w)
    i = int(w.target[-1]) - 1
    expect = w.params["loss"] * p.c_t * p.rotors[on, i] ** 2
    assert p.deficit[on] == pytest.approx(expect, rel=1e-6, abs=1e-9) and (p.deficit[on] > 0.05).all(), w.id


def check_rotor_off(p, w):
    on = _wrench_rows(p, w)
    i = int(w.target[-1]) - 1
    assert (p.rotors[on, i] == 0.0).all() and (p.commanded[on, i] > 100.0).all(), w.id


def check_rotor_stuck(p, w):
    on = _wrench_rows(p, w)
    i = int(w.target[-1]) - 1
    s = p.rotors[on, i]
    if w.params.get("speed_frac") is not None:
        assert s == pytest.approx(w.params["speed_frac"] * p.omega_max, abs=1e-9), w.id
    # the speed it had at the onset, held while the command moves
    assert (s == s[0]).all() and s[0] > 100.0 and (p.commanded[on, i] != s[0]).any(), w.id
    at_onset = np.abs(p.wt - w.t_on) < EPS
    if w.params.get("speed_frac") is None and at_onset.any():
        assert s[0] == p.rotors[at_onset, i][0], w.id


def check_rotor_max_speed(p, w):
    on = _wrench_rows(p, w)
    i = int(w.target[-1]) - 1
    cap = w.params["frac"] * p.omega_max
    assert p.rotors[on, i] == pytest.approx(np.minimum(p.commanded[on, i], cap), abs=1e-9), w.id
    assert (p.commanded[on, i] > cap).any(), f"{w.id}: the cap never bit"


def check_motor_lag(p, w):
    on = _wrench_rows(p, w)
    i = int(w.target[-1]) - 1
    lag = np.abs(p.rotors[on, i] - p.commanded[on, i])
    others = [j for j in range(4) if j != i]
    # the faulted motor trails its command, the others follow theirs exactly (the vehicle has no lag)
    assert (lag > 1e-6).mean() > 0.8 and (p.rotors[on][:, others] == p.commanded[on][:, others]).all(), w.id


def check_wrench_step(p, w):
    on = _wrench_rows(p, w)
    assert p.f_ext[on] == pytest.approx(np.tile(w.params["force_world"], (on.sum(), 1)), abs=1e-9), w.id
    assert p.tau_ext[on] == pytest.approx(np.tile(w.params["torque_body"], (on.sum(), 1)), abs=1e-9), w.id


def _scale(p, w, on):
    return p.wt[on] - p.dt - w.t_on            # the time since the onset at the start of the row's step


def check_wrench_ramp(p, w):
    on = _wrench_rows(p, w)
    k = np.minimum(_scale(p, w, on) / w.params["ramp_s"], 1.0)[:, None]
    assert p.f_ext[on] == pytest.approx(k * np.asarray(w.params["force_world"]), abs=1e-9), w.id
    assert p.tau_ext[on] == pytest.approx(k * np.asarray(w.params["torque_body"]), abs=1e-9), w.id
    assert k.min() < 0.5 < k.max(), w.id


def check_wrench_sine(p, w):
    on = _wrench_rows(p, w)
    pr = w.params
    k = np.sin(2 * math.pi * pr["freq_hz"] * _scale(p, w, on) + math.radians(pr.get("phase_deg", 0.0)))[:, None]
    assert p.f_ext[on] == pytest.approx(k * np.asarray(pr["force_world"]), abs=1e-9), w.id
    assert p.tau_ext[on] == pytest.approx(k * np.asarray(pr["torque_body"]), abs=1e-9), w.id
    assert k.min() < -0.5 and k.max() > 0.5, w.id


def check_wind(p, w):
    on = _wrench_rows(p, w, 10)
    mean = np.asarray(w.params["mean_ned"])
    axis = int(np.argmax(np.abs(mean)))
    f = p.f_ext[on, axis] * np.sign(mean[axis])
    # drag on the airspeed pushes along the wind, and gusts make it vary
    assert f.mean() > 0.1 and f.std() > 1e-3 and (p.tau_ext[on] == 0.0).all(), w.id


def check_payload(p, w):
    on = _wrench_rows(p, w)
    pr = w.params
    assert p.mass[on] == pytest.approx(p.mass0 + pr["mass_kg"], abs=1e-12), w.id
    # its weight's lever about the centre of mass: (m r) x g_body, about m r_x g about -y when level
    lever = pr["mass_kg"] * np.asarray(pr["com_body"]) * 9.81
    if lever[0]:
        assert p.tau_ext[on, 1] == pytest.approx(-lever[0], rel=0.05), w.id


# ------------------------------------------------------------------ sensors

def _res(rows, w):
    r = np.asarray([s - c for _, c, s, *_ in rows])
    return r[:, :1] if w.target == "baro" else r


def check_sensor_off(p, w):
    rows = p.sensor_rows(w)
    assert not any(r[3] for r in rows), f"{w.id}: a {w.target} sample went out while off"


def check_sensor_stuck(p, w):
    rows = p.sensor_rows(w)
    first = rows[0][1]
    n = 1 if w.target == "baro" else 3
    assert all(r[3] and np.array_equal(r[2][:n], first[:n]) for r in rows), w.id
    assert len(rows) == 1 or any(not np.array_equal(r[1][:n], first[:n]) for r in rows), \
        f"{w.id}: the unit's clean value never moved, stuck is not seen"


def check_sensor_noise(p, w):
    rows = p.sensor_rows(w)
    r = _res(rows, w).ravel()
    s = w.params["sigma"]
    assert all(x[3] for x in rows) and (r != 0.0).all() and np.isfinite(r).all(), w.id
    if r.size >= 30:
        assert 0.7 * s < r.std() < 1.3 * s and abs(r.mean()) < 4 * s / math.sqrt(r.size), (w.id, r.std(), r.mean())
    else:
        assert (np.abs(r) < 5 * s).all() and r.std() > 0.2 * s, (w.id, r)


def check_sensor_bias(p, w):
    rows = p.sensor_rows(w)
    r = _res(rows, w)
    b = np.asarray(w.params["bias"])[: r.shape[1]]
    assert r == pytest.approx(np.tile(b, (len(r), 1)), abs=1e-9), w.id


def check_sensor_drift(p, w):
    rows = p.sensor_rows(w)
    r = _res(rows, w)
    rate = np.asarray(w.params["rate"])[: r.shape[1]]
    expect = np.asarray([t - w.t_on for t, *_ in rows])[:, None] * rate
    assert r == pytest.approx(expect, abs=1e-9), w.id


def check_sensor_garbage(p, w):
    rows = p.sensor_rows(w)
    n = 1 if w.target == "baro" else 3
    sent = np.asarray([s[:n] for _, _, s, *_ in rows])
    if w.params.get("values", "nan") == "nan":
        assert np.isnan(sent).all(), w.id
    else:
        clean = np.asarray([c[:n] for _, c, *_ in rows])
        s = w.params["scale"]
        assert (np.abs(sent) <= s).all() and (np.abs(sent - clean) > 1e-6).all() and sent.std() > 0.1 * s, w.id


def check_sensor_delay(p, w):
    rows = [r for r in p.sensor_rows(w) if r[3]]
    n, k = (1 if w.target == "baro" else 3), w.params["samples"]
    # what the unit measured k samples ago; the first sample of the window until k have been taken
    for i, r in enumerate(rows):
        assert np.array_equal(r[2][:n], rows[max(0, i - k)][1][:n]), (w.id, i)
    assert len(rows) > 1, w.id


def check_gps_fix_loss(p, w):
    rows = p.sensor_rows(w)
    assert all(r[4] == 0 and r[5] == 0 for r in rows), w.id


def check_gps_jump(p, w):
    rows = p.sensor_rows(w)
    assert _res(rows, w) == pytest.approx(np.tile(w.params["offset_ned"], (len(rows), 1)), abs=1e-9), w.id


def check_gps_degrade(p, w):
    rows = p.sensor_rows(w)
    assert all(r[4] == w.params["fix_type"] and r[5] == w.params["satellites"] for r in rows), w.id
    assert _res(rows, w) == pytest.approx(0.0, abs=1e-12), w.id


# ------------------------------------------------------------------ battery (its 10 Hz reports)

def _battery_rows(p, w):
    on = p.rows(p.bt, w)
    assert on.sum() >= 1, f"{w.id}: no battery report in its window"
    return on


def check_battery_capacity_loss(p, w):
    on = _battery_rows(p, w)
    cap = p.capacity_mah * (1.0 - w.params["loss"])
    assert p.charge[on] == pytest.approx(np.maximum(0.0, 1.0 - p.used[on] / cap), abs=1e-9), w.id


def check_battery_cell_fail(p, w):
    on = _battery_rows(p, w)
    assert (p.live_cells[on] == p.cells - w.params["cells"]).all(), w.id


def _drawn(p):
    """(index, used_mah gained, current x dt / 3.6) of each report after the first."""
    d_used = np.diff(p.used)
    plain = p.current[1:] * np.diff(p.bt) / 3.6
    return d_used, plain


def check_battery_drain(p, w):
    on = _battery_rows(p, w)[1:]
    d_used, plain = _drawn(p)
    assert d_used[on] == pytest.approx(w.params["factor"] * plain[on], rel=1e-6), w.id


# ------------------------------------------------------------------ the HIL link (frames counted per fault)

def _frames(w: Window) -> int:
    assert w.end_event is not None, f"{w.id}: never ended"
    return w.end_event["frames"]


def check_link_delay(p, w):
    # every frame of its window went through its queue: one per step
    assert _frames(w) == round((w.t_off - w.t_on) / p.dt), (w.id, _frames(w))


def _check_p(p, w):
    n = round((w.t_off - w.t_on) / p.dt)
    f, q = _frames(w), w.params["p"]
    assert abs(f - q * n) < 5 * math.sqrt(n * q * (1 - q)) + 1, (w.id, f, n)


check_link_drop = check_link_duplicate = check_link_reorder = _check_p

CHECKS = {name: globals()[f"check_{name}"] for name in KINDS if f"check_{name}" in globals()}


# ------------------------------------------------------------------ nothing outside the windows

def check_gone(p: Plant, windows) -> None:
    """Outside every fault's window the plant's log shows none: no withheld thrust, no fault wrench, the
    nominal mass, rotors at their command, no faulted sensor sample, a healthy pack."""
    ws = list(windows)

    def union(t, kinds=None, targets=None):
        m = np.zeros(len(t), bool)
        for w in ws:
            if (kinds is None or w.kind in kinds) and (targets is None or w.target in targets):
                m |= p.rows(t, w)
        return m

    out = ~union(p.wt, {"rotor_loss"})
    assert (p.deficit[out] == 0.0).all()
    out = ~union(p.wt, {"wrench_step", "wrench_ramp", "wrench_sine", "wind", "payload"})
    assert (p.f_ext[out] == 0.0).all() and (p.tau_ext[out] == 0.0).all()
    out = ~union(p.wt, {"payload"})
    assert (p.mass[out] == p.mass0).all()
    speed = ~union(p.wt, {"rotor_off", "rotor_stuck", "rotor_max_speed", "motor_lag"}) & \
        ~union(p.wt, None, {"actuator"})
    assert (p.rotors[speed] == np.clip(p.commanded[speed], 0.0, p.omega_max)).all()
    for unit, rows in p.sensors.items():
        t = np.asarray([r[0] for r in rows])
        assert union(t, None, {unit}).all(), f"a faulted {unit} sample outside every {unit} fault's window"
    out = ~union(p.bt, {"battery_cell_fail"})
    assert (p.live_cells[out] == p.cells).all()
    out = ~union(p.bt, {"battery_capacity_loss"})
    assert p.charge[out] == pytest.approx(1.0 - p.used[out] / p.capacity_mah, abs=1e-9)
    d_used, plain = _drawn(p)
    out = ~union(p.bt, {"battery_drain"})[1:]
    assert d_used[out] == pytest.approx(plain[out], rel=1e-6, abs=1e-12)
