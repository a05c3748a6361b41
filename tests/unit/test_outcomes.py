"""The run-outcome enum and the pure outcome monitor (quav_config.outcomes), one outcome at a time."""
from __future__ import annotations

import math

import pytest

from quav_config import ConfigError
from quav_config.outcomes import Outcome, OutcomeLimits, OutcomeMonitor, RunOutcome, earliest
from quav_sitl_plant.scenario import scenario_from_table

LEVEL = (1.0, 0.0, 0.0, 0.0)
HOVER = (225.7,) * 4
P0 = (0.0, 0.0, -2.0)
DT = 0.001


def roll_q(phi: float) -> tuple:
    return (math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0)


def pitch_q(theta: float) -> tuple:
    return (math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0)


def fly(mon: OutcomeMonitor, seconds: float, t0: float = 0.0, **kw) -> Outcome | None:
    args = {"p": P0, "q": LEVEL, "vz": 0.0, "rotors": HOVER, "on_ground": False, "ref": P0, "landing": False}
    args.update(kw)
    out = None
    for k in range(int(round(seconds / DT))):
        out = mon.step(t0 + k * DT, **args)
        if out is not None:
            return out
    return out


def test_codes_names_and_room_for_more():
    assert RunOutcome.COMPLETED.code == 0 and RunOutcome.STOPPED.code == 0
    codes = [o.code for o in RunOutcome if not o.ok]
    assert len(set(codes)) == len(codes) and 0 not in codes and 1 not in codes and 2 not in codes
    assert RunOutcome.TIMEOUT.code == 3                        # the plant's silence exit, as before
    assert RunOutcome.FAILSAFE.code == 8 and RunOutcome.FAILSAFE.label == "failsafe"
    for o in RunOutcome:
        assert RunOutcome.from_label(o.label) is o and o.text
    o = Outcome(RunOutcome.LOST, 1.5, "lost: x")
    assert Outcome.from_dict(o.as_dict()) == o and o.as_dict()["exit_code"] == 4


def test_a_healthy_flight_trips_nothing():
    mon = OutcomeMonitor(omega_max=1000.0)
    assert fly(mon, 3.0, p=(0.3, -0.4, -2.5), q=roll_q(1.1), rotors=(998.0, 0.0, 500.0, 998.0)) is None
    assert mon.outcome is None


def test_lost_on_truth_position_error_after_half_a_second():
    mon = OutcomeMonitor(omega_max=1000.0)
    assert fly(mon, 1.0, p=(0.9, 0.0, -2.0)) is None            # 0.9 m: fine for ever
    out = fly(mon, 1.0, t0=1.0, p=(3.2, 0.0, -2.0))
    assert out.kind is RunOutcome.LOST and out.t == pytest.approx(1.501)
    assert out.message.startswith("lost: truth position error 3.2 m > 1 m for 0.5 s at t = 1.501 s")


def test_a_short_excursion_is_not_lost():
    mon = OutcomeMonitor()
    for k in range(10):                                        # 0.4 s out, 0.1 s back, ten times
        assert fly(mon, 0.4, t0=k * 0.5, p=(2.0, 0.0, -2.0)) is None
        assert fly(mon, 0.1, t0=k * 0.5 + 0.4) is None


@pytest.mark.parametrize("q, which", [(roll_q(1.3), "roll"), (pitch_q(-1.3), "pitch"), (roll_q(3.0), "roll")])
def test_lost_on_roll_or_pitch(q, which):
    mon = OutcomeMonitor()
    out = fly(mon, 1.0, q=q, ref=None)                         # no reference: attitude alone
    assert out.kind is RunOutcome.LOST and out.t == pytest.approx(0.501)
    assert out.message.startswith(f"lost: |{which}|")


