"""A rim that loses power around a trigger still opens (issue 13, points 1 and 2).

The chain: gw_trigger (gateway) -> SPI -> transmitter -> 802.15.4 -> four rims, as
in test_trigger_chain.py. T is the end of the TRIGGER's SPI frame.

Point 1: rim FL's power is cut for 1 ms at T + d (d from -300 ms to +0.5 ms) or for
50 ms. After its reboot its replay floor lies up to one reservation block
(RADIO_RX_RESERVE_BLOCK) above the transmitter's counter; it programs one boot mark
(one EEPROM byte, 3.4 ms) and may then accept the 64 counters above that floor, and
announces the floor in a status frame; the transmitter takes that rim's counters from
an upper lane (the other rims keep theirs). Required: FL opens within
BOOT_TO_VALVE_MAX_MS of its power returning, while the other three open from the
burst (< NO_LOSS_VALVE_MAX_US; + one ACK of 0.55 ms when FL's announcement comes
just before the trigger).

Point 2: a power cut 3 or 10 ms after FL's valve opened: the rim drives the valve
again at its boot from its EEPROM latch, within the boot time (< 5 ms here: UART
banner, configuration read), long before a radio frame could reach it.
"""
from __future__ import annotations

import pytest

from harness import paths
from harness.bench import Bench, F_CPU_HZ

BOOT_S = 0.5
TRIGGER_FRAME_BYTES = 8
SETTLE_S = 0.3
NO_LOSS_VALVE_MAX_US = 4000
# power-on to main (banner, configuration: ~3.5 ms) + the mark (3.4 ms, started and
# seen from the 1 ms tick: <= 5.4 ms) + the announcement (CSMA-CA <= 2.2 ms, 1.66 ms on
# air, ACK 0.55 ms) + the transmitter's unicast (seal 0.6 ms, 1.1 ms on air, the MIC
# check 0.4 ms) = 15.4 ms; + the siblings' confirmations of the burst when the boot
# falls into their slots (CSMA-CA defers to them: up to 2 x 2.2 ms) = 19.8 ms
BOOT_TO_VALVE_MAX_MS = 20.0
LATCH_REDRIVE_MAX_MS = 5.0
CUT_OFFSETS_MS = [-300, -100, -30, -10, -3, -1, 0, 0.5]


SEND_AT_S = BOOT_S + 0.3        # past the boot, and 300 ms of room for the earliest cut


def ms(cyc: int) -> float:
    return cyc * 1e3 / F_CPU_HZ


def trigger_end(b: Bench, n0: int) -> int | None:
    spi = [e for e in b.events[n0:] if e.kind == "spi" and e.chip == "gateway"]
    return spi[TRIGGER_FRAME_BYTES - 1].t_cyc if len(spi) >= TRIGGER_FRAME_BYTES else None


@pytest.fixture(scope="module")
def lag_cyc() -> int:
    """From the UART command to T (the end of the TRIGGER's SPI frame): deterministic."""
    with Bench({"gateway": paths.test_image("gw_trigger")}) as b:
        b.run_until(SEND_AT_S)
        n0 = len(b.events)
        t_send = b.t_cyc
        b.uart_send("gateway", b"trigger\n")
        b.run(0.005)
        return trigger_end(b, n0) - t_send


