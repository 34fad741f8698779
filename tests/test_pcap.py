"""The air as pcap for Wireshark (harness/pcap.py; issue 14, point 9): tshark, the
Debian package `make deps` installs, dissects every frame of a trigger run's capture,
finds every FCS good and checks every MIC with the vehicle key and the address table
the harness writes beside it; with a wrong key it verifies none, and a forged frame
fails under the right key."""
from __future__ import annotations

import os
import shutil
import struct
import subprocess

import pytest

from harness import cosim, paths, pcap, scenario
from harness.bench import Bench
from harness.ieee802154 import secured_frame

pytestmark = pytest.mark.skipif(shutil.which("tshark") is None, reason="tshark not installed (make deps)")

TRIGGER_RUN = """name = "pcap_trigger"
duration_s = 1.0
[ego]
speed_kmh = 50.0
brake_start_s = 0.5
brake_decel_mps2 = 15.0
[obstacle]
gap_m = 13.0
"""
FIELDS = ("frame.number", "wpan.frame_type", "wpan.security", "wpan.src16", "wpan.key_number",
          "wpan.fcs_ok", "wpan-tap.ch_num", "wpan-tap.lqi", "wpan-tap.rss", "_ws.malformed", "data.data")


def tshark(capture, config_dir) -> list[dict]:
    env = dict(os.environ, WIRESHARK_CONFIG_DIR=str(config_dir))
    args = ["tshark", "-r", str(capture), "-T", "fields", "-E", "occurrence=f"]
    for f in FIELDS:
        args += ["-e", f]
    out = subprocess.run(args, env=env, capture_output=True, text=True, check=True).stdout
    return [dict(zip(FIELDS, line.split("\t"))) for line in out.splitlines()]


@pytest.fixture(scope="module")
def trigger_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep")
    keep = []
    s = cosim.run(scenario.parse(TRIGGER_RUN), report_dir=out, keep=keep)
    assert s["triggered"]
    ev = keep[0].bench.events
    rx = [e for e in ev if e.chip == "air" and e.kind == "rx"]
    frames = [e for e in ev if e.chip == "air" and e.kind == "frame"]
    # the frames every listening radio got damaged (LQI 64), from the bench's receptions
    damaged = [i + 1 for i, f in enumerate(frames)
               if not any(r.fields["ok"] == "1" for r in rx if (r.fields["src"], r.fields["t0"]) ==
                          (f.fields["src"], f.fields["t0"]))
               and any(r.fields["reason"] in ("crc", "collision", "jam") for r in rx
                       if (r.fields["src"], r.fields["t0"]) == (f.fields["src"], f.fields["t0"]))]
    s["damaged_frames"] = damaged
    s["channels"] = [str(f.fields["ch"]) for f in frames]
    return out, s


def test_every_frame_dissected_fcs_good_every_mic_verified(trigger_run):
    rep, s = trigger_run
    rows = tshark(rep / "air.pcap", rep / "wireshark")
    assert len(rows) == s["radio"]["frames"] > 50
    assert all(r["_ws.malformed"] == "" for r in rows)
    assert all(r["wpan.fcs_ok"] == "1" for r in rows)
    assert [r["wpan-tap.ch_num"] for r in rows] == s["channels"] and "25" in s["channels"]
    assert [int(r["frame.number"]) for r in rows if r["wpan-tap.lqi"] == "64"] == s["damaged_frames"]
    assert all(r["wpan-tap.lqi"] == "255" for r in rows if int(r["frame.number"]) not in s["damaged_frames"])
    secured = [r for r in rows if r["wpan.security"] in ("1", "True")]
    assert secured and all(r["wpan.frame_type"] == "0x0001" for r in secured)
    assert [r for r in secured if r["wpan.key_number"] != "0"] == []          # every MIC checked with key 0
    assert {r["wpan.src16"] for r in secured} == {"0x0001", "0x0010", "0x0011", "0x0012", "0x0013"}
    triggers = [r for r in secured if r["wpan.src16"] == "0x0001" and r["data.data"].startswith("01")]
    assert triggers                                                           # RADIO_PT_TRIGGER on the air


def test_a_wrong_key_verifies_nothing(trigger_run, tmp_path):
    rep, _ = trigger_run
    wrong = pcap.write_wireshark_config(tmp_path / "wrong", pcap.vehicle_from_image(), key=b"not-the-key-0001")
    rows = tshark(rep / "air.pcap", wrong)
    assert rows and all(r["wpan.key_number"] == "" for r in rows)


def test_a_forged_frame_fails_under_the_right_key(tmp_path):
    v = pcap.vehicle_from_image()
    forged = secured_frame(bytes([0x20, 0]), 7, b"not-the-key-0001", v.ext_addr(pcap.TX_NODE_ID), pan=v.pan,
                           dst=pcap.RIM_SHORT_BASE, src=pcap.TX_SHORT)
    genuine = secured_frame(bytes([0x20, 0]), 8, v.key, v.ext_addr(pcap.TX_NODE_ID), pan=v.pan,
                            dst=pcap.RIM_SHORT_BASE, src=pcap.TX_SHORT)
    with Bench() as b, pcap.AirPcap(b, tmp_path / "air.pcap") as air:
        b.run(0.001)
        b.air_send(forged, v.channel, src="transmitter")
        b.run(0.002)
        b.air_send(genuine, v.channel, src="transmitter")
        b.run(0.002)
    assert air.frames >= 2
    conf = pcap.write_wireshark_config(tmp_path / "ws", v)
    rows = [r for r in tshark(tmp_path / "air.pcap", conf) if r["wpan.src16"] == "0x0001"]
    assert [r["wpan.key_number"] for r in rows[:2]] == ["", "0"]       # forged: not verified; genuine: key 0


def test_the_tap_records_follow_the_spec(trigger_run):
    """Header: magic a1b23c4d (ns), version 2.4, link type 283; each record's TAP
    header version 0 and a length that is a multiple of 4 (IEEE 802.15.4 TAP)."""
    rep, _ = trigger_run
    data = (rep / "air.pcap").read_bytes()
    magic, major, minor, _, _, snap, link = struct.unpack_from("<IHHiIII", data)
    assert (magic, major, minor, link) == (0xA1B23C4D, 2, 4, 283) and snap >= 127 + 64
    off, n, t_prev = 24, 0, 0
    while off < len(data):
        sec, ns, incl, orig = struct.unpack_from("<IIII", data, off)
        ver, _, hdr_len = struct.unpack_from("<BBH", data, off + 16)
        assert ver == 0 and hdr_len % 4 == 0 and incl == orig and ns < 10**9
        t = sec * 10**9 + ns
        assert t >= t_prev and sec >= pcap.LOG_EPOCH_S
        t_prev, off, n = t, off + 16 + incl, n + 1
    assert off == len(data) and n > 50


def test_trace_writes_the_capture_and_its_tables(tmp_path):
    import sys
    cap = tmp_path / "air.pcap"
    r = subprocess.run([sys.executable, "-m", "harness", "trace", "--seconds", "0.3", "--kinds", "crash",
                        "--pcap", str(cap)], cwd=paths.ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = tshark(cap, tmp_path / "air.wireshark")
    polls = [r for r in rows if r["wpan.security"] in ("1", "True")]
    assert polls and all(r["wpan.key_number"] == "0" and r["wpan.fcs_ok"] == "1" for r in polls)