def test_over_speed_needs_one_rotor_pinned_for_a_second():
    mon = OutcomeMonitor(omega_max=1000.0)
    flicker = fly(mon, 0.9, rotors=(1000.0, 300.0, 300.0, 300.0))
    assert flicker is None
    assert fly(mon, 0.05, t0=0.9) is None                      # let go: the clock starts again
    out = fly(mon, 1.5, t0=1.0, rotors=(300.0, 300.0, 999.5, 300.0))
    assert out.kind is RunOutcome.OVER_SPEED and out.t == pytest.approx(2.001)
    assert "rotor 3 pinned at 999.5 rad/s" in out.message


def test_non_finite_state_or_command():
    for kw in ({"p": (math.nan, 0.0, -2.0)}, {"q": (math.inf, 0.0, 0.0, 0.0)}, {"vz": -math.inf},
               {"rotors": (1.0, math.nan, 1.0, 1.0)}):
        out = OutcomeMonitor().step(0.25, **{"p": P0, "q": LEVEL, "vz": 0.0, "rotors": HOVER, **kw})
        assert out.kind is RunOutcome.NON_FINITE and out.t == 0.25 and "non-finite" in out.message
    mon = OutcomeMonitor()
    assert mon.command(0.1, (1.0, 2.0, 3.0, 4.0)) is None
    assert mon.command(0.2, (1.0, math.nan, 3.0, 4.0)).kind is RunOutcome.NON_FINITE


def test_ground_impact_outside_a_landing_only():
    def touch(vz, landing=False):
        mon = OutcomeMonitor()
        fly(mon, 0.1, p=(0.0, 0.0, -0.1), vz=vz, landing=landing)
        return mon.step(0.1, (0.0, 0.0, 0.0), LEVEL, 0.0, HOVER, True, None, landing)

    out = touch(2.5)
    assert out.kind is RunOutcome.GROUND_IMPACT and "2.50 m/s > 1 m/s" in out.message
    assert touch(0.5) is None                                  # a gentle touchdown
    assert touch(2.5, landing=True) is None                    # the landing's own touchdown
    mon = OutcomeMonitor()                                     # resting on the ground from the start
    assert fly(mon, 0.5, p=(0.0, 0.0, 0.0), vz=0.0, on_ground=True) is None


def test_the_first_outcome_stays():
    mon = OutcomeMonitor()
    mon.step(0.0, (math.nan, 0, 0), LEVEL, 0.0, HOVER)
    assert mon.trip(RunOutcome.TIMEOUT, 1.0, "late").kind is RunOutcome.NON_FINITE
    assert fly(mon, 1.0, p=(5.0, 0.0, 0.0)).kind is RunOutcome.NON_FINITE
    a, b = Outcome(RunOutcome.LOST, 2.0, ""), Outcome(RunOutcome.OVER_SPEED, 1.0, "")
    assert earliest(a, None, b) is b and earliest(None) is None
    assert earliest(Outcome(RunOutcome.TIMEOUT, None, ""), a) is a


def test_thresholds_come_from_the_scenario_file():
    sc = scenario_from_table({"name": "x", "outcome": {"position_error_m": 5.0, "lost_s": 0.1}}, "x.toml")
    assert sc.outcome == OutcomeLimits(position_error_m=5.0, lost_s=0.1)
    assert scenario_from_table({"name": "y"}, "y.toml").outcome == OutcomeLimits()
    mon = OutcomeMonitor(sc.outcome)
    assert fly(mon, 1.0, p=(4.0, 0.0, -2.0)) is None
    assert fly(mon, 1.0, t0=1.0, p=(6.0, 0.0, -2.0)).t == pytest.approx(1.101)   # just over 0.1 s later
    with pytest.raises(ConfigError, match="outcome.lost_s"):
        scenario_from_table({"name": "z", "outcome": {"lost_s": -1.0}}, "z.toml")
    with pytest.raises(ConfigError, match="outcome.bogus"):
        scenario_from_table({"name": "z", "outcome": {"bogus": 1.0}}, "z.toml")
