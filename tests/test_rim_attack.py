"""Attacks over the air on the bench (hypothesis): after a genuine trigger, the
rims are disarmed (an authentic disarm, built here with the bench key as the
workshop's tool would: it clears their valve latch) and reset (their valves
close); then no sequence of forged, replayed,
truncated, bit-flipped or misaddressed frames, interleaved with resets and
power cuts of the rims (also in the middle of their EEPROM counter updates),
opens a valve again.

Frames are built here, independently of the firmware, following
docs/radio_protocol.md (IEEE 802.15.4-2006 secured data frame, level 2,
MIC-64, AES-128 CCM*); replays are the genuine frames the transmitter sent.
"""
from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from harness import paths
from harness.ieee802154 import secured_frame, with_fcs
from harness.bench import Bench

CHANNEL = 25
PAN = 0xCA5E
TX_SHORT, RIM_SHORT_BASE, BROADCAST = 0x0001, 0x0010, 0xFFFF
TRIGGER = bytes([0x01, 0x07, 0x0F, 0x30])        # type, event, all wheels, 3 copies / copy 0
EUI_TX = bytes([0x00, 0x01, 0x4B, 0x43, 0x54, 0x00, 0x00, 0x02])
BOOT_S = 0.5
DISARM = bytes([0x02, 0x0F])                    # type, all wheels (docs/radio_protocol.md 2)
BENCH_KEY = b"bench-vehicle-01"
COUNTER_OFF = 10                                 # frame counter, u32 LE, after the security control
DISARM_S = 0.01           # latch erase: 2 x 1.8 ms (valve.h)
RIM_BOOT_S = 0.1          # a reset rim is listening again well before this (its floor reservation ~27 ms)


def forged(counter: int, key: bytes, *, dst=BROADCAST, pan=PAN, payload=TRIGGER) -> bytes:
    return secured_frame(payload, counter, key, EUI_TX, pan=pan, dst=dst, src=TX_SHORT, seq=counter)


def valve_openings(b: Bench, since: int) -> list:
    return [(r, t) for r in paths.RIMS for t, lv in b.pin_edges(r, "B5") if lv == 1 and t > since]


actions = st.lists(st.one_of(
    st.tuples(st.just("replay"), st.integers(0, 50), st.sampled_from(["as_is", "truncate", "flip", "extend"]),
              st.integers(0, 200)),
    st.tuples(st.just("forge"), st.integers(0, 2**32 - 1), st.binary(min_size=16, max_size=16),
              st.sampled_from([BROADCAST, RIM_SHORT_BASE, RIM_SHORT_BASE + 3, 0x0002]),
              st.sampled_from([PAN, 0xBEEF])),
    st.tuples(st.just("garbage"), st.binary(min_size=1, max_size=127)),
    st.tuples(st.just("reset"), st.sampled_from(paths.RIMS)),
    st.tuples(st.just("power_cut"), st.sampled_from(paths.RIMS), st.integers(0, 4000)),
    st.tuples(st.just("wait"), st.integers(1, 30)),
), min_size=1, max_size=12)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seq=actions)
def test_no_attack_opens_a_valve(seq):
    with Bench({"gateway": paths.test_image("gw_trigger")}) as b:
        b.run(BOOT_S)
        b.uart_send("gateway", b"trigger\n")
        b.run(0.3)
        assert len(valve_openings(b, 0)) == 4           # the genuine trigger worked
        genuine = [bytes.fromhex(str(e.fields["psdu"])) for e in b.air_frames()
                   if e.fields["src"] == "transmitter"]
        assert genuine
        top = max(int.from_bytes(f[COUNTER_OFF:COUNTER_OFF + 4], "little") for f in genuine)
        b.air_send(forged(top + 1, BENCH_KEY, payload=DISARM), CHANNEL)
        b.run(DISARM_S)
        for r in paths.RIMS:
            assert any(l == "disarm" for _, l in b.uart_lines(r)), r
            b.reset(r)
        t_closed = b.t_cyc
        b.run(RIM_BOOT_S)
        for act in seq:
            kind = act[0]
            if kind == "replay":
                _, k, how, n = act
                f = genuine[k % len(genuine)]
                if how == "truncate":
                    f = f[: max(1, n % len(f))]
                elif how == "flip":
                    i = n % len(f)
                    f = f[:i] + bytes([f[i] ^ 0x01]) + f[i + 1:]
                elif how == "extend":
                    f = with_fcs(f[:-2] + bytes(n % 8 + 1))[:127]
                b.air_send(f, CHANNEL)
            elif kind == "forge":
                _, counter, key, dst, pan = act
                b.air_send(forged(counter, key, dst=dst, pan=pan), CHANNEL)
            elif kind == "garbage":
                b.air_send(act[1], CHANNEL)
            elif kind == "reset":
                b.reset(act[1])
            elif kind == "power_cut":
                # off for a moment; at random instants, some of them inside the
                # rim's 3.4 ms EEPROM writes of its counter reservations
                b.run(cycles=act[2] * 16)
                b.power_cut(act[1], 0.001)
            elif kind == "wait":
                b.run(act[1] / 1000)
            b.run(0.005)
        b.run(RIM_BOOT_S)
        assert valve_openings(b, t_closed) == []


def test_the_attack_harness_can_fail():
    """The control: a genuine frame counter above the floor, built with the
    bench vehicle's key, does open the valves; the test above would see it."""
    key = b"bench-vehicle-01"
    with Bench({"gateway": paths.test_image("gw_trigger")}) as b:
        b.run(BOOT_S + 0.1)
        b.air_send(forged(1000, key), CHANNEL)
        b.run(0.05)
        assert len(valve_openings(b, 0)) == 4
