"""The live bench (`python -m harness sim start --live`) on a real vcan0: its
gateway's frames appear at the scaled pace, frames from an outside tool
(cansend) reach the simulated gateway. Runs in the guest of `make test-live`
(or after `make vcan`); the black-box tests against it run from tools/hil-dry-run.
"""
from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import time

import can
import pytest

from harness import dbc, paths

TIME_SCALE = 0.2
STEP_MS = 5                   # the guest's Python: 1 ms steps would cost most of its CPU
STATUS, COUNTERS = dbc.message("GW_Status"), dbc.message("GW_RejectCounters")


def _cli(env, *args):
    return subprocess.run([sys.executable, "-m", "harness", *args], capture_output=True, text=True, env=env,
                          cwd=paths.ROOT, timeout=300)


@pytest.fixture(scope="module")
def live(tmp_path_factory, channel):
    # its own state folder on a local file system (the guest's 9p share takes no sockets)
    env = dict(os.environ, TRIGGER_CHAIN_SIM_DIR=str(tmp_path_factory.mktemp("live-sim")))
    r = _cli(env, "sim", "start", "--live", "--no-pty", "--can-channel", channel, "--time-scale",
             str(TIME_SCALE), "--step-ms", str(STEP_MS))
    assert r.returncode == 0, r.stderr
    try:
        yield env
    finally:
        _cli(env, "sim", "stop", "--quiet")


def _stats(env) -> dict:
    return json.loads(_cli(env, "sim", "status", "--json").stdout)["live"]["now"]


def _collect(bus, wall_s: float) -> list[can.Message]:
    out, end = [], time.monotonic() + wall_s
    while time.monotonic() < end:
        m = bus.recv(timeout=max(0.0, end - time.monotonic()))
        if m is not None:
            out.append(m)
    return out


def test_the_gateways_status_arrives_every_10_ms_of_virtual_time(live, channel):
    with can.Bus(interface="socketcan", channel=channel) as bus:
        t0 = time.time()
        got = _collect(bus, 3.0)
    st = _stats(live)
    from harness.live import lag_since
    lag_s, slipped_s = lag_since(st, t0)
    stamps = [m.timestamp for m in got if m.arbitration_id == STATUS.frame_id]
    assert len(stamps) >= 10, f"{len(stamps)} GW_Status in 3 s at time scale {TIME_SCALE}"
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    period_s = STATUS.cycle_time / 1000 / TIME_SCALE
    jitter_s = 2 * st["step_wall_s"] + 0.002
    if lag_s <= st["behind_threshold_s"] and slipped_s == 0:
        # on pace all along: the median interval is the pace (a lag within the
        # scheduler's jitter may shift single frames)
        assert statistics.median(gaps) == pytest.approx(period_s, abs=jitter_s), (gaps, st)
    else:
        # the pacer fell behind in this window (a slow or shared guest): faster
        # than the pace only by catching up a lag it reported, and whatever is
        # slower is what it said it lagged and gave up (a slowness it did not
        # report would fail here)
        span, due = stamps[-1] - stamps[0], (len(stamps) - 1) * period_s
        assert span >= due - lag_s - jitter_s, (gaps, st)
        assert span <= due + slipped_s + lag_s + jitter_s, (span, due, lag_s, slipped_s, st)
    print(f"\nGW_Status on {channel}: median {1e3 * statistics.median(gaps):.2f} ms wall "
          f"(expected {1e3 * period_s:.1f}); pacer lag in this window {1e3 * lag_s:.1f} ms, slipped "
          f"{slipped_s:.3f} s; since start: {st['behind_episodes']} episode(s) behind, "
          f"max lag {1e3 * st['max_lag_s']:.1f} ms")


@pytest.mark.skipif(shutil.which("cansend") is None, reason="can-utils (cansend) is not installed")
def test_frames_from_cansend_reach_the_simulated_gateway(live, channel):
    """Three SNS_Object frames of one byte (the DBC says 8): the gateway counts each
    as a wrong DLC, and says so in GW_RejectCounters on vcan0."""
    def counters(bus) -> list[int]:
        return [COUNTERS.decode(bytes(m.data))["GWC_WrongDlc"] for m in _collect(bus, 2.5 * 0.1 / TIME_SCALE)
                if m.arbitration_id == COUNTERS.frame_id]

    with can.Bus(interface="socketcan", channel=channel) as bus:
        before = counters(bus)
        from_bus0 = _stats(live)["frames_from_bus"]
        for _ in range(3):
            subprocess.run(["cansend", channel, "080#01"], check=True, timeout=30)
            time.sleep(0.05)
        after = counters(bus)
    assert before and after, "GW_RejectCounters every 100 ms of virtual time"
    assert (after[-1] - before[-1]) % 256 == 3, (before, after)
    assert _stats(live)["frames_from_bus"] - from_bus0 == 3
