"""Every class of bad frame is counted by the rim and reported, and no valve opens.

Frames are injected over the air (``Bench.air_send``), built independently of the
firmware (harness/ieee802154.py, docs/radio_protocol.md). Only rim_fl runs the rim
image; the transmitter and the other rims run an idle register-poke image, so the
only traffic rim_fl hears is what the test sends (its sibling rims' status frames
to the transmitter would otherwise land in the "filtered: address" counter, see
docs/radio_protocol.md 5).

The rim's report is its status frame, which it sends only when polled (the test
plays the transmitter and polls it: docs/radio_protocol.md 2; the reply is decoded
here from the air trace), and its UART line
``status ... rej=<mic>/<replay>/<addr>/<format> filt=<address>/<fcs>``. Each bad
frame must raise exactly its own counter by one and no other.
"""
from __future__ import annotations

import re
import struct

import pytest

from harness import paths
from harness.bench import Bench
from harness.ieee802154 import secured_frame, with_fcs

CHANNEL = 25
PAN = 0xCA5E
KEY = b"bench-vehicle-01"
EUI_TX = bytes([0x00, 0x01, 0x4B, 0x43, 0x54, 0x00, 0x00, 0x02])
TX_SHORT, RIM_FL_SHORT, BROADCAST = 0x0001, 0x0010, 0xFFFF
RIM = "rim_fl"
IDLE_RFA1 = paths.test_image("regpoke_rfa1")
IDLE_GW = paths.test_image("busy_at90can128")

BOOT_S = 0.6                  # counter reservation written
SETTLE_S = 0.005              # an injected frame is judged (~0.5 ms) long before this
NOTICE_S = 0.03               # slot ~4 ms + 4 attempts x (status 1.66 + ACK wait 0.86 + backoff)
REASON_REJECT = 2
REPLY_S = 0.006               # poll 1.0 ms on air + check and seal ~1 ms + status 1.66 ms
STATUS_TYPE = 0x10
POLL_FL = bytes([0x20, 0x00])                # poll: type, wheel FL
STATUS_PAYLOAD_BYTES = 22
HDR_BYTES, MIC_BYTES, FCS_BYTES = 14, 8, 2
COUNTERS = ("mic", "replay", "addr", "format", "filt_addr", "filt_fcs")
GENUINE_CTR = 1000            # below the rim's first ceiling (reservation 4096)

FIRE_FL = bytes([0x01, 0x07, 0x01, 0x30])   # trigger: event 7, wheel FL, copies 3 / index 0
FIRE_FR = bytes([0x01, 0x07, 0x02, 0x30])   # the same for FR only (FL must not open)


def frame(counter: int, *, key: bytes = KEY, pan: int = PAN, dst: int = BROADCAST,
          payload: bytes = FIRE_FL) -> bytes:
    return secured_frame(payload, counter, key, EUI_TX, pan=pan, dst=dst, src=TX_SHORT, seq=counter & 0xFF)


def decode_status(psdu: bytes) -> dict:
    """docs/radio_protocol.md 2: type, wheel, reason, valve, event, tyre, chamber, rx_floor,
    rejects mic/replay/addr/format, last reject, filtered addr (u16 LE), filtered FCS (u16 LE)."""
    p = psdu[HDR_BYTES:-(MIC_BYTES + FCS_BYTES)]
    assert len(p) == STATUS_PAYLOAD_BYTES and p[0] == STATUS_TYPE, psdu.hex()
    (_t, wheel, reason, valve, event, tyre, chamber, floor, mic, replay, addr, fmt, last,
     filt_addr, filt_fcs) = struct.unpack("<BBBBBHHIBBBBBHH", p)
    return {"wheel": wheel, "reason": reason, "valve": valve, "floor": floor, "last": last,
            "mic": mic, "replay": replay, "addr": addr, "format": fmt,
            "filt_addr": filt_addr, "filt_fcs": filt_fcs}


def polled_status(b: Bench) -> dict:
    """Poll rim_fl as the transmitter does (a fresh counter) and decode its reply."""
    since = b.t_cyc
    b.air_send(frame(fresh(b), dst=RIM_FL_SHORT, payload=POLL_FL), CHANNEL)
    b.run(REPLY_S)
    frames = [e for e in b.air_frames() if e.fields["src"] == RIM and int(e.fields["t0"]) > since]
    assert len(frames) == 1, f"{len(frames)} replies from the rim to one poll"
    return decode_status(bytes.fromhex(str(frames[-1].fields["psdu"])))


def counters(s: dict) -> dict:
    return {k: s[k] for k in COUNTERS}


