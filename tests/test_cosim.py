"""Closed-loop scenario runs (`python -m harness run`): the summary's keys and
their meaning, against closed-form kinematics and the reference figures."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from harness import cosim, oracle, paths, scenario

KEYS = {"scenario", "triggered", "trigger_time_s", "latency_ms", "stages_ms", "valve_open_s",
        "pressure_bar", "collision", "baseline_collision", "can", "radio", "virtual_time_s",
        "wall_time_s"}
KMH = 1 / 3.6


def run_file(name: str, tmp_path=None) -> dict:
    sc = scenario.load(paths.ROOT / "plant" / "scenarios" / f"{name}.toml")
    return cosim.run(sc, report_dir=tmp_path)


def test_no_trigger_no_collision_and_the_bus_at_its_cycles(tmp_path):
    s = run_file("nt_early_braking", tmp_path)
    assert KEYS <= set(s)
    assert s["scenario"] == "nt_early_braking"
    assert s["triggered"] is False and s["trigger_time_s"] is None
    assert s["latency_ms"] == {} and s["valve_open_s"] == {}
    assert s["collision"]["occurred"] is False and s["baseline_collision"]["occurred"] is False
    assert all(p["initial"] == 2.2 and p["final"] == 2.2 for p in s["pressure_bar"].values())
    assert s["virtual_time_s"] == 6.0
    # 6 s: the sensor, the ESC and GW_Status every 10 ms (the DBC) alone are 1800 frames
    assert s["can"]["frames"] >= 1800 and s["can"]["rejected"] == 0
    assert 0.0 < s["can"]["bus_load"] < 0.2
    # the report folder
    for f in ("summary.json", "plant.png", "timeline.png", "trace.vcd", "can.log"):
        assert (tmp_path / f).stat().st_size > 0, f
    assert json.loads((tmp_path / "summary.json").read_text()) == s
    # the VCD parses as VCD (what GTKWave reads): declarations, then time-ordered changes
    from vcd.reader import TokenKind, tokenize
    with open(tmp_path / "trace.vcd", "rb") as f:
        toks = list(tokenize(f))
    times = [t.data for t in toks if t.kind is TokenKind.CHANGE_TIME]
    assert any(t.kind is TokenKind.VAR for t in toks) and times == sorted(times)
    # the candump log is the bus, frame for frame
    import can
    assert sum(1 for _ in can.LogReader(str(tmp_path / "can.log"))) == s["can"]["frames"]


def test_stale_sensor_collision_matches_constant_speed_kinematics():
    """nt_stale_sensor: no braking, 50 km/h held against a stationary target 60 m
    ahead: contact at 60 / 13.89 m/s = 4.32 s at 50 km/h; no trigger (the data
    goes stale), so the system run and the baseline are the same."""
    s = run_file("nt_stale_sensor")
    assert s["triggered"] is False
    c, b = s["collision"], s["baseline_collision"]
    assert c["occurred"] and b["occurred"]
    assert c["time_s"] == pytest.approx(60.0 / (50 * KMH), abs=1e-3)
    assert c["speed_kmh"] == pytest.approx(50.0, abs=1e-6)
    assert c == b


def test_a_scenario_with_a_mistake_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nduration_s = 2.0\n[ego]\nspeed_kmh = "fast"\n[obstacle]\ngap_m = 10.0\n')
    r = subprocess.run([sys.executable, "-m", "harness", "run", str(bad)], capture_output=True, text=True,
                       cwd=paths.ROOT, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip() == f"error: {bad}: ego.speed_kmh: must be a number, not str 'fast'"
    missing = subprocess.run([sys.executable, "-m", "harness", "run", str(tmp_path / "none.toml")],
                             capture_output=True, text=True, cwd=paths.ROOT, timeout=120)
    assert missing.returncode == 2 and "no such scenario file" in missing.stderr
    assert "Traceback" not in r.stderr + missing.stderr


LIBRARY = [p.stem for p in scenario.library()]
BAND_M = 0.3                      # docs/decision.md
DECISION_SLACK_S = 0.015          # issue 6: one sensor period plus 15 ms
GATEWAY_MIN_SPEED_KMH = 10.0      # the gateway's plausibility threshold (firmware/gateway/gw_logic.h)
# Before it can decide, the gateway boots (about 5 ms: its banner and calibration
# lines) and takes a reference frame of each input (their history: the speed
# check and the gap consistency of docs/decision.md); a generated scene starts at
# least this long before its oracle window, as issue 12's closed-loop test does.
STARTUP_S = 0.1


def oracle_window(sim, sc):
    """First sensor instants at which the oracle's minimum gap is <= +0.3 m and
    <= -0.3 m, over the frames the gateway could trust (valid, not a ghost,
    before the sensor goes stale or the target leaves, ego forward above the
    gateway's speed threshold)."""
    horizon = min(x for x in (sc["obstacle"]["leave_lane_s"], sc["sensor"]["stop_at_s"],
                              sc["sensor"]["invalid_from_s"], sc.duration_s) if x is not None)
    scene = sim.plant.scene
    if scene.collision is not None:
        horizon = min(horizon, scene.collision.t_s)
    cal = oracle.Calibration()
    t_plus = t_minus = None
    for t_sent, smp in sim.sensor_samples:
        if t_sent >= horizon or not smp.valid or sc["ego"]["reverse"]:
            continue
        st = scene.state_at(min(smp.t_measured_s, scene.t_s))
        if abs(smp.distance_m - st.gap_m) > 1.0 or st.ego.speed_kmh < GATEWAY_MIN_SPEED_KMH:
            continue                  # a ghost frame; or below the threshold
        v, gap = st.ego.speed_mps, st.gap_m
        # the ego's stopping distance under maximal braking is at most this: no need
        # to integrate where the gap is far larger
        if gap - (v * (cal.t_dead_s + cal.t_ramp_s) + v * v / (2 * cal.d_max_mps2)) > BAND_M:
            continue
        r = oracle.min_gap(v, max(0.0, -st.ego.accel_mps2), gap, st.obstacle.speed_mps,
                           max(0.0, -st.obstacle.accel_mps2), cal)
        if t_plus is None and r.min_gap_m <= BAND_M:
            t_plus = t_sent
        if t_minus is None and r.min_gap_m <= -BAND_M:
            t_minus = t_sent
            break
    return t_plus, t_minus


@pytest.mark.parametrize("name", LIBRARY)
def test_every_library_scenario_runs(name):
    sc = scenario.load(paths.ROOT / "plant" / "scenarios" / f"{name}.toml")
    keep = []
    s = cosim.run(sc, keep=keep)
    assert KEYS <= set(s)
    assert s["virtual_time_s"] == pytest.approx(sc.duration_s)
    expect = sc["expect"]["triggered"]
    if expect is not None:
        assert s["triggered"] is expect
    if not s["triggered"]:
        # nothing vented: the closed loop and the baseline are the same physics
        assert s["collision"] == s["baseline_collision"]
        assert all(p["final"] == p["initial"] for p in s["pressure_bar"].values())
    else:
        assert set(s["valve_open_s"]) <= {"FL", "FR", "RL", "RR"}
        assert all(s["trigger_time_s"] <= t for t in s["valve_open_s"].values())
        # lower pressure never costs friction (plant.vehicle's fitted model): the
        # collision is no faster than the baseline's
        if s["collision"]["occurred"]:
            assert s["baseline_collision"]["occurred"]
            assert s["collision"]["speed_kmh"] <= s["baseline_collision"]["speed_kmh"] + 1e-6
    # the decision against the oracle (issue 6): after the first instant at which
    # the minimum gap under maximal braking is at most +0.3 m, no later than the
    # first at which it is at most -0.3 m plus one sensor period plus 15 ms
    t_plus, t_minus = oracle_window(keep[0], sc)
    if t_plus is None:
        assert not s["triggered"], "triggered although the minimum gap never fell below +0.3 m"
    if s["triggered"]:
        assert t_plus is not None and s["trigger_time_s"] >= t_plus
    if t_minus is not None:
        assert s["triggered"], "no trigger although the minimum gap fell below -0.3 m"
        assert s["trigger_time_s"] <= t_minus + sc["sensor"]["period_s"] + DECISION_SLACK_S


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@pytest.mark.slow     # long end to end: make test-slow (make test keeps its 5 minutes)
@given(v=st.floats(20, 130), v_obst=st.floats(0, 60), ttc0=st.floats(2.0, 4.0),
       obst_brake=st.one_of(st.none(), st.floats(1.0, 9.0)), ego_brake_ttc=st.one_of(st.none(), st.floats(0.2, 1.5)),
       mu=st.floats(0.5, 1.1))
def test_generated_scenarios_decide_within_the_oracle_window(v, v_obst, ttc0, obst_brake, ego_brake_ttc, mu):
    closing = max(v - v_obst, 5.0) * KMH
    gap = closing * ttc0
    # at 110-130 km/h and a TTC near 2 s the collision can be inevitable before the
    # chain has booted: no window for a decision there (hypothesis found 120 km/h,
    # 2 s, triggered 41.6 ms after power-on against a bound of 35 ms)
    min_gap0 = oracle.min_gap(v * KMH, 0.0, gap, min(v_obst, v) * KMH, 0.0, oracle.Calibration()).min_gap_m
    assume(min_gap0 > BAND_M + closing * STARTUP_S)
    text = f"""
name = "generated"
duration_s = {ttc0 + 2.5}
[ego]
speed_kmh = {v}
{f"brake_start_s = {max(0.0, ttc0 - ego_brake_ttc)}" if ego_brake_ttc else ""}
brake_decel_mps2 = 15.0
[obstacle]
gap_m = {gap}
speed_kmh = {min(v_obst, v)}
{f"brake_start_s = 0.5" if obst_brake else ""}
brake_decel_mps2 = {obst_brake or 6.0}
[road]
mu = {mu}
"""
    sc = scenario.parse(text, "generated.toml")
    keep = []
    s = cosim.run(sc, keep=keep)
    t_plus, t_minus = oracle_window(keep[0], sc)
    if t_plus is None:
        assert not s["triggered"]
    if s["triggered"]:
        assert t_plus is not None and s["trigger_time_s"] >= t_plus
    if t_minus is not None:
        assert s["triggered"]
        assert s["trigger_time_s"] <= t_minus + sc["sensor"]["period_s"] + DECISION_SLACK_S
