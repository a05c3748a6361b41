"""The plant's fault model (quav_sitl_plant/faults): requests checked, timing, and each kind's effect."""
import math
import random
import statistics

import pytest

from quav_sitl_plant.faults import KINDS, FaultError, FaultSchedule, parse_fault
from quav_sitl_plant.faults.channels import LinkChannel, SensorChannel
from quav_sitl_plant.faults.effects import RotorFaults, WrenchFaults
from quav_sitl_plant.faults.wind import DrydenAxis, Wind, drag_force_body, dryden_scales

MINIMAL = {
    "rotor_loss": {"loss": 0.25}, "rotor_max_speed": {"frac": 0.5}, "motor_lag": {"tau_s": 0.05},
    "wrench_ramp": {"ramp_s": 2.0}, "wrench_sine": {"freq_hz": 1.0}, "payload": {"mass_kg": 0.1},
    "sensor_noise": {"sigma": 0.1}, "sensor_bias": {"bias": [1, 2, 3]}, "sensor_drift": {"rate": [0, 0, 1]},
    "sensor_delay": {"samples": 3}, "gps_jump": {"offset_ned": [10, 0, 0]}, "link_delay": {"samples": 2},
    "link_drop": {"p": 0.5}, "link_duplicate": {"p": 0.5}, "link_reorder": {"p": 0.5},
    "battery_capacity_loss": {"loss": 0.5}, "battery_drain": {"factor": 10.0},
}


def fault(kind, target=None, **kw):
    d = {"kind": kind, "params": kw.pop("params", MINIMAL.get(kind, {})), **kw}
    if target is not None:
        d["target"] = target
    return parse_fault(d, "test")


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_kind_parses_with_its_parameters_and_first_target(kind):
    f = fault(kind, KINDS[kind].targets[0])
    assert f.kind == kind and f.group == KINDS[kind].group
    assert set(f.params) == set(KINDS[kind].params)          # defaults filled in
    assert parse_fault(f.as_dict(), "again") == f             # a fault's dict makes it again


@pytest.mark.parametrize("request_, field, words", [
    ({"kind": "rotor_melt", "target": "rotor1"}, "kind", "unknown fault kind 'rotor_melt'"),
    ({"kind": "rotor_loss", "target": "rotor5", "params": {"loss": 0.2}}, "target", "rotor1, rotor2"),
    ({"kind": "rotor_loss", "target": "rotor1", "params": {"loss": 1.5}}, "params.loss", "above the maximum"),
    ({"kind": "rotor_loss", "target": "rotor1", "params": {}}, "params.loss", "missing"),
    ({"kind": "rotor_loss", "target": "rotor1", "params": {"loss": 0.2, "gain": 1}}, "params.gain", "unknown"),
    ({"kind": "rotor_off", "target": "rotor1", "onset_s": float("nan")}, "onset_s", "finite"),
    ({"kind": "rotor_off", "target": "rotor1", "duration_s": 0}, "duration_s", "> 0"),
    ({"kind": "sensor_off", "target": "lidar"}, "target", "accel, gyro"),
    ({"kind": "sensor_off", "target": "gyro", "when": 3}, "when", "unknown field"),
    ({"kind": "wrench_step", "params": {"force_world": [1, 2]}}, "params.force_world", "expected 3"),
    ({"kind": "link_drop", "target": "actuator", "params": {"p": float("inf")}}, "params.p", "finite"),
])
def test_a_bad_request_is_refused_naming_the_field(request_, field, words):
    with pytest.raises(FaultError) as e:
        parse_fault(request_, "req")
    assert e.value.field == field and words in str(e.value)


def test_a_kind_with_one_target_may_leave_it_out():
    assert fault("wind").target == "body" and fault("gps_fix_loss").target == "gps"
    with pytest.raises(FaultError, match="target"):
        parse_fault({"kind": "rotor_off"})


def test_timeline_onset_counts_from_the_release_and_lands_on_the_first_step_at_or_after_it():
    s = FaultSchedule([fault("rotor_off", "rotor2", onset_s=0.0105, duration_s=0.002)], dt=0.001)
    release = 1.0
    on = [k for k in range(1000, 1020) if (s.advance(k * 1e-3, release), s.rotor.off[1])[1]]
    assert on == [1011, 1012]                       # 1.0105 -> the step at 1.011; 2 ms later it ends
    ev = s.drain_events()
    assert [(e["event"], round(e["t"], 6)) for e in ev] == [("injected", 1.011), ("expired", 1.013)]
    assert ev[0]["id"] == "rotor_off.rotor2.1" and not s.any_active