def run_case(lag: int, cut_at_ms: float, off_s: float, rim: str = "rim_fl", after_open: bool = False,
             settle_s: float = SETTLE_S):
    """One trigger with rim's power cut for off_s at T + cut_at_ms (after_open: at
    the rim's valve edge + cut_at_ms). Returns the figures in ms from T."""
    with Bench({"gateway": paths.test_image("gw_trigger")}) as b:
        t_send = round(SEND_AT_S * F_CPU_HZ)
        t_cut = t_send + lag + round(cut_at_ms * F_CPU_HZ / 1e3)
        n0 = 0
        if not after_open and t_cut < t_send:
            b.run_until(t_cyc=t_cut)
            b.power_cut(rim, off_s)
        b.run_until(t_cyc=t_send)
        n0 = len(b.events)
        b.uart_send("gateway", b"trigger\n")
        if after_open:
            while not [t for t, lv in b.pin_edges(rim, "B5") if lv == 1 and t > t_send]:
                b.run(0.0005)
            edge = next(t for t, lv in b.pin_edges(rim, "B5") if lv == 1 and t > t_send)
            t_cut = edge + round(cut_at_ms * F_CPU_HZ / 1e3)
        if t_cut >= b.t_cyc:
            b.run_until(t_cyc=t_cut)
            b.power_cut(rim, off_s)
        b.run(settle_s)
        t_trig = trigger_end(b, n0)
        t_back = t_cut + round(off_s * F_CPU_HZ)
        out = {"cut_ms": ms(t_cut - t_trig), "back_ms": ms(t_back - t_trig), "valve_ms": {}}
        for r in paths.RIMS:
            rises = [t for t, lv in b.pin_edges(r, "B5") if lv == 1 and t > t_trig]
            if r == rim:
                rises = [t for t in rises if t > t_back]
            out["valve_ms"][r] = ms(rises[0] - t_trig) if rises else None
        out["level_end"] = {r: b.pin_edges(r, "B5")[-1][1] if b.pin_edges(r, "B5") else 0 for r in paths.RIMS}
        out["lines"] = [l for _, l in b.uart_lines(rim)]
        out["tx_lines"] = [l for _, l in b.uart_lines("transmitter") if "resync" in l or "delivery" in l]
        out["tx_all"] = [(t, l) for t, l in b.uart_lines("transmitter") if t > t_trig]
        out["tx_frames"] = [(int(e.fields["t0"]), bytes.fromhex(str(e.fields["psdu"])))
                            for e in b.air_frames() if e.fields["src"] == "transmitter"
                            and int(e.fields["t0"]) > t_trig]
        out["t_trig"] = t_trig
        return out


@pytest.mark.parametrize("cut_at_ms", CUT_OFFSETS_MS)
def test_a_rim_that_rebooted_around_the_trigger_opens(lag_cyc, cut_at_ms):
    r = run_case(lag_cyc, cut_at_ms, 0.001)
    print(f"\ncut at T{r['cut_ms']:+.2f} ms, back at T{r['back_ms']:+.2f} ms: valves [ms] "
          f"{ {k: (round(v, 2) if v is not None else None) for k, v in r['valve_ms'].items()} } {r['tx_lines']}")
    others = [v for k, v in r["valve_ms"].items() if k != "rim_fl"]
    assert all(v is not None and v < NO_LOSS_VALVE_MAX_US / 1e3 for v in others), r
    fl = r["valve_ms"]["rim_fl"]
    if cut_at_ms < -100:
        # rebooted long before: it is already past its reservation at T
        assert fl is not None and fl < NO_LOSS_VALVE_MAX_US / 1e3 + BOOT_TO_VALVE_MAX_MS, r
    else:
        assert fl is not None and fl - max(r["back_ms"], 0) <= BOOT_TO_VALVE_MAX_MS, r
    assert r["level_end"]["rim_fl"] != 0, r
    # every frame on air here is genuine: none may read as malformed (RV_BAD_FORMAT = 4,
    # docs/radio_protocol.md 5). A status frame loaded for TX over a trigger copy not yet
    # read (the frame buffer is shared, datasheet 9.3.1.2) read as one at the cut at T-3.
    assert not [l for l in r["lines"] if l.startswith("reject v=4 ")], r["lines"]


def test_a_rim_off_for_50_ms_across_the_trigger_opens(lag_cyc):
    r = run_case(lag_cyc, -20, 0.05)
    print(f"\n50 ms cut from T{r['cut_ms']:+.2f} ms: valves [ms] {r['valve_ms']} {r['tx_lines']}")
    fl = r["valve_ms"]["rim_fl"]
    assert fl is not None and fl - r["back_ms"] <= BOOT_TO_VALVE_MAX_MS, r


