"""Host tests that kill mutants of firmware/gateway/rx_check.c the other host
tests let live (docs/mutation.md), on the same host build and helpers as
tests/test_gateway_rx_check.py: frames built by cantools from the DBC."""
from __future__ import annotations

import ctypes

import pytest

from test_gateway_rx_check import (ACCEPTED, CH_DYNAMICS, CH_SENSOR, CLASSES, MSG, SYNCED, Rx, frame,  # noqa: F401
                                   lib, rejected, stream, timeout_ms)


@pytest.mark.parametrize("high", [0x800, 0x10000, 0x1000_0000])
def test_a_standard_frame_id_beyond_11_bits_is_unknown(lib, high):  # noqa: F811
    """rx_check.h check 1: without the extended flag an identifier is an 11-bit
    one (ISO 11898-1: base format, 11 identifier bits), so a caller's id above
    0x7FF is no database frame even where its low bits are SNS_Object's; it is
    rejected as UNKNOWN_ID and counted, and nothing is accepted. (A mutant
    that tested id == 0x7FF instead of id > 0x7FF survived: it looked the
    truncated id up and took the frame as SNS_Object.)"""
    rx = Rx(lib)
    fid = high | MSG["SNS_Object"].frame_id
    assert rx.frame(fid, frame("SNS_Object", 0)) == rejected("unknown_id")
    assert rx.frame(fid, frame("SNS_Object", 1), now=10) == rejected("unknown_id")
    assert rx.counters()["unknown_id"] == 2
    assert rx.accepted() == 0 and rx.latest(CH_SENSOR) is None


def test_init_starts_afresh_over_any_previous_contents(lib):  # noqa: F811
    """rx_check_init() is the whole state's start (rx_check.h): over a struct
    that held anything before (here every byte 0xFF), the counters and the
    accepted count are 0, no input has a frame, and a good stream starts with
    INITIAL (SYNCED) as on a fresh one. (A mutant without its memset survived:
    the tests' buffers come zeroed from ctypes.)"""
    rx = Rx(lib)
    ctypes.memset(rx.buf, 0xFF, ctypes.sizeof(rx.buf))
    lib.rx_check_init(rx.buf, 0)
    assert set(rx.counters().values()) == {0} and rx.accepted() == 0
    assert all(rx.latest(ch) is None for ch in range(3))
    assert rx.send("SNS_Object", frame("SNS_Object", 5), now=0) == SYNCED
    assert rx.send("SNS_Object", frame("SNS_Object", 6), now=10) == ACCEPTED
    assert rx.accepted() == 2 and rx.rejections() == 0


RX_CH_COUNT = 3                 # rx_check.h enum rx_channel: sensor, dynamics, command
RX_CLASS_COUNT = len(CLASSES)   # rx_check.h enum rx_class


@pytest.mark.parametrize("ch", [RX_CH_COUNT, RX_CH_COUNT + 1, 0xFF])
def test_an_input_that_does_not_exist_reads_the_documented_defaults(lib, ch):  # noqa: F811
    """rx_check.h: the per-input accessors answer for RX_CH_* only; any other
    index reads nothing and gives Nominal timing, a cycle, jitter and last time
    of 0 (and rx_check_counter() 0 for a class that does not exist). The state
    lies in a larger buffer of 0xFF bytes, so that a read past its channels
    returns 0xFF..., not a lucky 0. (Mutants that guarded with ch <= COUNT or
    ch != COUNT survived: they read past ch[] and no test asked.) The accessors
    read no state for such an index, so the state's contents do not matter here:
    every byte is 0xFF."""
    size = lib.rx_check_state_size() * (ch + 2)
    buf = ctypes.create_string_buffer(b"\xff" * size, size)
    assert lib.rx_check_timing(buf, ch) == 0            # RX_TIMING_NOMINAL
    assert lib.rx_check_cycle(buf, ch) == 0
    assert lib.rx_check_jitter(buf, ch) == 0
    assert lib.rx_check_last_time(buf, ch) == 0
    assert lib.rx_check_counter(buf, min(0xFF, RX_CLASS_COUNT + ch - RX_CH_COUNT)) == 0