def test_nothing_from_the_release_acts_before_the_release_but_plant_time_faults_do():
    s = FaultSchedule([fault("rotor_off", "rotor1"), fault("rotor_off", "rotor3", from_release=False, onset_s=0.5)])
    s.advance(0.6, None)
    assert s.rotor.off == [False, False, True, False]
    s.advance(0.7, 0.7)
    assert s.rotor.off == [True, False, True, False]


def test_a_live_fault_counts_from_its_arrival_and_can_be_cleared():
    s = FaultSchedule()
    f = s.inject(fault("rotor_loss", "rotor4", onset_s=0.01), t_now=5.0)
    s.advance(5.005, 0.0)
    assert s.rotor.effectiveness[3] == 1.0
    s.advance(5.010, 0.0)
    assert s.rotor.effectiveness[3] == pytest.approx(0.75)
    s.clear(f.id, 5.02)
    assert s.rotor.effectiveness[3] == 1.0
    assert [e["event"] for e in s.drain_events()] == ["injected", "cleared"]
    with pytest.raises(FaultError, match="no pending or active fault"):
        s.clear(f.id, 5.03)


def test_ids_are_unique_and_the_number_of_faults_is_bounded():
    s = FaultSchedule()
    s.inject(fault("rotor_off", "rotor1", id="a"), 0.0)
    with pytest.raises(FaultError, match="already pending"):
        s.inject(fault("rotor_off", "rotor2", id="a"), 0.0)
    for _ in range(63):
        s.inject(fault("rotor_off", "rotor1"), 0.0)
    with pytest.raises(FaultError, match="too many faults"):
        s.inject(fault("rotor_off", "rotor1"), 0.0)


def test_rotor_faults_combine_per_rotor():
    s = FaultSchedule([fault("rotor_loss", "rotor1", params={"loss": 0.5}),
                       fault("rotor_loss", "rotor1", params={"loss": 0.5}),
                       fault("rotor_stuck", "rotor2"), fault("rotor_stuck", "rotor3", params={"speed_frac": 0.5}),
                       fault("rotor_max_speed", "rotor4", params={"frac": 0.6})])
    s.advance(0.0, 0.0, rotor_speeds=(400.0, 410.0, 420.0, 430.0))
    r = s.rotor
    assert r.effectiveness == [0.25, 1.0, 1.0, 1.0]
    assert r.command(1, 900.0, 1000.0) == 410.0          # stuck at its speed at the onset
    assert r.command(2, 900.0, 1000.0) == r.command(2, 100.0, 1000.0) == 500.0   # stuck at half the top speed
    assert r.command(3, 900.0, 1000.0) == 600.0 and r.command(3, 500.0, 1000.0) == 500.0
    assert not r.nominal and RotorFaults().nominal


def test_wrench_terms_step_ramp_sine_and_the_payload_lever():
    w = WrenchFaults([(fault("wrench_step", params={"force_world": [1, 0, 0]}), 0.0),
                      (fault("wrench_ramp", params={"force_world": [0, 2, 0], "ramp_s": 4.0}), 1.0),
                      (fault("wrench_sine", params={"torque_body": [0, 0, 0.1], "freq_hz": 0.5,
                                                    "phase_deg": 90}), 0.0),
                      (fault("payload", params={"mass_kg": 0.2, "com_body": [0.1, 0, 0]}), 0.0)])
    f, tau = w.at(3.0)
    assert f == pytest.approx((1.0, 1.0, 0.0)) and tau == pytest.approx((0, 0, 0.1 * math.cos(math.pi * 3)))
    assert w.at(9.0)[0] == pytest.approx((1.0, 2.0, 0.0))
    assert w.mass_kg == 0.2
    # weight straight down in level flight, mass 10 cm forward: nose-down pitch torque -m g x
    assert w.payload_torque_body((0, 0, 9.81)) == pytest.approx((0.0, -0.2 * 0.1 * 9.81, 0.0))


@pytest.mark.parametrize("order", [1, 2])
def test_dryden_filters_have_the_specified_variance_exactly_and_in_a_long_sample(order):
    assert DrydenAxis(2.0, 30.0, 5.0, 0.001, order).variance() == pytest.approx(4.0, rel=1e-9)
    ax = DrydenAxis(2.0, 5.0, 5.0, 0.01, order)        # tau = 1 s, 2000 s: the std to ~2 %
    assert ax.variance() == pytest.approx(4.0, rel=1e-9)
    rng = random.Random(3)
    ax.start_stationary(rng)
    xs = [ax.step(rng) for _ in range(200_000)]
    assert statistics.pstdev(xs) == pytest.approx(2.0, rel=0.06)


