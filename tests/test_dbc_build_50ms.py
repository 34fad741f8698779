"""The DBC stays the contract (issue 12): a database with SNS_Object every
50 ms (timeout 3 cycles, 150 ms) builds a gateway (`make -C firmware
DBC=path`, into a build directory of its own: the default images stay) that
decides correctly with a 50 ms sensor in closed loop, and the scenario's
default sensor period is that build's cycle. The default 10 ms build with the
same sensor never decides (every frame later than its 30 ms timeout) and
says so: GW_SensorTiming Late."""
from __future__ import annotations

import re
import subprocess

import pytest

from harness import cosim, dbc, oracle, paths, scenario
from harness.bench import Bench
from harness.timing_campaign import PROCESSING_BUDGET_S, bus_frames

pytestmark = pytest.mark.slow       # make test-slow (a build / a cluster of its own)

CYCLE_MS = 50
SCENARIO = """
name = "ccrs_60_sns_dbc"
duration_s = 2.0
[ego]
speed_kmh = 60.0
[obstacle]
gap_m = 32.0
"""
STATUS = dbc.message("GW_Status")


@pytest.fixture(scope="module")
def build_50ms(tmp_path_factory, built_images):
    d = tmp_path_factory.mktemp("dbc50")
    text = dbc.DBC_PATH.read_text()
    text, n = re.subn(r'BA_ "GenMsgCycleTime" BO_ 128 \d+;', f'BA_ "GenMsgCycleTime" BO_ 128 {CYCLE_MS};', text)
    assert n == 1
    src = d / "trigger_chain_sns50.dbc"
    src.write_text(text)
    build = d / "firmware"
    subprocess.run(["make", "-C", str(paths.ROOT / "firmware"), "--no-print-directory", f"BUILD={build}",
                    f"DBC={src}", f"BUILD_ID={paths.build_id()}", str(build / "gateway.elf"),
                    str(build / "trigger_chain.dbc")], check=True, capture_output=True)
    return build


def run(sc, gateway_elf=None):
    bench = Bench({"gateway": gateway_elf} if gateway_elf else None)
    sim = cosim.CoSim(sc, bench=bench)
    try:
        sim.run()
        a = cosim.analyse(sim)
        frames = bus_frames(sim)
        timing = [str(STATUS.decode(bytes.fromhex(str(e.fields["data"])))["GW_SensorTiming"])
                  for e in sim.bench.can_frames()
                  if e.fields.get("src") == "gateway" and int(str(e.fields["id"]), 16) == STATUS.frame_id]
    finally:
        bench.close()
    return a, frames, timing


def test_the_50_ms_build_decides_with_a_50_ms_sensor(build_50ms):
    sc = scenario.parse(SCENARIO, "ccrs_60_sns_dbc.toml", dbc_path=build_50ms / "trigger_chain.dbc")
    assert sc["sensor"]["period_s"] == pytest.approx(CYCLE_MS / 1000)       # the build's cycle
    a, frames, timing = run(sc, build_50ms / "gateway.elf")
    w = oracle.trigger_window(frames)
    assert w.t_start_s is not None and w.t_latest_s is not None
    assert a["triggered"]
    assert w.t_start_s <= a["trigger_time_s"] <= w.t_latest_s + PROCESSING_BUDGET_S, (a["trigger_time_s"], w)
    assert set(timing[20:]) == {"Nominal"}        # 50 ms is that build's cycle


def test_the_default_build_reports_a_50_ms_sensor_late(build_50ms):
    sc = scenario.parse(SCENARIO.replace("[obstacle]", "[sensor]\nperiod_s = 0.05\n[obstacle]"),
                        "ccrs_60_sns_dbc.toml")
    assert scenario.sensor_cycle_s() == pytest.approx(dbc.message("SNS_Object").cycle_time / 1000)
    a, _, timing = run(sc)
    assert not a["triggered"]
    assert set(timing[20:]) == {"Late"}
