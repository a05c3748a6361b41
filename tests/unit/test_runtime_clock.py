"""The real-time clock mapping (SampleClockSync) and the simulated clock."""
import pytest

from quav_autopilot.runtime.clock import SampleClockSync, SimClock


def test_mapping_keeps_the_remote_spacing_and_the_fastest_offset():
    sync = SampleClockSync(drift_us=0.0)
    # remote stamps 1 ms apart; receipt latency jitters between 100 and 400 us
    latency = [400, 100, 300, 250, 100, 200]
    mapped = [sync.local_us(1000 * k, 5_000_000 + 1000 * k + d) for k, d in enumerate(latency)]
    # after the fastest sample (k = 1) the offset is 5 s + 100 us and the spacing is the remote's
    assert sync.offset_us == 5_000_100
    assert [b - a for a, b in zip(mapped[1:], mapped[2:])] == [1000] * 4
    assert sync.lag_us == 100 and sync.max_lag_us == 200


def test_a_remote_that_slipped_behind_is_not_followed_by_a_jump():
    """A plant that paused 40 ms and re-based its clock: its stamps go on from where they were while
    ours moved on. The mapped time must stay continuous (the mission reference must not leap), even
    after the slips add up to more than a second."""
    sync = SampleClockSync()
    local, remote = 1_000_000, 0
    prev = sync.local_us(remote, local)
    for k in range(1, 60_000):
        remote += 1000
        local += 1000 + (40_000 if k % 1000 == 0 else 0)      # a 40 ms slip every second
        now = sync.local_us(remote, local)
        assert now - prev == pytest.approx(1000.0, abs=0.1)      # remote spacing + the slow drift only
        prev = now
    assert sync.resets == 0
    assert sync.lag_us == pytest.approx(59 * 40_000 - 60_000 * 0.05, abs=100)
    assert sync.max_lag_us >= sync.lag_us


def test_a_faster_sample_tightens_the_offset_at_once():
    sync = SampleClockSync(drift_us=0.0)
    sync.local_us(0, 1_000_500)
    assert sync.local_us(1000, 1_001_700) == 1_001_500       # slower: the old bound holds
    assert sync.local_us(2000, 1_002_100) == 1_002_100       # faster: the new bound at once
    assert sync.offset_us == 1_000_100


def test_a_plant_restart_starts_the_mapping_again():
    sync = SampleClockSync()
    for k in range(100):
        sync.local_us(50_000_000 + 1000 * k, 60_000_000 + 1000 * k)
    assert sync.local_us(0, 61_000_000) == 61_000_000        # stamps back at zero: a new plant
    assert sync.resets == 1


def test_sim_clock_refuses_to_go_back():
    c = SimClock()
    assert c.set(1000) and c.now == pytest.approx(1e-3)
    assert not c.set(999) and c.now_us == 1000 and c.backwards == 1


def test_sim_clock_drops_a_forward_jump_beyond_the_limit_and_takes_the_next_real_sample():
    from quav_autopilot.runtime.clock import MAX_FORWARD_JUMP_US
    c = SimClock()
    assert c.set(5_000_000_000)                      # the first sample sets the time base, wherever it is
    for huge in (5_000_000_000 + MAX_FORWARD_JUMP_US + 1, 9_300_000_000_000_000, 2 ** 64 - 1):
        assert not c.set(huge) and c.now_us == 5_000_000_000
    assert c.jumps == 3 and c.backwards == 0
    assert c.set(5_000_001_000) and c.now_us == 5_000_001_000      # the real clock goes on
    assert c.set(5_000_001_000 + MAX_FORWARD_JUMP_US)               # the limit itself is a step


def test_sim_clock_takes_a_new_base_only_once_it_holds_for_rebase_samples():
    from quav_autopilot.runtime.clock import MAX_FORWARD_JUMP_US, REBASE_SAMPLES
    c = SimClock()
    assert c.set(0)
    far = 10 * MAX_FORWARD_JUMP_US
    for k in range(REBASE_SAMPLES - 1):              # a consistent new base, one sample short ...
        assert not c.set(far + 1000 * k)
    assert c.set(1000)                               # ... broken by a real sample: back to the start
    for k in range(REBASE_SAMPLES - 1):
        assert not c.set(far + 1000 * k)
    assert c.set(far + 1000 * REBASE_SAMPLES) and c.rebases == 1    # held long enough: taken
    assert c.jumps == 2 * (REBASE_SAMPLES - 1)


def test_the_real_time_mapping_ignores_a_forward_jump_and_stays_continuous():
    from quav_autopilot.runtime.clock import MAX_FORWARD_JUMP_US
    sync = SampleClockSync(drift_us=0.0)
    for k in range(100):
        sync.local_us(1000 * k, 2_000_000 + 1000 * k)
    assert sync.local_us(2 ** 63, 2_100_000) is None                 # dropped, counted
    assert sync.local_us(99_000 + MAX_FORWARD_JUMP_US + 1, 2_100_100) is None
    assert sync.jumps == 2 and sync.resets == 0
    assert sync.local_us(100_000, 2_100_200) == 2_100_000            # mapping as before the jump
