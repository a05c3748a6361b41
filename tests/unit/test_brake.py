"""Coming to rest without a jump: BrakeToRest and PlanSequence."""
import math

import pytest

from quav_autopilot.guidance import paper_mission
from quav_autopilot.guidance.brake import BrakeToRest, PlanSequence, is_moving
from quav_autopilot.guidance.mission import Mission


@pytest.mark.parametrize("t", [3.0, 10.0, 19.7, 62.0, 100.0])
def test_brake_is_continuous_up_to_jerk_and_ends_at_rest(t):
    ref = paper_mission().sample(t)
    b = BrakeToRest(ref)
    s0 = b.sample(0.0)
    for got, want in ((s0.p, ref.p), (s0.v, ref.v), (s0.a, ref.a), (s0.j, ref.j)):
        assert got == pytest.approx(want, abs=1e-9)
    assert s0.yaw == pytest.approx(ref.yaw) and s0.yaw_rate == pytest.approx(ref.yaw_rate)
    end = b.sample(b.duration)
    assert end.v == (0.0, 0.0, 0.0) and end.a == (0.0, 0.0, 0.0) and not is_moving(end)
    # derivatives consistent (finite differences) in the middle
    h, tm = 1e-5, 0.5 * b.duration
    lo, hi, mid = b.sample(tm - h), b.sample(tm + h), b.sample(tm)
    for i in range(3):
        assert (hi.p[i] - lo.p[i]) / (2 * h) == pytest.approx(mid.v[i], abs=1e-6)
        assert (hi.v[i] - lo.v[i]) / (2 * h) == pytest.approx(mid.a[i], abs=1e-6)
    # braking: the speed never exceeds the initial one by much
    speeds = [math.hypot(*b.sample(k * b.duration / 200).v) for k in range(201)]
    assert max(speeds) <= math.hypot(*ref.v) * 1.05 + 1e-9


def test_plan_sequence_runs_plans_back_to_back():
    ref = paper_mission().sample(10.0)
    b = BrakeToRest(ref)
    hold = Mission(b.end, [], b.end_ref.yaw)
    seq = PlanSequence([b, hold])
    assert seq.duration == pytest.approx(b.duration)
    assert seq.sample(0.0).p == b.sample(0.0).p
    assert seq.sample(b.duration + 5.0).p == pytest.approx(b.end)
    assert seq.sample(0.1).segment == 0 and seq.sample(b.duration + 1.0).segment >= 1
