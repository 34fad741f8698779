"""python-can on the simulated bus: ``can.Bus(interface="simbench")``, the
python-can tools, logging by suffix, mirroring, and the DBC-driven inspection."""
from __future__ import annotations

import os
import subprocess
import sys

import can
import pytest
from cantools.autosar.end_to_end import check_profile2_crc

from harness import dbc, paths
from harness.bench import Bench, F_CPU_HZ
from harness.buslog import BusLog
from harness.inspection import Inspector, inspect_log, load_dbc
from harness.mirror import CanMirror

DBC = dbc.DBC_PATH
db = dbc.database()
STATUS = db.get_message_by_name("GW_Status")
SENSOR = db.get_message_by_name("SNS_Object")
DYN = db.get_message_by_name("ESC_VehicleDynamics")
STATUS_CYCLE_S = STATUS.cycle_time / 1000
QUIET = {"gateway": paths.test_image("busy_at90can128")}     # a gateway that stays off the bus


def data_ids(msg) -> list[int]:
    return dbc.data_ids(msg)


def e2e_frame(msg, counter: int, **signals) -> bytes:
    return dbc.encode(msg, counter, **signals)


def test_entry_point_is_registered():
    assert "simbench" in can.interfaces.BACKENDS or any(
        ep.name == "simbench" for ep in __import__("importlib.metadata").metadata.entry_points(
            group="can.interface"))


def test_round_trip_decoded_with_the_dbc():
    """The sensor and the ESC through python-can, the gateway's answer back
    through python-can, decoded by cantools from the DBC, E2E checked."""
    with Bench() as bench, can.Bus(interface="simbench", bench=bench) as bus:
        for k in range(20):
            bus.send(can.Message(arbitration_id=SENSOR.frame_id, is_extended_id=False,
                                 data=e2e_frame(SENSOR, k, SNS_ObjValid=1, SNS_ObjDistance=80.0,
                                                SNS_ObjRelSpeed=-2.0, SNS_ObjQuality=90)))
            bus.send(can.Message(arbitration_id=DYN.frame_id, is_extended_id=False,
                                 data=e2e_frame(DYN, k, ESC_VehicleSpeed=20.0, ESC_DriveDirection=1)))
            bench.run(0.01)
        status = []
        while len(status) < 5:
            msg = bus.recv(timeout=0.05)
            assert msg is not None, "the gateway stopped sending its status"
            if msg.arbitration_id == STATUS.frame_id:
                status.append(msg)
        for m in status:
            counter = m.data[1] & 0x0F
            assert check_profile2_crc(bytes(m.data), data_ids(STATUS)[counter])
        sig = STATUS.decode(bytes(status[-1].data))
        assert str(sig["GW_SensorValid"]) == "Valid" and str(sig["GW_DynamicsValid"]) == "Valid"
        # python-can timestamps are virtual seconds, spaced by the DBC's cycle
        gaps = [b.timestamp - a.timestamp for a, b in zip(status, status[1:])]
        assert all(abs(g - STATUS_CYCLE_S) < 0.001 for g in gaps), gaps


def test_recv_waits_in_virtual_time():
    with Bench(QUIET) as bench, can.Bus(interface="simbench", bench=bench) as bus:
        t0 = bench.t_cyc
        assert bus.recv(timeout=0.25) is None
        assert bench.t_cyc - t0 == round(0.25 * F_CPU_HZ)


def test_send_blocks_until_the_frame_was_on_the_bus_and_own_messages():
    with Bench(QUIET) as bench, can.Bus(interface="simbench", bench=bench,
                                         receive_own_messages=True) as bus:
        bus.send(can.Message(arbitration_id=0x321, data=b"\x01\x02", is_extended_id=False))
        frames = [e for e in bench.can_frames() if e.fields["id"] == "0x321"]
        assert len(frames) == 1
        own = bus.recv(timeout=0)
        assert own.arbitration_id == 0x321 and not own.is_rx
        assert own.timestamp == frames[0].t_s