def test_the_longitudinal_gust_decorrelates_over_its_scale_length():
    ax = DrydenAxis(1.0, 10.0, 5.0, 0.01, 1)           # tau = L / V = 2 s
    rng = random.Random(5)
    ax.start_stationary(rng)
    xs = [ax.step(rng) for _ in range(400_000)]
    lag = 200                                           # 2 s
    m = statistics.fmean(xs)
    c0 = statistics.fmean((x - m) ** 2 for x in xs)
    c = statistics.fmean((a - m) * (b - m) for a, b in zip(xs, xs[lag:]))
    assert c / c0 == pytest.approx(math.exp(-1.0), abs=0.05)


def test_low_altitude_scales_follow_mil_f_8785c():
    l_uv, l_w, s_uv, s_w = dryden_scales(100 * 0.3048, 1.0)      # 100 ft
    k = 0.177 + 0.000823 * 100
    assert l_w == pytest.approx(100 * 0.3048) and l_uv == pytest.approx(100 / k ** 1.2 * 0.3048)
    assert s_w == pytest.approx(k ** 0.4) and s_uv == 1.0
    assert dryden_scales(0.1, 1.0) == dryden_scales(10 * 0.3048, 1.0)   # below 10 ft: the 10 ft values


def test_wind_is_the_mean_plus_gusts_reproducible_from_its_seed():
    a, b = Wind((5, 0, 0), 2.0, 5.0, 0.001, seed=7), Wind((5, 0, 0), 2.0, 5.0, 0.001, seed=7)
    c = Wind((5, 0, 0), 2.0, 5.0, 0.001, seed=8)
    sa, sb, sc = [a.step() for _ in range(100)], [b.step() for _ in range(100)], [c.step() for _ in range(100)]
    assert sa == sb and sa != sc
    assert Wind((3, 4, 0), 0.0, 5.0, 0.001, 0).step() == (3.0, 4.0, 0.0)
    # gusts along a north-east wind: u (along it) mapped onto both axes
    d = Wind((3, 3, 0), 1.0, 5.0, 0.001, seed=1)
    d.axes[1].c = (0.0, 0.0)
    d.axes[2].c = (0.0, 0.0)
    g = d.step()
    assert g[0] - 3 == pytest.approx(g[1] - 3) and g[2] == 0.0


def test_drag_opposes_the_airspeed_linearly_and_quadratically():
    assert drag_force_body((2.0, 0.0, 0.0), (0.1, 0.1, 0.1), (0.0, 0.0, 0.0)) == pytest.approx((-0.2, 0, 0))
    assert drag_force_body((3.0, 4.0, 0.0), (0, 0, 0), (0.01, 0.02, 0.0)) == pytest.approx((-0.15, -0.4, 0.0))


def test_sensor_channel_delay_stuck_bias_drift_noise_garbage_and_off():
    def ch(*faults):
        c = SensorChannel("gyro")
        for i, f in enumerate(faults):
            c.add(f, 10.0, random.Random(i))
        return c
    d = ch(fault("sensor_delay", "gyro", params={"samples": 3}))
    out = [d.apply(10 + k, (k, 0, 0))[0] for k in range(8)]
    assert out == [0, 0, 0, 0, 1, 2, 3, 4]
    s = ch(fault("sensor_stuck", "gyro"))
    assert [s.apply(10 + k, (k, k, k)) for k in range(3)] == [(0, 0, 0)] * 3
    b = ch(fault("sensor_bias", "gyro", params={"bias": [0.1, 0, 0]}), fault("sensor_drift", "gyro",
                                                                             params={"rate": [0, 0, 0.5]}))
    assert b.apply(12.0, (1, 1, 1)) == pytest.approx((1.1, 1.0, 2.0))
    n = ch(fault("sensor_noise", "gyro", params={"sigma": 0.2}))
    xs = [n.apply(10, (0, 0, 0))[1] for _ in range(20000)]
    assert statistics.pstdev(xs) == pytest.approx(0.2, rel=0.05)
    g = ch(fault("sensor_garbage", "gyro"))
    assert all(math.isnan(v) for v in g.apply(10, (1, 2, 3)))
    r = ch(fault("sensor_garbage", "gyro", params={"values": "random", "scale": 5.0}))
    v = r.apply(10, (1, 2, 3))
    assert all(-5 <= x <= 5 for x in v) and v != (1, 2, 3)
    assert ch(fault("sensor_off", "gyro")).apply(10, (1, 2, 3)) is None


def test_gps_faults_are_fields_the_gps_reads():
    c = SensorChannel("gps")
    for f in (fault("gps_fix_loss"), fault("gps_jump", params={"offset_ned": [10, -5, 0]}),
              fault("gps_degrade", params={"fix_type": 2, "satellites": 4})):
        c.add(f, 0.0, random.Random(0))
    assert c.fix_lost and c.jump == (10, -5, 0) and c.degrade == (2, 4)


