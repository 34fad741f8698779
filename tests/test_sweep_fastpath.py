"""A sweep run's fast path (harness/sweep/worker.py window_settled): the bench stops
once every valve has opened and the oracle's window is settled, the plant runs on
alone. Its rows against the full path's (``[judge] full_bench = true``) on a sample
of scenarios: the same outcome, verdict and reasons, the same trigger, valve and
latency figures (the bench is deterministic up to where it stopped), the same
window, the same collision speeds and final pressures to the plant's tolerance;
a run that never triggers keeps its bench to the end (a false trigger anywhere
is still seen)."""
from __future__ import annotations

import pytest

from harness import paths, scenario
from harness.sweep import spec, worker

#: what the two paths may differ in: the bus and radio counts are up to where the
#: bench stopped, and so are the frames the window was judged on
BENCH_SPAN_COLUMNS = ("out.can.", "out.radio.", "out.virtual_time_s", "out.bench_stopped_s", "window_frames",
                      "wall_s", "cpu_s", "bench_cpu_s", "worker")
#: the plant's figures after the stop come from other solver calls: equal to the
#: integration's tolerance (docs/plant.md: rtol 1e-9 to 1e-10), printed to 3-4 decimals
PLANT_ABS = {"out.collision.speed_kmh": 2e-3, "out.collision.time_s": 2e-6,
             "out.baseline_collision.speed_kmh": 2e-3, "out.baseline_collision.time_s": 2e-6}
PRESSURE_ABS_BAR = 2e-4


def _row(sc: scenario.Scenario, full: bool) -> dict:
    task = {"index": 0, "key": "k", "point": {}, "toml": spec.to_toml(sc.values), "images": {},
            "judge": dict(spec.Judge().__dict__, full_bench=full), "build_id": paths.build_id()}
    row = worker.run_task(task)
    assert row["error"] is None, row["error"]
    return row


def _compare(fast: dict, full: dict) -> None:
    def span(row: dict) -> set:
        return {k for k in row if k.startswith(BENCH_SPAN_COLUMNS)}
    assert set(fast) - span(fast) == set(full) - span(full)
    # a count's key is there once it happened: the fast path's bench saw a part of
    # the full path's (a miss on the other channel may come only after the stop)
    assert span(fast) - {"out.bench_stopped_s"} <= span(full)
    for k, v in full.items():
        if k.startswith(BENCH_SPAN_COLUMNS):
            continue
        if k in PLANT_ABS and v is not None:
            assert fast[k] == pytest.approx(v, abs=PLANT_ABS[k]), k
        elif k.startswith("out.pressure_bar.") and k.endswith(".final"):
            assert fast[k] == pytest.approx(v, abs=PRESSURE_ABS_BAR), k
        else:
            assert fast[k] == v, k


def _decision_space_case(brake_s, speed, obs_speed, obs_decel, gap, duration, **extra) -> scenario.Scenario:
    """One case of sweeps/decision_space.toml, with the base's and its sections' keys."""
    text = (f'name = "case"\nduration_s = {duration}\n[ego]\nspeed_kmh = {speed}\nbrake_start_s = {brake_s}\n'
            f'brake_decel_mps2 = 15.0\nbrake_ramp_s = 0.15\n[obstacle]\ngap_m = {gap}\nspeed_kmh = {obs_speed}\n'
            f'brake_start_s = 0.0\nbrake_decel_mps2 = {obs_decel}\n')
    for section, keys in extra.items():
        text += f"[{section}]\n" + "".join(f"{k} = {v!r}\n" for k, v in keys.items())
    return scenario.parse(text, "case.toml")


def test_a_triggered_run_stops_its_bench_early_and_keeps_its_row():
    """30 km/h onto a stationary target, braking 0.45 s after the window opens: the
    system triggers; the bench stops soon after, the row is the full run's."""
    sc = _decision_space_case(0.85, 30.0, 0.0, 0.0, 8.426, 2.2)
    fast, full = _row(sc, full=False), _row(sc, full=True)
    assert full["outcome"] == "triggered" and "out.bench_stopped_s" not in full
    assert fast["out.bench_stopped_s"] is not None and fast["out.bench_stopped_s"] < sc.duration_s - 0.3
    assert fast["out.bench_stopped_s"] >= max(fast[f"out.valve_open_s.{w}"] for w in ("FL", "FR", "RL", "RR"))
    _compare(fast, full)
    assert fast["bench_cpu_s"] < full["bench_cpu_s"]


@pytest.mark.slow
@pytest.mark.parametrize("case", [
    dict(args=(0.4, 50.0, 0.0, 0.0, 18.341, 2.8)),                    # stops short: no trigger, bench to the end
    dict(args=(0.7, 110.0, 88.0, 6.0, 19.015, 4.6)),                  # braking target
    dict(args=(0.85, 90.0, 45.0, 0.0, 15.541, 4.0),                   # slower target, noisy sensor, bus load
         extra={"sensor": {"dropout": 0.2, "distance_noise_m": 0.08, "jitter_s": 0.0015, "period_s": 0.02,
                           "seed": 77}, "can": {"background_load": 0.6}}),
    dict(args=(0.85, 60.0, 0.0, 0.0, 24.584, 3.1),                    # radio loss: late wheels
         extra={"radio": {"frame_loss": 0.3, "seed": 5}}),
    dict(args=(0.7, 40.0, 0.0, 0.0, 12.955, 2.5), extra={"rim": {"failed": ["RL"]}}),
])
def test_the_fast_path_gives_the_full_paths_rows(case):
    sc = _decision_space_case(*case["args"], **case.get("extra", {}))
    fast, full = _row(sc, full=False), _row(sc, full=True)
    _compare(fast, full)
    if not full["out.triggered"]:
        assert fast["out.bench_stopped_s"] is None and fast["out.virtual_time_s"] == pytest.approx(sc.duration_s)


@pytest.mark.slow
def test_ccrs_50_fast_and_full():
    sc = scenario.load(scenario.LIBRARY / "ccrs_50.toml")
    fast, full = _row(sc, full=False), _row(sc, full=True)
    _compare(fast, full)
    assert fast["out.bench_stopped_s"] < 3.3 < full["out.virtual_time_s"]


def test_bus_frames_decoded_step_by_step_are_the_whole_runs():
    """judge.BusFrames (the stop check's window, each frame decoded once): updated
    after every step of a run, with background load (frames of other sources
    between), it holds the frames timing_campaign.bus_frames decodes from the
    whole trace, each SNS frame paired with the same ESC frame."""
    from harness import cosim, timing_campaign
    from harness.sweep import judge
    sc = _decision_space_case(0.85, 30.0, 0.0, 0.0, 8.426, 2.2, can={"background_load": 0.5})
    frames = judge.BusFrames()
    updates = []

    def step(t, end):
        updates.append(len(frames.update(sim)))

    sim = cosim.CoSim(sc, progress=step, timeline=False)
    try:
        sim.run()
        whole = timing_campaign.bus_frames(sim)
    finally:
        sim.close()
    assert len(whole) > 100 and len(set(updates)) > 100        # decoded in many chunks
    assert frames.frames == whole
    band = spec.Judge().band_m
    assert judge.decision_window(sim, sc, band, frames) == judge.decision_window(sim, sc, band)
