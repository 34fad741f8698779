"""DBC hygiene (issue 14, point 11): cantools (strict) and canmatrix load the database
cleanly, every NotAvailable code inside its signal's range; each E2E stream starts at
counter 1, as AUTOSAR's E2E_P02Protect (increment, then send); an independent profile 2
implementation agrees with every protected frame on the bench byte for byte."""
from __future__ import annotations

import logging

import cantools
import pytest

from harness import cosim, dbc, paths, scenario
from harness.bench import Bench


def crc8h2f(data: bytes) -> int:
    """CRC-8H2F of the AUTOSAR CRC library: polynomial 0x2F, initial value 0xFF, final
    XOR 0xFF, not reflected (check value over "123456789": 0xDF)."""
    reg = 0xFF
    for b in data:
        reg ^= b
        for _ in range(8):
            reg = ((reg << 1) ^ 0x2F) & 0xFF if reg & 0x80 else (reg << 1) & 0xFF
    return reg ^ 0xFF


def p02_crc(frame: bytes, data_ids: list[int]) -> int:
    """E2E profile 2: the CRC over bytes 1..n-1 then the data id DataIDList[counter]."""
    return crc8h2f(frame[1:] + bytes([data_ids[frame[1] & 0x0F]]))


def test_crc8h2f_check_value():
    assert crc8h2f(b"123456789") == 0xDF


def test_canmatrix_and_cantools_load_it_cleanly(caplog):
    import canmatrix.formats
    cantools.database.load_file(str(dbc.DBC_PATH), strict=True)
    with caplog.at_level(logging.WARNING):
        db = canmatrix.formats.loadp_flat(str(dbc.DBC_PATH))
    assert [r for r in caplog.records if r.levelno >= logging.WARNING] == []
    assert len(db.frames) == len(dbc.database().messages)
    n = 0
    for frame in db.frames:
        for sig in frame.signals:
            for raw, name in sig.values.items():
                phys = sig.raw2phys(int(raw))
                assert sig.min <= phys <= sig.max, (frame.name, sig.name, name)
                n += 1
    assert n > 11


def test_the_cmd_mac_comment_names_the_identifier():
    sig = dbc.message("TST_Command").get_signal_by_name("CMD_MAC")
    assert "CAN identifier 0x6F0" in sig.comment and "data id" not in sig.comment


@pytest.fixture(scope="module")
def run_frames():
    keep = []
    cosim.run(scenario.load(paths.ROOT / "plant" / "scenarios" / "nt_standstill.toml"), keep=keep)
    return [e for e in keep[0].bench.events if e.chip == "can" and e.kind == "frame"]


def _protected():
    return {m.frame_id: m for m in dbc.database().messages if dbc.data_ids(m)}


def test_every_stream_starts_at_counter_1(run_frames):
    first = {}
    for e in run_frames:
        fid = int(str(e.fields["id"]), 16)
        if fid in _protected() and fid not in first:
            first[fid] = bytes.fromhex(str(e.fields["data"]))[1] & 0x0F
    names = {_protected()[f].name: c for f, c in first.items()}
    assert {"SNS_Object", "ESC_VehicleDynamics", "GW_Status"} <= set(names)
    assert set(names.values()) == {dbc.E2E_FIRST_COUNTER} == {1}, names


def test_independent_e2e_agrees_byte_for_byte(run_frames):
    prot = _protected()
    n = 0
    for e in run_frames:
        msg = prot.get(int(str(e.fields["id"]), 16))
        if msg is None:
            continue
        data = bytes.fromhex(str(e.fields["data"]))
        assert data[0] == p02_crc(data, dbc.data_ids(msg)), (msg.name, data.hex())
        assert dbc.e2e_ok(msg, data)
        n += 1
    assert n > 400           # 2 s: the sensor, the ESC and GW_Status every 10 ms


def test_gateway_streams_after_a_reset_start_at_1():
    with Bench() as b:
        b.run(0.05)
        b.reset("gateway")
        t_reset = b.t_cyc
        b.run(0.1)
        status = dbc.message("GW_Status").frame_id
        after = [bytes.fromhex(str(e.fields["data"])) for e in b.can_frames()
                 if int(str(e.fields["id"]), 16) == status and e.t_cyc > t_reset]
    assert after and after[0][1] & 0x0F == 1 and after[1][1] & 0x0F == 2
