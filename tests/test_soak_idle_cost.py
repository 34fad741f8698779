"""What an idle radio chip costs the bench (issue 13 point 10): the share of its
cycles a rim and the transmitter are awake with no air traffic, from simbench's
own counters (``stats``: cyc_<chip>, sleep_cyc_<chip>), in virtual time.

Every idle tick does the same work, so the share repeats exactly. The budgets
are per 1 ms tick at 16 MHz (16,000 cycles): a rim at most 5 % (800 cycles: the
tick ISR, the wake-up, the heartbeat and valve polls, one jam-detection energy
sample, the empty receive checks), the transmitter at most 7 % (its poll round
and the gateway's SPI polls come on top). Before the tick's cuts of this issue a
rim was awake 9.1 % (1454 cycles a tick: a 16-bit library division in every
energy sample, the EEPROM counters' passes every tick with nothing to write) and
the transmitter 8.1 % (docs/soak.md, "Where the time goes")."""
from __future__ import annotations

from harness.bench import Bench, F_CPU_HZ

RIM_AWAKE_MAX = 0.05
TRANSMITTER_AWAKE_MAX = 0.07


def awake_share(st0: dict, st1: dict, chip: str) -> float:
    cyc = int(st1[f"cyc_{chip}"]) - int(st0[f"cyc_{chip}"])
    asleep = int(st1[f"sleep_cyc_{chip}"]) - int(st0[f"sleep_cyc_{chip}"])
    return 1.0 - asleep / cyc


def test_an_idle_rim_and_transmitter_sleep_through_most_of_their_ticks():
    with Bench(keep_events=False) as b:
        b.subscribe("halt")
        b.run(0.5)                                  # booted, counters reserved, boot marks gone
        st0 = b.stats()
        b.run(0.3)
        st1 = b.stats()
    assert int(st1["t_cyc"]) - int(st0["t_cyc"]) == round(0.3 * F_CPU_HZ)
    for rim in ("rim_fl", "rim_fr", "rim_rl", "rim_rr"):
        assert 0.0 < awake_share(st0, st1, rim) <= RIM_AWAKE_MAX, rim
    assert 0.0 < awake_share(st0, st1, "transmitter") <= TRANSMITTER_AWAKE_MAX
