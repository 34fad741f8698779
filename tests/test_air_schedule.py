"""Who is on air when (docs/radio_protocol.md 3): the transmitter owns the air.
It polls one rim every 125 ms; a rim answers its poll at once and otherwise
speaks only to confirm a trigger; a trigger that comes while a reply is due
waits for the reply; two frames are never on air at once. With no loss every
poll is answered.
"""
from __future__ import annotations

import pytest

from harness import paths
from harness.bench import Bench, F_CPU_HZ

HDR = 14
POLL_TYPE, STATUS_TYPE, TRIGGER_TYPE = 0x20, 0x10, 0x01
POLL_PERIOD_S = 0.125
REPLY_WINDOW_S = 0.006          # POLL_REPLY_MS of the transmitter
RIM_SHORT_BASE = 0x0010
BOOT_S = 0.5
TRIGGER_FRAME_BYTES = 8
US = 1e-6


def frames(b: Bench) -> list[dict]:
    out = []
    for e in b.air_frames():
        psdu = bytes.fromhex(str(e.fields["psdu"]))
        out.append({"src": e.fields["src"], "t0": int(e.fields["t0"]), "t1": e.t_cyc,
                    "type": psdu[HDR] if len(psdu) > HDR else None,
                    "dst": int.from_bytes(psdu[5:7], "little")})
    return sorted(out, key=lambda f: f["t0"])


def assert_no_overlap(fs: list[dict]) -> None:
    for a, b in zip(fs, fs[1:]):
        assert b["t0"] >= a["t1"], (a, b)


POLL_REPORT_EVERY = 40                # the transmitter's "polls sent= answered=" line


def test_polls_round_robin_every_reply_in_its_window():
    with Bench() as b:
        b.run(POLL_REPORT_EVERY * POLL_PERIOD_S + 0.2)
        fs = frames(b)
        report = [l for _, l in b.uart_lines("transmitter") if l.startswith("polls ")]
    assert_no_overlap(fs)
    polls = [f for f in fs if f["src"] == "transmitter" and f["type"] == POLL_TYPE]
    # the rims' boot announcements (issue 13: reason boot, ACK requested, each rim in its
    # slot) come before the first poll; after them a rim speaks only when polled
    announce = [f for f in fs if f["src"] != "transmitter" and f["t0"] < polls[0]["t0"]]
    assert sorted(f["src"] for f in announce) == sorted(paths.RIMS), announce
    rims = [f for f in fs if f["src"] != "transmitter" and f["t0"] > polls[0]["t0"]]
    assert len(polls) >= POLL_REPORT_EVERY
    wheels = [p["dst"] - RIM_SHORT_BASE for p in polls]
    assert wheels == [(wheels[0] + k) % 4 for k in range(len(wheels))]
    gaps = {round((q["t0"] - p["t0"]) / F_CPU_HZ, 3) for p, q in zip(polls, polls[1:])}
    assert gaps <= {POLL_PERIOD_S, POLL_PERIOD_S + 0.001}       # the 1 ms tick
    # every rim frame is the reply to the poll just before it, from the polled rim
    for r in rims:
        before = [p for p in polls if p["t1"] <= r["t0"]]
        assert before, r
        p = before[-1]
        assert r["type"] == STATUS_TYPE
        assert r["src"] == paths.RIMS[p["dst"] - RIM_SHORT_BASE]
        assert (r["t1"] - p["t0"]) / F_CPU_HZ < REPLY_WINDOW_S
    # no loss: every poll is answered, the first too (it waits for the rims' counter
    # reservation), and the transmitter's count says so (the last reply still due)
    answered = [p for p in polls if any(p["t1"] <= r["t0"] and (r["t1"] - p["t0"]) / F_CPU_HZ < REPLY_WINDOW_S
                                        for r in rims)]
    assert answered == polls
    assert report == [f"polls sent={POLL_REPORT_EVERY} answered={POLL_REPORT_EVERY - 1}"]


def trigger_after_poll(offset_ms: float) -> tuple[list[dict], int, list[int]]:
    with Bench({"gateway": paths.test_image("gw_trigger")}) as b:
        b.run(BOOT_S)
        # the next poll's start: the polls keep their 125 ms grid
        polls = [f for f in frames(b) if f["src"] == "transmitter" and f["type"] == POLL_TYPE]
        t_next = polls[-1]["t0"] + round(POLL_PERIOD_S * F_CPU_HZ)
        b.run_until(t_cyc=t_next + round(offset_ms * 1e-3 * F_CPU_HZ))
        n0 = len(b.events)
        b.uart_send("gateway", b"trigger\n")
        b.run(0.05)
        spi = [e for e in b.events[n0:] if e.kind == "spi" and e.chip == "gateway"]
        t_cmd = spi[TRIGGER_FRAME_BYTES - 1].t_cyc
        rises = [t for r in paths.RIMS for t, lv in b.pin_edges(r, "B5") if lv == 1 and t > t_cmd]
        return frames(b), t_cmd, rises


def test_a_trigger_during_a_poll_waits_for_the_reply():
    """gw_trigger sends TRIGGER without PREPARE when told on its UART. Sent at
    several instants after a poll, it reaches the transmitter while the poll or
    its reply is on air (or due), or after: the burst never overlaps a reply and
    follows it at once, and all four valves open."""
    waited = 0
    for offset_ms in (0.0, 0.6, 1.2, 1.8, 2.4, 4.0):
        fs, t_cmd, rises = trigger_after_poll(offset_ms)
        assert_no_overlap(fs)
        first = next(f for f in fs if f["type"] == TRIGGER_TYPE)
        replies = [f for f in fs if f["src"] != "transmitter" and f["t1"] > t_cmd and f["t0"] < first["t0"]]
        if replies:
            waited += 1
            # after the reply, in about the time it takes to seal a copy
            assert 0 <= (first["t0"] - replies[-1]["t1"]) / F_CPU_HZ < 0.001, (offset_ms, replies, first)
        assert len(rises) == 4, offset_ms
    assert waited >= 2          # the sweep did hit the exchange
