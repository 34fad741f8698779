"""A transmitter that loses power around the trigger still opens all four valves
(issue 13, point 1: the transmitter's side).

The whole chain with the project's images: SNS_Object / ESC_VehicleDynamics frames
(test_gateway_decision's Drive, a standing obstacle at 72 km/h) -> the gateway decides
-> its SPI TRIGGER -> the transmitter -> the four rims' PB5. T = the end of the
gateway's (first) TRIGGER frame on the SPI. The transmitter's power is cut at T + d.

The gateway repeats the TRIGGER, unchanged, until a delivery report shows it
(gw_link.h): every tick (GW_TRIGGER_REPEAT_US = 750 us, checked on the 1 ms tick),
without the 0.5 ms report read while the slave does not echo. The transmitter takes
a repeat of the delivery it runs as done (no second burst). Bound on each valve edge
after the transmitter's power returns (t_on):

  boot         the transmitter's own figure, from its reset vector (Timer3 started in
               .init3) to its radio in RX_AACK_ON (its console: "ready boot_us=")
  + 2 ms       the next repeat: 1 ms tick + one tick of slack (a 0.5 ms report read
               before it when the slave echoed, the gateway's CAN interrupts)
  + 0.15 ms    the TRIGGER's 8 bytes on the SPI (18.9 us each with the 16 us gap)
  + 0.8 ms     decode, the first copy sealed (AES-CCM*: ~0.6 ms, nothing was prepared
               after the boot) and loaded, TX_ARET_ON, 16 us to the preamble
  + 1.088 ms   the copy on air: (28 + 6) octets x 32 us (802.15.4 O-QPSK 250 kbit/s)
  + 0.35 ms    the rim's RX_END to PB5 (test_latency.py: MIC check and header checks)

= t_on + boot + 4.39 ms. A cut that comes after the first copy was on air (T + 0.5 ms)
leaves the valves open from it (< NO_CUT_MAX_MS). Before this change (gateway reads
the report every 5 ms, repeats only on a report that lacks its SEQ, at most 3 times,
and stops following after 300 ms) the valves opened 7.0 ms after a 1 ms cut at T - 1
and 8.0 ms after the power of a 20 ms cut returned: above the bound.
"""
from __future__ import annotations

import re

import pytest

from harness import paths
from harness.bench import F_CPU_HZ, Bench
from tests.test_gateway_decision import ACK, CYCLE_S, Drive, approach, band_start, gateway_frames, triggers

BOOT_S = 0.1                    # the chain is up (the gateway arms, the rims listen)
LEAD_FRAMES = 3                 # frames before the band: the E2E receivers are synchronised
BURST_COPIES = 8                # firmware/common/radio_proto.h RADIO_BURST_COPIES
FRAMES = 8                      # the trigger comes with the 5th (the band's 2nd inevitable frame)
SETTLE_S = 0.06
AFTER_BOOT_MAX_MS = 2.0 + 0.15 + 0.8 + 1.088 + 0.35
NO_CUT_MAX_MS = 2.0             # the first copy: SPI + air + rim (test_latency's maximum 2.2 ms from the CAN frame)
SPI_PREPARE_HEAD = (0x7E, 0x04, 0x50)
TIMELINE = approach(20.0, 60.0)


def ms(cyc: int) -> float:
    return cyc * 1e3 / F_CPU_HZ


class _CutAt:
    """The bench as Drive sees it, with a power cut of the transmitter at t_cyc (or at
    the first step after the gateway's PREPARE when t_cyc is None)."""

    def __init__(self, b: Bench, t_cyc: int | None, off_s: float):
        self.b, self.t_cut, self.off_s, self.cut_at = b, t_cyc, off_s, None

    def __getattr__(self, name):
        return getattr(self.b, name)

    def _cut(self):
        self.cut_at = self.b.t_cyc
        self.b.power_cut("transmitter", self.off_s)

    def can_send(self, arbitration_id, data, node):
        if self.cut_at is None and self.t_cut is None and node == "sns" and prepared(self.b):
            self._cut()             # just before the confirming frame: T - ~0.6 ms
        return self.b.can_send(arbitration_id, data, node=node)

    def run(self, seconds: float):
        end = self.b.t_cyc + round(seconds * F_CPU_HZ)
        if self.cut_at is None and self.t_cut is not None and self.t_cut <= end:
            self.b.run_until(t_cyc=max(self.t_cut, self.b.t_cyc))
            self._cut()
        self.b.run_until(t_cyc=end)


def prepared(b: Bench) -> bool:
    mosi = [int(str(e.fields["mosi"]), 16) for e in b.select("spi", "gateway")]
    return any(tuple(mosi[i:i + 3]) == SPI_PREPARE_HEAD for i in range(len(mosi) - 2))