@pytest.mark.parametrize("after_ms", [3, 10])
def test_a_valve_that_lost_power_after_opening_is_driven_again(lag_cyc, after_ms):
    r = run_case(lag_cyc, after_ms, 0.001, after_open=True)
    print(f"\ncut {after_ms} ms after FL opened, back at T{r['back_ms']:+.2f} ms: FL again at {r['valve_ms']['rim_fl']} ms")
    fl = r["valve_ms"]["rim_fl"]
    assert fl is not None and fl - r["back_ms"] <= LATCH_REDRIVE_MAX_MS, r
    assert any(l.startswith("valve latched event=") for l in r["lines"]), r["lines"]
    assert r["level_end"]["rim_fl"] != 0, r


def test_a_rim_that_stays_dead_is_tried_until_the_window_closes(lag_cyc):
    """FL off for good: the transmitter keeps trying it (not one attempt and done)
    and gives up only at its own window limit (gw_trigger sends no CLOSE):
    DLV_WINDOW_MAX_MS = 1000 ms in transmitter/main.c; each attempt is a unicast
    to FL's short address 0x0010 (dst bytes 5-6 of the PSDU, LE)."""
    r = run_case(lag_cyc, -5, 2.0, settle_s=1.2)
    gave_up = [(t, l) for t, l in r["tx_all"] if l.startswith("delivery gave up")]
    assert r["valve_ms"]["rim_fl"] is None
    assert gave_up and "confirmed=0x0e" in gave_up[0][1], r["tx_lines"]
    t_gave_up_ms = ms(gave_up[0][0] - r["t_trig"])
    assert 1000 <= t_gave_up_ms <= 1000 + 20, t_gave_up_ms
    to_fl = [t for t, psdu in r["tx_frames"] if psdu[5:7] == bytes([0x10, 0x00])]
    late = [t for t in to_fl if ms(t - r["t_trig"]) > 900]
    print(f"\nFL dead: {len(to_fl)} unicasts to it, the last at {ms(to_fl[-1] - r['t_trig']):.1f} ms; "
          f"gave up at {t_gave_up_ms:.1f} ms")
    assert len(to_fl) >= 50 and late, len(to_fl)


def test_a_rebooted_rim_that_cannot_be_heard_is_resynchronised_blind(lag_cyc):
    """FL reboots 10 ms before T and nothing it sends reaches the transmitter (its
    announcement, confirmations and ACKs lost: air_link loss 1): after RESYNC_AFTER_TRIES
    (3) unconfirmed unicasts the transmitter takes FL's floor as (counter at T) + 4096,
    above any floor a reboot can leave (docs/radio_protocol.md 4), and FL opens once its
    reservation (~32 ms after its boot) covers that: within BLIND_MAX_MS of T (the
    unicast phase from 20 ms; 3 tries unanswered, each 4 attempts of ~3.2 ms (CSMA-CA,
    1.1 ms on air, the 0.86 ms ACK wait) + a confirmation wait of <= 8 ms = ~21 ms; the
    4th try's first attempt ~2 ms: ~85 ms)."""
    BLIND_MAX_MS = 100.0
    with Bench({"gateway": paths.test_image("gw_trigger")}) as b:
        b.air_link("rim_fl", "transmitter", loss=1)
        t_send = round(SEND_AT_S * F_CPU_HZ)
        b.run_until(t_cyc=t_send + lag_cyc - round(0.010 * F_CPU_HZ))
        b.power_cut("rim_fl", 0.001)
        b.run_until(t_cyc=t_send)
        n0 = len(b.events)
        b.uart_send("gateway", b"trigger\n")
        b.run(0.3)
        t_trig = trigger_end(b, n0)
        rises = [t for t, lv in b.pin_edges("rim_fl", "B5") if lv == 1 and t > t_trig]
        resync = [l for _, l in b.uart_lines("transmitter") if l.startswith("resync wheel=0")]
        print(f"\nFL unheard, rebooted at T-10 ms: valve at {ms(rises[0] - t_trig) if rises else None} ms, {resync}")
        assert resync
        assert rises and ms(rises[0] - t_trig) <= BLIND_MAX_MS
