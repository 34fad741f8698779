"""Rim security on the bench (the pure-logic side, with hypothesis sequences of
forged, replayed, truncated and misaddressed frames and power cuts at every
EEPROM byte, is tests/test_rim_logic.py).

Here: the real images; after a trigger, rims that are reset or lose power come
back with a replay floor at least as high as before, drive the valve they had
opened again from its EEPROM latch (issue 13: open until a disarm), and a
second, fresh trigger is still accepted and confirmed (the transmitter follows
the floors from the rims' boot status frames). A rim that never accepted a
trigger never opens at boot (tests/test_rim_reboot.py, test_rim_attack.py).
"""
from __future__ import annotations

import re

import pytest

from harness import paths
from harness.bench import Bench

pytestmark = pytest.mark.skipif(not hasattr(Bench, "power_cut"), reason="the power-cut model has not landed")


def floors(b, rim):
    return [int(m.group(1)) for _, l in b.uart_lines(rim)
            if (m := re.search(r"floor=(\d+)", l))]


def test_reset_and_power_cut_keep_the_floor_and_the_valve_shut():
    with Bench({"gateway": paths.test_image("gw_trigger")}) as b:
        b.run(0.5)
        b.uart_send("gateway", b"trigger\n")
        b.run(0.3)
        for r in paths.RIMS:
            assert any(lv == 1 for _, lv in b.pin_edges(r, "B5")), r
        before = {r: max(floors(b, r)) for r in paths.RIMS}
        b.reset("rim_fl")
        b.power_cut("rim_fr", 0.002)
        b.run(0.6)
        for r in ("rim_fl", "rim_fr"):
            last_edge = b.pin_edges(r, "B5")[-1]
            assert last_edge[1] == 1, (r, last_edge)            # open again after the reset
            assert any(l == "valve latched event=1: driven again" for _, l in b.uart_lines(r)), r
            assert floors(b, r)[-1] >= before[r], (r, floors(b, r), before[r])
        b.uart_send("gateway", b"trigger\n")
        b.run(0.3)
        report = [l for _, l in b.uart_lines("gateway") if l.startswith("report")][-1]
        assert "state=4" in report and "confirmed=0x0f" in report, report
        # the latched rims confirm the fresh event too (their valve was open already)
        for r in ("rim_fl", "rim_fr"):
            assert b.pin_edges(r, "B5")[-1][1] == 1, r