def test_a_frame_nobody_acknowledges_raises():
    with Bench(QUIET) as bench, can.Bus(interface="simbench", bench=bench) as bus:
        bench.can_config(harness_ack=0)     # no other ECU on the bus, the gateway is off
        with pytest.raises(can.CanOperationError, match="not transmitted"):
            bus.send(can.Message(arbitration_id=0x100, data=b"\x00"), timeout=0.01)


def test_two_buses_see_each_other():
    with Bench(QUIET) as bench, can.Bus(interface="simbench", bench=bench) as a, \
            can.Bus(interface="simbench", bench=bench) as b:
        a.send(can.Message(arbitration_id=0x222, data=b"hi", is_extended_id=False))
        got = b.recv(timeout=0.01)
        assert got is not None and got.arbitration_id == 0x222 and bytes(got.data) == b"hi"
        assert a.recv(timeout=0) is None            # not its own, by default


def test_a_bus_of_its_own_starts_and_stops_a_bench(tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "SIM_STATE_FILE", tmp_path / "none.json")
    with can.Bus(interface="simbench") as bus:
        msg = bus.recv(timeout=0.1)
        assert msg is not None and msg.arbitration_id == STATUS.frame_id
        proc = bus.bench._proc
    assert proc.poll() is not None


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf", ".csv"])
def test_bus_log_in_the_format_of_the_suffix(tmp_path, suffix):
    path = tmp_path / f"bus{suffix}"
    with Bench() as bench:
        with BusLog(bench, path) as log:
            bench.run(0.2)
        n = log.frames
        sent = [e for e in bench.can_frames()]
    assert n == len(sent) > 10
    back = list(can.LogReader(str(path)))
    assert len(back) == n
    assert [m.arbitration_id for m in back] == [int(str(e.fields["id"]), 16) for e in sent]
    # virtual seconds (some formats count from the first frame)
    assert abs((back[-1].timestamp - back[0].timestamp) - (sent[-1].t_s - sent[0].t_s)) < 1e-5
    if suffix == ".log":
        first = path.read_text().splitlines()[0]
        # candump -L: "(seconds) channel ID#DATA"
        assert first.startswith("(") and " simbench " in first and "#" in first