def test_link_channel_drop_delay_duplicate_reorder_and_release_on_clear():
    def ch(kind, **p):
        c = LinkChannel("actuator")
        c.add(fault(kind, "actuator", params=p, id=f"{kind}.actuator"), random.Random(0))
        return c
    assert [ch("link_drop", p=1.0).push(k) for k in range(3)] == [[], [], []]
    assert [ch("link_drop", p=0.0).push(k) for k in range(3)] == [[0], [1], [2]]
    d = ch("link_delay", samples=2)
    assert [d.push(k) for k in range(5)] == [[], [], [0], [1], [2]]
    assert d.remove_all() == [3, 4]
    assert [ch("link_duplicate", p=1.0).push(k) for k in range(2)] == [[0, 0], [1, 1]]
    r = ch("link_reorder", p=1.0)
    assert [r.push(k) for k in range(4)] == [[], [1, 0], [], [3, 2]]
    r.push(4)
    assert r.remove_all() == [4]
    # per fault, the frames it acted on: every frame through a delay, the dropped, duplicated, swapped ones
    assert d.frames == {"link_delay.actuator": 5} and r.frames == {"link_reorder.actuator": 3}
    drop = ch("link_drop", p=0.5)
    sent = sum(len(drop.push(k)) for k in range(1000))
    assert drop.frames == {"link_drop.actuator": 1000 - sent} and 400 < sent < 600


def test_a_link_faults_end_event_says_how_many_frames_it_acted_on():
    s = FaultSchedule([fault("link_drop", "actuator", params={"p": 1.0}, duration_s=0.003),
                       fault("sensor_noise", "gyro", params={"sigma": 1.0}, duration_s=0.003)], dt=0.001)
    for k in range(5):
        s.advance(k * 0.001, 0.0)
        if "actuator" in s.links:
            s.links["actuator"].push(k)
    ends = {e["kind"]: e for e in s.drain_events() if e["event"] == "expired"}
    assert ends["link_drop"]["frames"] == 3 and "frames" not in ends["sensor_noise"]


def test_sensor_and_link_channels_follow_the_schedule_and_keep_their_state():
    s = FaultSchedule([fault("sensor_stuck", "baro"), fault("link_delay", "sensor", params={"samples": 1},
                                                             duration_s=0.0025)], dt=0.001)
    s.advance(0.0, 0.0)
    assert s.sensors["baro"].apply(0.0, (1013.0,)) == (1013.0,)
    s.inject(fault("sensor_noise", "gyro", params={"sigma": 1.0}), 0.0)
    s.advance(0.001, 0.0)
    assert s.sensors["baro"].apply(0.001, (900.0,)) == (1013.0,)      # still stuck at its first sample
    assert set(s.sensors) == {"baro", "gyro"}
    link = s.links["sensor"]
    assert link.push("a") == [] and link.push("b") == ["a"]
    s.advance(0.003, 0.0)                                             # expired: "b" is released
    assert "sensor" not in s.links and s.released_frames["sensor"] == ["b"]


def test_a_scenario_file_carries_a_fault_timeline_and_refuses_a_bad_entry_naming_it(tmp_path):
    from quav_config import ConfigError
    from quav_sitl_plant.scenario import load_scenario
    p = tmp_path / "s6.toml"
    p.write_text('name = "S6"\n[[faults]]\nkind = "rotor_loss"\ntarget = "rotor1"\nonset_s = 60.0\n'
                 'params = { loss = 0.25 }\n[[faults]]\nkind = "wind"\nparams = { mean_ned = [5, 0, 0] }\n')
    sc = load_scenario(str(p))
    assert [(f.kind, f.target, f.onset_s) for f in sc.faults] == [("rotor_loss", "rotor1", 60.0),
                                                                  ("wind", "body", 0.0)]
    assert load_scenario("S5").faults == ()
    p.write_text('name = "S6"\n[[faults]]\nkind = "rotor_loss"\ntarget = "rotor1"\n\n'
                 '[[faults]]\nkind = "rotor_loss"\ntarget = "rotor9"\nparams = { loss = 0.2 }\n')
    with pytest.raises(ConfigError) as e:
        load_scenario(str(p))
    assert "faults[0]" in str(e.value) and "params.loss" in str(e.value)


def test_the_vehicle_file_gives_the_drag_model_and_refuses_a_negative_coefficient():
    from quav_config import ConfigError
    from quav_sitl_plant.vehicle import load_vehicle
    v = load_vehicle()
    assert v.drag_linear == pytest.approx((4 * 1.19e-4 * v.hover_omega,) * 2 + (0.0,), rel=0.01)
    assert v.drag_quadratic == (0.005, 0.005, 0.01)
    with pytest.raises(ConfigError, match="drag.quadratic"):
        load_vehicle(overrides={"drag.quadratic": [0.0, -1.0, 0.0]})
