"""The trace carries the models' and simavr's real warnings only (issue 14, point 13):
simavr reported "TIMER: avr_timer_write_ocr-0 mode 0 UNSUPPORTED" on every RFA1 at
boot because tick_init writes OCR0A with the clock stopped (mode, compare value, clock:
the datasheets' order); simavr decodes the mode only when the clock starts. The bench
sends that one to its log, with the reason, when the timer's clock is really stopped."""
from __future__ import annotations

from harness.bench import Bench


def test_the_default_images_boot_without_warnings():
    with Bench() as b:
        b.run(0.2)
        warns = b.select("warn")
        assert warns == [], [w.line for w in warns]
        tick = [ln for _, ln in b.uart_lines("transmitter")]
    assert tick                                 # and the chips run (their tick drives the console)


def test_a_compare_write_in_a_reserved_mode_still_warns():
    """The filter looks at the timer's clock: OCR0A written with the clock stopped is
    quiet; written with Timer0 running in WGM 4 (reserved, ATmega128RFA1 Timer/Counter0
    waveform generation table) it is still a warn event."""
    from test_trx24 import Poke, new_bench
    with new_bench() as b:
        p = Poke(b, "rim_fl")
        p.cmd("w 47 80")                    # OCR0A, clock stopped
        assert b.select("warn", "rim_fl") == []
        p.cmd("w 45 09")                    # TCCR0B: WGM02 | clk/1 -> WGM 4 with TCCR0A = 0
        p.cmd("w 47 40")                    # OCR0A
        warns = [str(w.fields["msg"]) for w in b.select("warn", "rim_fl")]
    assert warns and "avr_timer_write_ocr-0 mode 0 UNSUPPORTED" in warns[-1]
