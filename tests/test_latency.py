"""Trigger latency, end to end, in virtual time (issues 6 and 16): from the end of
the deciding SNS_Object frame to each rim's valve edge (PB5), closed loop on CCRs
50 km/h with 500 kbit/s CAN at 50 % background load and no radio loss.

Targets (issue 16): the slowest wheel's p99 within 2.0 ms and its maximum within
2.2 ms. The full distribution (1000 runs, and at 10 % and 30 % loss) is the
benchmark's (`python -m harness benchmark`, docs/performance.md); here a sample
of runs (the benchmark's scenario, from 2.8 s into ccrs_50) with the sensor's
phase against the other traffic moved from run to run: every run within the
maximum, their median within the p99 target, and the stages against figures
derived independently:

* CAN receive to the SPI trigger: below the criterion's own cheapest path (12,843
  cycles = 0.80 ms at 16 MHz, firmware/test/decision_timing, docs/decision.md):
  the confirming frame is decided by the bound the first inevitable frame left
  (decision.h), not by the criterion; the gateway's console says so (by=bound);
* the first copy on air from a burst the PREPARE sealed ahead: the TRIGGER's
  SPI frame (8 bytes, 18.9 us each with the 16 us gap: 0.15 ms; the gateway's
  CAN interrupts may stretch it by ~0.03 ms each) plus the transmitter's decode
  and frame-buffer load (~0.1 ms), and when the frame's end meets the
  transmitter's main loop at work (measured: +0.03 ms on main in 3 of the 8
  runs, +0.055 ms with the 6-copy burst; the work that grew with the copies
  is not isolated): under 0.35 ms;
* a trigger frame on air: 6 octets of SHR and PHR at 250 kb/s (32 us each) and
  the 28-octet PSDU at the chain's 1000 kb/s High Data Rate Mode (8 us each):
  0.416 ms (ATmega128RFA1 datasheet, "High Data Rate Modes");
* the rim's RX_END to PB5: the 4 AES blocks of the MIC check at 24 us each in the
  engine (0.096 ms) plus writing them (16 bytes each), copying the 28 bytes out
  of the frame buffer and the header checks: under 0.35 ms;
* no frame on air between the PREPARE and the burst, other than the end of
  a poll exchange begun before it: the rims are all listening;
* the loss tail (docs/radio_protocol.md 3): at 10 % loss on every link the
  slowest wheel is on copy 3 or later in 1 - (1 - 0.1^2)^4 = 3.9 % of the
  triggers and beyond copy 3 in 0.4 %, so its p99 is copy 3's time: copy 3's
  end plus the rim's RX_END-to-PB5 bound within 3.5 ms of the deciding frame;
  a rim misses all 8 copies in 0.1^8 = 10^-8 (4 x 10^-8 per trigger, 4 x 10^-5
  in 1000 runs; with 6 copies 0.4 %, and the benchmark's 1000 runs at 4e9b0fb had
  one), so the maximum is copy 8's time: its end plus the RX_END-to-PB5 bound
  within 6 ms. The PREPARE seals 6 copies and the transmitter's next two ticks the
  other two, so all 8 are sealed ahead when the TRIGGER comes a sensor period
  later and all follow at the sealed-ahead period;
* the copies' times from the frame and the clock: copy k starts no earlier
  than k x 0.416 ms (the air time) and no later than k x RADIO_BURST_COPY_PERIOD_US
  (0.416 ms + the 0.15 ms turnaround bound) after copy 0, the figure the rims
  place their confirmation slots by;
* a sample at 10 % loss: every run has all four valves, within the maximum.
"""
from __future__ import annotations

import statistics

import pytest

from harness import benchmark, cosim
from harness.bench import F_CPU_HZ

