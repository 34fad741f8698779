"""The wheel model in the closed loop (harness/cosim.py with [vehicle] model = "wheels"):
per-wheel pressures from each rim, rim.failed, the summary's wheel figures, the report's
wheel outputs; and the report's plots (the collision cut, the waterfall, 'no trigger')."""
from __future__ import annotations

import csv
import math

import pytest

from harness import cosim, paths, report, scenario
from plant.pneumatics import equalisation_pressure

CCRS_50 = (paths.ROOT / "plant" / "scenarios" / "ccrs_50.toml").read_text()


def _wheels(extra: str = "") -> scenario.Scenario:
    text = CCRS_50 + '\n[vehicle]\nmodel = "wheels"\n' + extra
    return scenario.parse(text, "ccrs_50_wheels.toml")


@pytest.fixture(scope="module")
def failed_fl(tmp_path_factory):
    out = tmp_path_factory.mktemp("failed_fl")
    keep = []
    s = cosim.run(_wheels('[rim]\nfailed = ["FL"]\n'), report_dir=out, keep=keep)
    return s, keep[0], out


def test_failed_rim_keeps_its_pressure_and_the_car_yaws(failed_fl):
    """The chain triggers all four rims; FL's link never opens: FL keeps 2.2 bar, the
    others end at Eq. 4.4's pressure (11 l at 2.2, 3 l at 0.6 bar gauge); the left/right
    difference gives a yaw rate, the baseline (no venting at all) none."""
    s, sim, _ = failed_fl
    assert s["triggered"] and set(s["valve_open_s"]) == {"FL", "FR", "RL", "RR"}
    assert sim.failed_commands.keys() == {"FL"}
    assert s["pressure_bar"]["FL"]["final"] == 2.2
    p_eq = equalisation_pressure(2.2, 11.0, 0.6, 3.0)
    for w in ("FR", "RL", "RR"):
        assert s["pressure_bar"][w]["final"] == pytest.approx(p_eq, abs=2e-3)
    wm, base = s["wheel_model"], s["baseline_wheel_model"]
    assert wm["failed_rims"] == ["FL"] and base["failed_rims"] == []
    assert wm["peak_yaw_rate_deg_s"] != 0.0
    assert base["peak_yaw_rate_deg_s"] == 0.0 and base["lateral_offset_m"] == 0.0
    for w in ("FL", "FR", "RL", "RR"):
        assert wm["wheels"][w]["abs_cycles"] >= 1
        assert 0.0 < wm["wheels"][w]["mean_mu_braking"] < 1.0     # road peak 1.0
    assert s["collision"]["occurred"] and s["baseline_collision"]["occurred"]
    assert wm["end_time_s"] == pytest.approx(s["collision"]["time_s"], abs=1e-6)


def test_the_report_has_the_wheels(failed_fl):
    s, sim, out = failed_fl
    rows = list(csv.DictReader(open(out / "wheels.csv")))
    assert rows and {"t_s", "FL_slip", "RR_mu", "yaw_rate_deg_s", "lateral_offset_m"} <= set(rows[0])
    ts = [float(r["t_s"]) for r in rows]
    assert ts == sorted(ts) and ts[-1] == pytest.approx(s["collision"]["time_s"], abs=1e-6)
    assert max(float(r["FR_slip"]) for r in rows) == pytest.approx(s["wheel_model"]["wheels"]["FR"]["peak_slip"],
                                                                   abs=1e-3)
    for f in ("plant.png", "timeline.png"):
        assert (out / f).stat().st_size > 0


def test_symmetric_closed_loop_has_no_yaw():
    s = cosim.run(_wheels())
    assert s["triggered"]
    assert s["wheel_model"]["peak_yaw_rate_deg_s"] == 0.0 and s["wheel_model"]["lateral_offset_m"] == 0.0


def test_rim_failed_is_checked():
    with pytest.raises(scenario.ScenarioError, match=r"rim.failed: \['XX'\]: each must be one of FL, FR, RL, RR"):
        scenario.parse(CCRS_50 + '\n[rim]\nfailed = ["XX"]\n', "x.toml")
    with pytest.raises(scenario.ScenarioError, match=r"rim.failed: must be a list of names"):
        scenario.parse(CCRS_50 + '\n[rim]\nfailed = "FL"\n', "x.toml")


def test_timeline_says_no_trigger(tmp_path):
    """A run without a trigger: the waterfall is replaced by 'no trigger' (the image is
    written; its text is checked through matplotlib's figure, not by pixels)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    seen = []
    orig = plt.Figure.savefig

    def spy(fig, *a, **k):
        seen.append([t.get_text() for ax in fig.axes for t in ax.texts])
        return orig(fig, *a, **k)
    plt.Figure.savefig = spy
    try:
        report._timeline({"scenario": "x", "triggered": False}, tmp_path / "t.png")
        report._timeline({"scenario": "x", "triggered": True, "trigger_time_s": 1.0,
                          "stages_ms": {"can_rx_to_decision": 1.4, "decision_to_radio_tx": 0.26,
                                        "radio_air_time": 1.09, "rx_end_to_valve_FL": 0.39},
                          "latency_ms": {"FL": 3.14}}, tmp_path / "u.png")
    finally:
        plt.Figure.savefig = orig
    assert "no trigger" in seen[0]
    # the waterfall: each stage starts where the one before ended; the valve bar ends at
    # the wheel's total latency
    assert any("3.140 ms" in t for t in seen[1])
    assert (tmp_path / "t.png").stat().st_size > 0 and (tmp_path / "u.png").stat().st_size > 0


def test_baseline_curves_end_at_the_baseline_collision():
    keep = []
    s = cosim.run(scenario.parse(CCRS_50, "ccrs_50.toml"), keep=keep)
    sim = keep[0]
    grid = [k * 0.01 for k in range(601)]
    ego_kmh, gap = report._baseline_curves(sim, grid)
    t_b = s["baseline_collision"]["time_s"]
    assert all(math.isnan(v) for t, v in zip(grid, ego_kmh) if t > t_b + 1e-9)
    last = max(k for k, t in enumerate(grid) if t <= t_b)
    assert gap[last] >= 0 and ego_kmh[last] >= s["baseline_collision"]["speed_kmh"] - 1e-6
