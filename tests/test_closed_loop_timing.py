"""The decision on measured time in closed loop (issue 12): hypothesis draws
short scenarios (bench + plant) that start a few hundred ms before the
collision becomes inevitable — ego 10-160 km/h, obstacle stationary, slower
or braking, the ego braking or not, sensor period 10 ms up to the DBC's
timeout, jitter up to 20 % of it, dropout up to 30 %, distance noise up to
0.1 m, CAN background load 0-80 % — and each is judged against the oracle's
window over the frames as they were on the bus (harness/oracle.py
trigger_window): no trigger before the first frame whose minimum gap is
<= +0.3 m, nor without one; one by the second of two frames with an object
in a row (dropped detections in between) at <= -0.3 m, plus the processing
budget.

The suite runs a fixed small sample (TRIGGER_CHAIN_TIMING_EXAMPLES, default
6, for the 5-minute budget); the campaign of 1000+ is
``python -m harness.timing_campaign`` (its figures: docs/decision.md).
"""
from __future__ import annotations

import os

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness import oracle
from harness.timing_campaign import SENSOR_TIMEOUT_S, Example, clamp_jitter, run_example

EXAMPLES = int(os.environ.get("TRIGGER_CHAIN_TIMING_EXAMPLES", "6"))


@st.composite
def examples(draw):
    v = draw(st.floats(10.0, 160.0))
    kind = draw(st.sampled_from(["stationary", "slower", "braking"]))
    v_o = 0.0 if kind == "stationary" else draw(st.floats(0.2, 0.8 if kind == "slower" else 1.0)) * v
    period = draw(st.floats(0.010, SENSOR_TIMEOUT_S))
    return Example(
        speed_kmh=v, obstacle=kind, obstacle_speed_kmh=v_o,
        obstacle_decel_mps2=draw(st.floats(2.0, 8.0)) if kind == "braking" else 0.0,
        ego_brake_mps2=draw(st.one_of(st.just(0.0), st.floats(3.0, 9.0))),
        period_s=period, jitter_s=clamp_jitter(period, draw(st.floats(0.0, 0.2)) * period),
        dropout=draw(st.floats(0.0, 0.3)), noise_m=draw(st.floats(0.0, 0.1)),
        load=draw(st.floats(0.0, 0.8)), lead_s=draw(st.floats(0.3, 0.5)), seed=draw(st.integers(0, 2**31 - 1)))


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(ex=examples())
def test_the_trigger_lies_in_the_oracle_window(ex):
    r = run_example(ex)
    assert r["verdict"] == "ok", r


def test_the_window_counts_dropped_detections():
    """The trigger is due by the second of two object frames in a row at
    <= -0.3 m: a dropped detection in between moves it one frame on, a frame
    back in the band starts the row again."""
    f = [oracle.SensorFrame(0.00, True, 20.0, 0.0, 40.0, -20.0, 0.0),
         oracle.SensorFrame(0.01, True, 20.0, 0.0, 20.0, -20.0, 0.0),       # min gap about -5 m
         oracle.SensorFrame(0.02, False),
         oracle.SensorFrame(0.03, True, 20.0, 0.0, 19.4, -20.0, 0.0)]
    w = oracle.trigger_window(f)
    assert (w.t_start_s, w.t_end_s, w.t_latest_s) == (0.01, 0.01, 0.03)
    assert oracle.frame_min_gap(f[0]) > 0.3 and oracle.frame_min_gap(f[1]) < -0.3
    assert oracle.trigger_window(f[:1]) == oracle.Window(None, None, None)
    noisy = f[:2] + [oracle.SensorFrame(0.02, True, 20.0, 0.0, 40.0, -20.0, 0.0)] + f[3:] + \
        [oracle.SensorFrame(0.04, True, 20.0, 0.0, 19.2, -20.0, 0.0)]
    assert oracle.trigger_window(noisy) == oracle.Window(0.01, 0.01, 0.04)