RUNS = 8
P99_TARGET_MS, MAX_TARGET_MS = 2.0, 2.2
TRIGGER_PSDU, PHY_OVERHEAD, OCTET_US, PSDU_OCTET_US = 28, 6, 32, 8
CRITERION_CHEAPEST_MS = 12843 / F_CPU_HZ * 1e3
PREPARED_SPI_TO_AIR_MAX_MS = 0.35
RX_END_TO_VALVE_MAX_MS = 0.35
PHASE_STEP = 7                  # x 13.7 mm: the deciding frame meets the load at other phases
SPI_START, SPI_PREPARE, SPI_TRIGGER = 0x7E, 0x50, 0x54
REPLY_AFTER_POLL_MAX_S = 0.003
LOSS10_P99_TARGET_MS, LOSS10_MAX_TARGET_MS = 3.5, 6.0
COPIES, COPY_TURNAROUND_MAX_MS = 8, 0.15     # firmware/common/radio_proto.h RADIO_BURST_*
AIR_MS = (PHY_OVERHEAD * OCTET_US + TRIGGER_PSDU * PSDU_OCTET_US) / 1000
COPY_PERIOD_MAX_MS = AIR_MS + COPY_TURNAROUND_MAX_MS
LOSS10_RUNS = (2, 5, 8)         # of the benchmark's sample; see test_the_10_percent_loss_sample


def run_once(k: int) -> tuple[dict, list]:
    keep: list = []
    summary = cosim.run(benchmark.latency_scenario(k * PHASE_STEP), keep=keep)
    return summary, keep[0].bench.events


@pytest.fixture(scope="module")
def runs():
    return [run_once(k) for k in range(RUNS)]


# Issue 16's starting point: the slowest wheel at 3.29 ms (p99, no loss). No
# change may take the chain back there.
BEFORE_ISSUE_16_P99_MS = 3.29


def slowest_wheels(runs) -> list[float]:
    slowest = []
    for s, _ in runs:
        assert s["triggered"] and len(s["latency_ms"]) == 4, s
        slowest.append(max(s["latency_ms"].values()))
    print("\nslowest wheel [ms]:", slowest)
    return slowest


def test_the_slowest_wheel_never_back_to_where_issue_16_started(runs):
    assert max(slowest_wheels(runs)) < BEFORE_ISSUE_16_P99_MS


def test_the_slowest_wheel_within_the_target(runs):
    slowest = slowest_wheels(runs)
    assert max(slowest) <= MAX_TARGET_MS
    assert statistics.median(slowest) <= P99_TARGET_MS


def test_the_stages(runs):
    for s, events in runs:
        st = s["stages_ms"]
        assert st["radio_air_time"] == pytest.approx((PHY_OVERHEAD * OCTET_US + TRIGGER_PSDU * PSDU_OCTET_US) / 1000,
                                                     abs=1e-3)
        assert st["decision_to_radio_tx"] < PREPARED_SPI_TO_AIR_MAX_MS, st
        assert st["can_rx_to_decision"] < CRITERION_CHEAPEST_MS, st
        assert all(st[f"rx_end_to_valve_{w}"] < RX_END_TO_VALVE_MAX_MS for w in cosim.WHEELS), st
        prepared = [e for e in events if e.chip == "transmitter" and e.kind == "uart"
                    and str(e.fields["text"]).startswith("prepare event=1 sealed")]
        assert prepared, "the gateway's first inevitable frame did not prepare the burst"
        decided = [str(e.fields["text"]) for e in events if e.chip == "gateway" and e.kind == "uart"
                   and str(e.fields["text"]).startswith("trigger event=")]
        assert decided and " by=bound" in decided[0] and "bound_disagree" not in decided[0], decided


def spi_frame_start(events: list, cmd: int) -> int:
    spi = [e for e in events if e.kind == "spi" and e.chip == "gateway"]
    return next(int(spi[i].fields["t0"]) for i in range(len(spi) - 2)
                if int(spi[i].fields["mosi"], 16) == SPI_START and int(spi[i + 2].fields["mosi"], 16) == cmd)