def test_python_can_player_replays_a_log_onto_the_bench(tmp_path, monkeypatch):
    """can.player, the python-can tool, unchanged: its own bench (no flash-sim)."""
    log = tmp_path / "in.log"
    with can.Logger(str(log)) as w:
        for i in range(3):
            w.on_message_received(can.Message(timestamp=i * 0.01, arbitration_id=0x7A0 + i,
                                              data=bytes([i]), is_extended_id=False, channel="x"))
    env = dict(os.environ, TRIGGER_CHAIN_SIM_DIR=str(tmp_path / "nosim"))
    r = subprocess.run([sys.executable, "-m", "can.player", "-i", "simbench", "--ignore-timestamps",
                        str(log)], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr


def test_mirror_forwards_every_frame():
    """To python-can's virtual interface here; SocketCAN vcan0 is the same code
    path, exercised inside the guest kernel (tests/live)."""
    out = can.Bus(interface="virtual", channel="mirror-test")
    reader = can.Bus(interface="virtual", channel="mirror-test")
    try:
        with Bench() as bench, CanMirror(bench, bus=out) as m:
            bench.run(0.05)
            sent = bench.can_frames()
        got = []
        while (msg := reader.recv(timeout=0)) is not None:
            got.append(msg)
        assert m.frames == len(sent) == len(got) > 3
        assert [x.arbitration_id for x in got] == [int(str(e.fields["id"]), 16) for e in sent]
    finally:
        out.shutdown()
        reader.shutdown()


def test_inspection_of_a_log_finds_cycles_and_e2e_failures(tmp_path):
    """A log made here: the sensor at its 10 ms cycle with one repeated counter
    and one corrupted CRC, a frame the DBC does not know."""
    log = tmp_path / "x.log"
    with can.Logger(str(log)) as w:
        t = 0.0
        for k in range(50):
            counter = k if k != 20 else 19                 # one repeat
            data = bytearray(e2e_frame(SENSOR, counter, SNS_ObjValid=1, SNS_ObjDistance=50.0 - k * 0.1))
            if k == 30:
                data[3] ^= 0x01                            # CRC now wrong
            w.on_message_received(can.Message(timestamp=t, arbitration_id=SENSOR.frame_id,
                                              data=bytes(data), is_extended_id=False))
            t += SENSOR.cycle_time / 1000
        w.on_message_received(can.Message(timestamp=t, arbitration_id=0x555, data=b"\x00",
                                          is_extended_id=False))
    ins = inspect_log(load_dbc(DBC), log)
    st = ins.by_id[(SENSOR.frame_id, False)]
    assert st.count == 50
    assert st.mean_cycle_s == pytest.approx(SENSOR.cycle_time / 1000)
    assert st.deviation == pytest.approx(0.0, abs=1e-9)
    # the repeat breaks the sequence twice (19 -> 19, then 19 -> 21)
    assert st.counter_errors == 2
    assert st.crc_errors == 1
    assert ins.unknown == {(0x555, False): 1}
    assert "SNS_ObjDistance=" in ins.text() and " m" in ins.text()


def test_inspect_cli_on_the_simulated_bus(tmp_path):
    env = dict(os.environ, TRIGGER_CHAIN_SIM_DIR=str(tmp_path / "nosim"))
    r = subprocess.run([sys.executable, "-m", "harness", "inspect", "--seconds", "0.3"],
                       capture_output=True, text=True, env=env, cwd=paths.ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    line = next(l for l in r.stdout.splitlines() if "GW_Status" in l)
    cols = line.split()
    # id, name, count, measured cycle, DBC cycle ...
    assert cols[0] == f"0x{STATUS.frame_id:03x}" and int(cols[2]) >= 25
    assert float(cols[3]) == pytest.approx(STATUS.cycle_time, abs=0.2)
    assert "bus load" in r.stdout


def test_inspect_cli_errors_are_one_line(tmp_path):
    for args, msg in [(["inspect", str(tmp_path / "nope.log")], "log not found"),
                      (["inspect", "--dbc", str(tmp_path / "no.dbc")], "DBC not found"),
                      (["inspect", "-i", "nosuchinterface"], "cannot open the bus")]:
        r = subprocess.run([sys.executable, "-m", "harness", *args], capture_output=True, text=True,
                           cwd=paths.ROOT, timeout=120)
        assert r.returncode == 2
        assert msg in r.stderr and "Traceback" not in r.stderr


def test_python_can_logger_records_the_simulated_bus(tmp_path):
    """can.logger, unchanged, on its own bench: stopped with Ctrl-C after a few
    wall seconds (how long it ran does not matter); what it logged is checked
    in virtual time."""
    import signal
    import time

    from tests.test_interrupt import sigint_as_a_terminal_leaves_it

    log = tmp_path / "out.log"
    env = dict(os.environ, TRIGGER_CHAIN_SIM_DIR=str(tmp_path / "nosim"))
    p = subprocess.Popen([sys.executable, "-m", "can.logger", "-i", "simbench", "-f", str(log)],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         preexec_fn=sigint_as_a_terminal_leaves_it)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not log.exists() or log.stat().st_size < 20_000):
            time.sleep(0.2)
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=60)
    finally:
        if p.poll() is None:    # it did not stop: fail without leaving it (and its bench) running
            p.kill()
            p.communicate()
    status = [m for m in can.LogReader(str(log)) if m.arbitration_id == STATUS.frame_id]
    assert len(status) > 20
    gaps = [b.timestamp - a.timestamp for a, b in zip(status, status[1:])]
    assert sum(gaps) / len(gaps) == pytest.approx(STATUS_CYCLE_S, rel=0.01)