def test_a_speed_after_a_gap_beyond_the_timeout_has_no_history_to_follow(lib):  # noqa: F811
    """rx_check.h check 5: ESC_VehicleSpeed is held to its last accepted value
    (+- 20 m/s^2 x the interval + 0.5 m/s) only while that value is fresh, inside
    the input's timeout. A frame later than the timeout (before the poll that
    would declare it) has no history: 80 -> 100 km/h is accepted as a new
    reference, where 10 ms after the last frame it is out of range (5.56 m/s in
    10 ms needs 556 m/s^2). (A mutant that took the late frame's interval as 0
    instead of "none" survived: it held the speed to 0.5 m/s.)"""
    t_out = timeout_ms("ESC_VehicleDynamics")
    rx = Rx(lib)
    stream(rx, "ESC_VehicleDynamics", start=0, n=3, ESC_VehicleSpeed=22.22)       # 0, 10, 20 ms
    assert rx.send("ESC_VehicleDynamics", frame("ESC_VehicleDynamics", 3, ESC_VehicleSpeed=27.78),
                   now=30) == rejected("out_of_range")
    late = 20 + t_out + 5       # the refused frame's counter was checked: the next is 4
    assert rx.send("ESC_VehicleDynamics", frame("ESC_VehicleDynamics", 4, ESC_VehicleSpeed=27.78),
                   now=late) == ACCEPTED
    got = MSG["ESC_VehicleDynamics"].decode(rx.latest(CH_DYNAMICS))
    assert got["ESC_VehicleSpeed"] == pytest.approx(27.78, abs=0.01)


RX_TIMING_NOMINAL, RX_TIMING_LATE = 0, 1        # rx_check.h enum rx_timing
RX_TIMING_HOLD_MS = 500                          # rx_check.h


def test_a_late_frame_s_late_is_held_500_ms_and_then_released(lib):  # noqa: F811
    """rx_check.h: Late for RX_TIMING_HOLD_MS (500 ms) after a frame came later
    than the timeout, then (the cycle still nominal) Nominal again, whatever
    instants the poll runs at (here 1 ms after each 10 ms frame: never exactly
    500 ms after the late one). (A mutant that released the hold only at exactly
    500 ms survived: the sensor stayed Late for good.)"""
    rx = Rx(lib)
    stream(rx, "SNS_Object", start=0, n=3)                         # 0, 10, 20 ms
    late_at = 20 + timeout_ms("SNS_Object") + 10                   # no poll ran in between
    assert rx.send("SNS_Object", frame("SNS_Object", 3), now=late_at) == ACCEPTED
    rx.poll(late_at + 1)
    assert rx.timing(CH_SENSOR) == RX_TIMING_LATE
    t, c = late_at, 4
    while t < late_at + RX_TIMING_HOLD_MS + 100:
        t += 10
        assert rx.send("SNS_Object", frame("SNS_Object", c % 16), now=t) == ACCEPTED
        rx.poll(t + 1)
        c += 1
        want = RX_TIMING_LATE if t + 1 - late_at < RX_TIMING_HOLD_MS else RX_TIMING_NOMINAL
        assert rx.timing(CH_SENSOR) == want, (t, rx.timing(CH_SENSOR))


def test_a_command_is_held_to_no_cycle_even_six_hours_apart(lib):  # noqa: F811
    """TST_Command has no cycle (no GenMsgCycleTime in the DBC, timeout 0): no
    early or late check applies to it, so a command 6 h after the last, when the
    32-bit difference of the CAN timer's 10 us stamps has passed 2^31 and reads
    negative, is taken like any other. (A mutant that timed every input's frames
    survived: it dropped that command as TooEarly.)"""
    assert MSG["TST_Command"].cycle_time in (None, 0)
    rx = Rx(lib)
    assert rx.send("TST_Command", frame("TST_Command", 0), now=0) in (ACCEPTED, SYNCED)
    six_hours_ms = 6 * 3600 * 1000      # 2.16e9 ticks > 2^31
    assert rx.send("TST_Command", frame("TST_Command", 1), now=six_hours_ms) == ACCEPTED
    assert rx.counters()["too_early"] == 0