def opened(b: Bench) -> list:
    return [(r, t) for r in paths.RIMS for t, lv in b.pin_edges(r, "B5") if lv == 1]


@pytest.fixture(scope="module")
def bench():
    with Bench({"gateway": IDLE_GW, "transmitter": IDLE_RFA1, "rim_fr": IDLE_RFA1,
                "rim_rl": IDLE_RFA1, "rim_rr": IDLE_RFA1}) as b:
        b.run(BOOT_S)
        # a genuine trigger for FR only: accepted by FL (raises its floor), opens nothing here;
        # it is the frame replayed below
        b.genuine = frame(GENUINE_CTR, payload=FIRE_FR)
        b.air_send(b.genuine, CHANNEL)
        b.run(SETTLE_S)
        b.next_ctr = GENUINE_CTR
        s = polled_status(b)
        assert s["floor"] == GENUINE_CTR + 1 and all(v == 0 for v in counters(s).values()), s
        b.counted = []
        yield b


def fresh(b: Bench) -> int:
    b.next_ctr += 1
    return b.next_ctr


# case -> (builder, the one counter it must raise, the rim's UART verdict if it reaches the firmware)
CASES = {
    "wrong_pan": (lambda b: frame(fresh(b), pan=0xBEEF), "filt_addr", None),
    "wrong_destination": (lambda b: frame(fresh(b), dst=0x0002), "filt_addr", None),
    "broadcast_pan": (lambda b: frame(fresh(b), pan=0xFFFF), "addr", 6),      # passes the radio's filter
    "bad_fcs": (lambda b: (lambda f: f[:-1] + bytes([f[-1] ^ 0x5A]))(frame(fresh(b))), "filt_fcs", None),
    "truncated": (lambda b: with_fcs(frame(fresh(b))[:12]), "format", 2),     # cut in the auxiliary header
    "short_payload": (lambda b: with_fcs(frame(fresh(b))[:HDR_BYTES + 2]), "format", 2),
    "forged_mic": (lambda b: frame(fresh(b), key=b"not-the-key-0000"), "mic", 9),
    "replayed_counter": (lambda b: b.genuine, "replay", 10),
    "old_counter": (lambda b: frame(GENUINE_CTR - 1), "replay", 10),
}


@pytest.mark.parametrize("case", list(CASES))
def test_each_bad_frame_raises_exactly_its_counter(bench, case):
    build, counter, verdict = CASES[case]
    b = bench
    before = counters(polled_status(b))
    n_uart = len(b.uart_lines(RIM))
    since = b.t_cyc
    b.air_send(build(b), CHANNEL)
    b.run(SETTLE_S)
    if case == "old_counter":
        # a stale trigger for this wheel is answered in its confirmation slot with a
        # REJECT notice carrying the floor (issue 13: the transmitter resynchronises);
        # with nobody to ACK it, its retries end within NOTICE_S
        b.run(NOTICE_S)
        notices = [decode_status(bytes.fromhex(str(e.fields["psdu"]))) for e in b.air_frames()
                   if e.fields["src"] == RIM and int(e.fields["t0"]) > since]
        assert notices and all(n["reason"] == REASON_REJECT and n["floor"] >= GENUINE_CTR + 1
                               for n in notices), notices
    after = polled_status(b)
    delta = {k: after[k] - before[k] for k in COUNTERS}
    assert delta == {k: int(k == counter) for k in COUNTERS}, (case, delta)
    rejects = [l for _, l in b.uart_lines(RIM)[n_uart:] if l.startswith("reject")]
    if verdict is None:
        assert rejects == []                     # dropped by the radio: the firmware never saw it
    else:
        assert len(rejects) == 1 and rejects[0].startswith(f"reject v={verdict} "), rejects
        assert after["last"] == verdict
    assert opened(b) == []
    b.counted.append(counter)


def test_uart_report_matches_the_status_frame(bench):
    b = bench
    b.run(1.1)                                   # a report line (every 1 s) after the last poll
    s = polled_status(b)
    lines = [l for _, l in b.uart_lines(RIM) if l.startswith("status ")]
    m = re.search(r"rej=(\d+)/(\d+)/(\d+)/(\d+) filt=(\d+)/(\d+)$", lines[-1])
    assert m, lines[-1]
    assert tuple(int(x) for x in m.groups()) == tuple(s[k] for k in COUNTERS)
    assert opened(b) == []
    # every case run above was counted once, in its class
    want = {k: 0 for k in COUNTERS}
    for counter in b.counted:
        want[counter] += 1
    assert counters(s) == want, s
