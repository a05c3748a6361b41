"""Logs survive the end of a process, however it comes (two processes, lockstep, mid-mission).

- SIGKILL: nothing is flushed or closed. What is on disk is the header, the metadata and every chunk
  finished before the kill (quav_telemetry's writer goes straight to the OS, one whole record per write),
  so the reader recovers a prefix of the flight ending at most one chunk (DEFAULT_CHUNK_SIZE bytes of
  uncompressed messages) before the kill. How much time that is depends on the log's data rate; each test
  measures the rate from the recovered part and bounds the loss by it. The run never reports success.
- SIGTERM: the process finishes its step, closes its log (complete: summary, indexes) and prints its
  STATS and SUMMARY lines, which the orchestrator's summary.json carries.
"""
import json
import os
import signal

import pytest

from gcs_tools.sitl import SitlOptions, fly
from quav_telemetry import read_log
from quav_telemetry.reader import TruncatedLogError
from quav_telemetry.writer import DEFAULT_CHUNK_SIZE

pytestmark = pytest.mark.e2e
KILL_AFTER_S = 2.5          # vehicle time into the mission


def _fly_and_signal(tmp_path, who: str, sig: int):
    at = {}

    def during(v, pids):
        v.wait(lambda: False, KILL_AFTER_S)
        at["t"] = v.vehicle_time
        os.kill(pids[who], sig)

    status, s = fly(SitlOptions(scenario="S1", profile="paper", out=str(tmp_path), free_ports=True, quiet=True,
                                during_flight=during))
    return status, s, at["t"]


def _recovered(path):
    with pytest.raises(TruncatedLogError):
        read_log(path)                                  # a killed writer's file is not complete...
    return read_log(path, allow_truncated=True)         # ...but its finished chunks are there


def _bytes_per_s(log) -> float:
    """Uncompressed message bytes per second of log time, over the recovered prefix."""
    total, t_lo, t_hi = 0, float("inf"), 0.0
    for topic in log.topics:
        if log.channels[topic].is_block:             # packed float64 rows: their own bytes
            rows = log.block(topic)
            total += rows.nbytes
            if len(rows):
                t_lo, t_hi = min(t_lo, float(rows[0, 0])), max(t_hi, float(rows[-1, 0]))
            continue
        for t, m in log.messages(topic):
            total += len(json.dumps(m))
            t_lo, t_hi = min(t_lo, t), max(t_hi, t)
    return total / (t_hi - t_lo)


def _last_t(log) -> float:
    return max(float(log.times(topic).max()) for topic in log.topics if log.count(topic))


@pytest.mark.parametrize("who", ["autopilot", "plant"])
def test_sigkill_mid_flight_leaves_a_readable_log_to_its_last_chunk_and_no_success(tmp_path, who):
    status, s, t_kill = _fly_and_signal(tmp_path, who, signal.SIGKILL)
    assert status != 0 and not s["completed"]
    assert s["outcome"]["name"] == "timeout" and f"the {who} exited early with status -9" in s["outcome"]["message"]
    log = _recovered(tmp_path / f"{who}.mcap")
    assert log.metadata                                 # the run's metadata is in the first records
    t_last = _last_t(log)
    lost_s = t_kill - t_last
    chunk_s = DEFAULT_CHUNK_SIZE / _bytes_per_s(log)
    print(f"[{who} SIGKILL at {t_kill:.2f} s] recovered up to {t_last:.2f} s: lost {lost_s:.2f} s; "
          f"a {DEFAULT_CHUNK_SIZE // 1024} KiB chunk holds {chunk_s:.2f} s of this log")
    assert 1.0 < t_last <= t_kill + 0.5                 # a prefix of this flight, nothing invented
    assert lost_s <= chunk_s + 0.5                      # at most one chunk (+ the kill's own latency)
    other = "plant" if who == "autopilot" else "autopilot"
    read_log(tmp_path / f"{other}.mcap")                # the survivor was stopped by SIGTERM: complete


def test_sigterm_mid_flight_leaves_complete_logs_and_the_summary(tmp_path):
    status, s, t_stop = _fly_and_signal(tmp_path, "autopilot", signal.SIGTERM)
    assert status != 0 and not s["completed"]
    assert s["autopilot_exit"] == 0 and "exited early with status 0" in s["outcome"]["message"]
    for who in ("autopilot", "plant"):
        log = read_log(tmp_path / f"{who}.mcap")        # complete: raises on any truncation
        assert not log.truncated
    ap = read_log(tmp_path / "autopilot.mcap")
    assert _last_t(ap) == pytest.approx(t_stop, abs=0.5)  # logged up to the signal
    stats = s["autopilot_stats"]
    assert stats is not None and stats["sensor_samples"] > KILL_AFTER_S * 900
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["autopilot_stats"] == stats