def run_chain(cut_cyc: int | None = None, off_s: float = 0.001, *, cut: bool = True,
              settle_s: float = SETTLE_S, inspect=None) -> dict:
    """One trigger; the transmitter's power cut at cut_cyc for off_s (cut_cyc None: at
    the confirming frame). Returns the figures in ms from T (inspect(bench, t_trig):
    more of them, under "inspect"; tools/fault-table)."""
    with Bench() as b:
        b.run(BOOT_S)
        cb = _CutAt(b, cut_cyc, off_s) if cut else b
        d = Drive(cb)
        t0 = band_start(TIMELINE) - LEAD_FRAMES * CYCLE_S
        for k in range(FRAMES):
            d.step(TIMELINE(t0 + k * CYCLE_S))
        cb.run(settle_s + off_s)
        trig = triggers(b)
        assert trig, "no TRIGGER on the SPI"
        t_trig = trig[0][1]
        out = {"t_trig": t_trig, "valve_ms": {}, "triggers": len(trig)}
        # each GW_TriggerAck with the TRIGGER frames the SPI carried before it
        out["acks"] = [(m["ACK_SpiRepeats"], sum(1 for _, end, _ in trig if end < t))
                       for t, m, _ in gateway_frames(b, ACK, trig[0][0])]
        for r in paths.RIMS:
            rises = [t for t, lv in b.pin_edges(r, "B5") if lv == 1 and t > trig[0][0]]
            out["valve_ms"][r] = ms(rises[0] - t_trig) if rises else None
        if cut:
            out["cut_ms"] = ms(cb.cut_at - t_trig)
            out["on_ms"] = ms(cb.cut_at + round(off_s * F_CPU_HZ) - t_trig)
        out["gw"] = [(ms(t - t_trig), l) for t, l in b.uart_lines("gateway") if t > t_trig]
        out["tx_all"] = [(ms(t - t_trig), l) for t, l in b.uart_lines("transmitter")]
        if inspect is not None:
            out["inspect"] = inspect(b, t_trig)
        out["copies"] = [ms(int(e.fields["t0"]) - t_trig) for e in b.air_frames()
                         if e.fields["src"] == "transmitter" and int(e.fields["t0"]) > t_trig
                         and bytes.fromhex(str(e.fields["psdu"]))[5:7] == b"\xff\xff"
                         and bytes.fromhex(str(e.fields["psdu"]))[0] & 0x07 == 1]
        return out


def boot_ms(r: dict) -> float:
    """The transmitter's boot as it measured it: after the cut if it has told it yet
    (the line comes with its first heartbeat, 100 ms on), else its boot at the bench's
    start (the same power-on path)."""
    boots = [(t, int(m.group(1))) for t, l in r["tx_all"] if (m := re.match(r"ready boot_us=(\d+)", l))]
    assert boots, r["tx_all"]
    after = [us for t, us in boots if t > r["on_ms"]]
    return (after or [boots[-1][1]])[-1] / 1e3


def check_opened_after_boot(r: dict) -> None:
    bound = r["on_ms"] + boot_ms(r) + AFTER_BOOT_MAX_MS
    print(f"\ntransmitter cut at T{r['cut_ms']:+.2f} ms, back at T{r['on_ms']:+.2f} ms, boot "
          f"{boot_ms(r):.3f} ms: valves [ms] { {k[4:]: round(v, 2) if v else None for k, v in r['valve_ms'].items()} }"
          f" bound {bound:.2f} ms; {[l for _, l in r['gw'] if 'repeat' in l or l.startswith('ack')][:3]}")
    assert all(v is not None and r["on_ms"] < v <= bound for v in r["valve_ms"].values()), (bound, r["valve_ms"])
    # told, with its reason; the ack counts the repeats
    assert any(re.match(r"trigger repeat event=1 why=(no-answer|lost)", l) for _, l in r["gw"]), r["gw"]
    assert any(re.search(r"spi_repeats=[1-9]", l) for _, l in r["gw"] if l.startswith("ack")), r["gw"]
    # and so does GW_TriggerAck (ACK_SpiRepeats): the TRIGGERs on the SPI before it, less the first
    assert r["acks"] and all(rep == min(15, sent - 1) for rep, sent in r["acks"]), r["acks"]
    assert r["acks"][-1][0] >= 1, r["acks"]
    # the repeats that reached the running transmitter were taken once: one burst since its boot
    after_boot = [c for c in r["copies"] if c > r["on_ms"]]
    assert len(after_boot) == BURST_COPIES, r["copies"]


def test_a_transmitter_cut_at_the_confirming_frame_opens_all_four():
    """The fast sample: the power goes just before the confirming SNS_Object frame
    reaches the gateway (T - ~0.6 ms), so the TRIGGER finds it off."""
    r = run_chain(None, 0.001)
    assert -1.0 < r["cut_ms"] < 0, r["cut_ms"]
    check_opened_after_boot(r)


@pytest.fixture(scope="module")
def t_ref() -> int:
    """T without a cut (the chain is deterministic: the same frames give the same T)."""
    r = run_chain(cut=False, settle_s=0.01)
    return r["t_trig"]


@pytest.mark.slow
@pytest.mark.parametrize("d_ms,off_s", [(-1, 0.001), (0, 0.001), (-1, 0.020), (-1, 0.400)])
def test_a_transmitter_cut_around_the_trigger_opens_all_four(t_ref, d_ms, off_s):
    """1 ms cuts at T - 1 and T, a 20 ms cut, and one of 400 ms (beyond the 300 ms the
    gateway used to follow a delivery, within its 500 ms decision window); settled
    until the transmitter has told its boot after the cut."""
    r = run_chain(t_ref + round(d_ms * F_CPU_HZ / 1e3), off_s, settle_s=0.11)
    assert abs(r["cut_ms"] - d_ms) < 0.02, r["cut_ms"]
    check_opened_after_boot(r)


@pytest.mark.slow
def test_a_transmitter_cut_after_the_first_copy_leaves_them_open(t_ref):
    """At T + 0.5 ms the first copy is on air: the valves open from it; the
    transmitter, back, takes the repeated TRIGGER and delivers again (the rims
    confirm; one burst)."""
    r = run_chain(t_ref + round(0.5 * F_CPU_HZ / 1e3), 0.001)
    print(f"\ntransmitter cut at T{r['cut_ms']:+.2f} ms: valves [ms] {r['valve_ms']}")
    assert all(v is not None and v < NO_CUT_MAX_MS for v in r["valve_ms"].values()), r["valve_ms"]
    assert len([c for c in r["copies"] if c > r["on_ms"]]) == BURST_COPIES, r["copies"]