def test_the_air_is_free_when_the_trigger_comes(runs):
    for s, events in runs:
        t_prep = spi_frame_start(events, SPI_PREPARE)
        t_trig = spi_frame_start(events, SPI_TRIGGER)
        assert 0 < t_trig - t_prep < 0.05 * F_CPU_HZ        # the next sensor frame
        # the transmitter has acted on the PREPARE (its console line comes after the seal)
        t_sealed = next(e.t_cyc for e in events if e.chip == "transmitter" and e.kind == "uart"
                        and e.t_cyc > t_prep and str(e.fields["text"]).startswith("prepare event=1 sealed"))
        frames = [e for e in events if e.chip == "air" and e.kind == "frame"]
        # nothing on air when the TRIGGER comes: every rim listens
        assert all(not (int(e.fields["t0"]) < t_trig < int(e.fields["t_end"])) for e in frames)
        # after the seal the transmitter starts nothing until the burst; a rim only ends
        # the reply to a poll sent before (reply <= 2.6 ms after the poll's end)
        window = [e for e in frames if t_prep < int(e.fields["t0"]) < t_trig]
        assert all(e.fields["src"] != "transmitter" or int(e.fields["t0"]) < t_sealed for e in window), \
            [e.fields for e in window]
        assert all(int(e.fields["t0"]) - t_sealed < REPLY_AFTER_POLL_MAX_S * F_CPU_HZ for e in window)


def burst(events: list) -> tuple[int, list]:
    """The deciding sensor frame's end and the burst's copies (cycles)."""
    t_spi = spi_frame_start(events, SPI_TRIGGER)
    deciding = [e for e in events if e.chip == "can" and e.kind == "frame"
                and e.fields.get("src") == "sensor" and e.t_cyc <= t_spi][-1]
    copies = [e for e in events if e.chip == "air" and e.kind == "frame"
              and e.fields["src"] == "transmitter" and int(e.fields["t0"]) >= t_spi][:COPIES]
    assert [int(e.fields["len"]) for e in copies] == [TRIGGER_PSDU] * COPIES
    return deciding.t_cyc, copies


def test_the_copies_times_follow_the_frame_and_the_clock(runs):
    ms = 1000 / F_CPU_HZ
    for s, events in runs:
        _, copies = burst(events)
        t0 = int(copies[0].fields["t0"])
        for k, e in enumerate(copies):
            assert (e.t_cyc - int(e.fields["t0"])) * ms == pytest.approx(AIR_MS, abs=1e-3)
            assert k * AIR_MS <= (int(e.fields["t0"]) - t0) * ms <= k * COPY_PERIOD_MAX_MS
        for a, b in zip(copies, copies[1:]):
            assert (int(b.fields["t0"]) - a.t_cyc) * ms <= COPY_TURNAROUND_MAX_MS


def test_copy_3_within_the_10_percent_loss_p99_target_and_copy_8_within_its_max(runs):
    ms = 1000 / F_CPU_HZ
    for s, events in runs:
        t_deciding, copies = burst(events)
        assert (copies[2].t_cyc - t_deciding) * ms + RX_END_TO_VALVE_MAX_MS <= LOSS10_P99_TARGET_MS
        assert (copies[-1].t_cyc - t_deciding) * ms + RX_END_TO_VALVE_MAX_MS <= LOSS10_MAX_TARGET_MS


def test_the_10_percent_loss_sample():
    """Runs of the benchmark's sample at 10 % loss on every link (virtual time): all four
    valves every run, the slowest within the maximum; the sample has rims that lost
    copies (a later copy's time), so it is not the no-loss case again."""
    slowest, later = [], 0
    for k in LOSS10_RUNS:
        s = cosim.run(benchmark.latency_scenario(k, loss=0.1))
        assert s["triggered"] and len(s["latency_ms"]) == 4, s
        slowest.append(max(s["latency_ms"].values()))
        later += sum(x > min(s["latency_ms"].values()) + AIR_MS for x in s["latency_ms"].values())
    print("\n10 % loss, slowest wheel [ms]:", slowest)
    assert max(slowest) <= LOSS10_MAX_TARGET_MS
    assert later > 0
