"""Ctrl-C loses nothing and says so (issue 14, point 4): one line, no traceback; the
outputs written so far closed and renamed *.partial.*; the summary of what ran written
with "complete": false; inspect shows its table so far. The interrupts come at a point
of virtual time or of the output, never after a wall-clock delay."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import can

from harness import inspection, paths, runs

LIB = paths.ROOT / "plant" / "scenarios"


def sigint_as_a_terminal_leaves_it() -> None:
    """Popen's preexec_fn for a child that a test stops with Ctrl-C: SIGINT at its
    default. A background job (a CI started with &) inherits it ignored, and
    Python then keeps ignoring it: the Ctrl-C would never arrive."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_an_interrupted_run_marks_its_outputs_partial(tmp_path):
    def ctrl_c_at_1s(t, end):
        if t >= 1.0:
            raise KeyboardInterrupt
    rep = tmp_path / "rep"
    try:
        runs.run_one(LIB / "ccrs_50.toml", rep, ctrl_c_at_1s)
        raise AssertionError("not interrupted")
    except runs.Interrupted as exc:
        s = exc.summary
    assert s["complete"] is False and 1.0 <= s["virtual_time_s"] < 1.01 and s["duration_s"] == 6.0
    assert s["verdict"]["reasons"] == ["interrupted (Ctrl-C)"]
    assert json.loads((rep / "summary.json").read_text()) == s
    assert not (rep / "can.log").exists()
    frames = list(can.LogReader(str(rep / "can.partial.log")))     # closed: every line whole
    assert frames and "can.partial.log" in s["partial_outputs"]
    assert max(m.timestamp for m in frames) - frames[0].timestamp < 1.01
    assert s["partial_outputs"] == ["can.partial.log", "air.partial.pcap"] and not (rep / "air.pcap").exists()
    pcap = (rep / "air.partial.pcap").read_bytes()
    assert pcap[:4] == bytes.fromhex("4d3cb2a1") and len(pcap) > 24       # closed, records whole


def test_junit_of_an_interrupted_library_run():
    """The run in progress and the ones not started are <skipped>, with the reason."""
    from xml.etree import ElementTree as ET
    done = {"scenario": "a", "complete": True, "wall_time_s": 1.0, "triggered": False,
            "verdict": {"expected": {"triggered": False}, "passed": True, "reasons": []}}
    cut = {"scenario": "b", "complete": False, "virtual_time_s": 0.5, "duration_s": 2.0, "wall_time_s": 0.4,
           "verdict": {"expected": {}, "passed": None, "reasons": ["interrupted (Ctrl-C)"]}}
    suite = ET.fromstring(runs.junit_xml([done, cut], ["c"], 1.4))
    assert (suite.get("tests"), suite.get("failures"), suite.get("skipped")) == ("3", "0", "2")
    cases = {c.get("name"): c for c in suite.iter("testcase")}
    assert cases["a"].find("skipped") is None
    assert cases["b"].find("skipped").get("message") == "interrupted at 0.5 s of virtual time"
    assert cases["c"].find("skipped").get("message") == "not run (interrupted before)"


def _sigint_after(args, t_s):
    """Start the CLI, wait for a trace line stamped after t_s, then Ctrl-C its process group."""
    p = subprocess.Popen([sys.executable, "-m", "harness", *args], cwd=paths.ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=sigint_as_a_terminal_leaves_it)
    first = ""
    while True:
        line = p.stdout.readline()
        first += line
        if not line or int(line.split()[1]) > t_s * 16e6:
            break
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate()
    return p.returncode, first + out, err


def test_an_interrupted_trace_is_one_line_and_its_log_partial(tmp_path):
    log = tmp_path / "bus.log"
    rc, out, err = _sigint_after(["trace", "--seconds", "600", "--kinds", "uart", "--can-log", str(log)], 0.5)
    assert rc == 130 and "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("trace: interrupted (Ctrl-C) at ")
    assert err.rstrip().endswith(f"the CAN log so far is {tmp_path / 'bus.partial.log'}")
    assert not log.exists() and list(can.LogReader(str(tmp_path / "bus.partial.log")))


class _ThenCtrlC(can.BusABC):
    """A bus that gives some frames and then the user's Ctrl-C."""

    def __init__(self, frames):
        self._frames = list(frames)
        super().__init__(channel="test")

    def _recv_internal(self, timeout):
        if not self._frames:
            raise KeyboardInterrupt
        return self._frames.pop(0), False

    def send(self, msg, timeout=None):
        pass


def test_inspect_keeps_its_table_so_far():
    db = inspection.load_dbc(inspection.DEFAULT_DBC)
    frames = [can.Message(timestamp=0.01 * k, arbitration_id=0x7FF, data=b"\x00", is_extended_id=False)
              for k in range(5)]
    ins = inspection.inspect_bus(db, _ThenCtrlC(frames), 0.0)        # 0: until Ctrl-C
    assert ins.interrupted and ins.frames == 5
    assert ins.text().endswith("interrupted (Ctrl-C): the figures are those of the frames so far")
