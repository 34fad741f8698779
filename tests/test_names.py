"""A typo in a chip, pin or event-kind name is an error that lists the valid names, never an
empty answer: a test asserting "no valve edge" on pin B9 would pass without testing anything."""
from __future__ import annotations

import subprocess
import sys

import pytest

from harness import paths
from harness.bench import BenchError, chip_pins


def test_unknown_chip_pin_and_kind_are_errors(bench):
    bench.run(0.05)
    assert bench.uart_lines("gateway")                      # the right names still answer
    assert bench.pin_edges("rim_fl", "PB5") == bench.pin_edges("rim_fl", "b5")
    with pytest.raises(BenchError, match=r"unknown chip 'gw': chips are gateway, transmitter, rim_fl"):
        bench.uart_lines("gw")
    with pytest.raises(BenchError, match=r"rim_fl has no pin 'B9': its ATMEGA128RFA1 has B0-B7, D0-D7, "
                                         r"E0-E7, F0-F7, G0-G5"):
        bench.pin_edges("rim_fl", "B9")
    with pytest.raises(BenchError, match="no pin 'A0'"):            # the ATmega128RFA1 has no port A
        bench.pin_edges("transmitter", "A0")
    bench.pin_edges("gateway", "A0")                                # the AT90CAN128 has one
    with pytest.raises(BenchError, match="no pin 'G5'"):            # ... but only PG4..PG0
        bench.pin_edges("gateway", "G5")
    with pytest.raises(BenchError, match=r"unknown event kind 'pins': the bench emits uart, pin"):
        bench.select("pins")
    with pytest.raises(BenchError, match="sources are gateway, .*, can, air"):
        bench.select("frame", "bus")
    assert bench.select("frame", "can")
    with pytest.raises(BenchError, match="USART0 and USART1"):
        bench.uart_lines("gateway", port=2)


def test_pin_counts_follow_the_datasheets():
    assert len(chip_pins("gateway")) == 6 * 8 + 5           # AT90CAN128: 53 I/O lines
    assert len(chip_pins("rim_fl")) == 4 * 8 + 6            # ATmega128RFA1: 38 I/O lines


def test_trace_with_an_unknown_kind_is_refused_before_it_runs():
    r = subprocess.run([sys.executable, "-m", "harness", "trace", "--kinds", "uart,bogus"], cwd=paths.ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == ("error: unknown event kind 'bogus': the bench emits uart, pin, pwm, spi, input, warn, "
                        "crash, halt, power, reset, eeprom, frame, rx, error, state, overload\n")
