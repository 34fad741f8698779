"""CAN logs (harness/buslog.py): read back with errors that name the file and the line,
a truncated last line skipped with a warning (issue 14, point 7); written with the
epoch offset that makes can-utils read them right (point 10)."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys

import can
import pytest

from harness import cosim, paths, scenario
from harness.buslog import LOG_EPOCH_S, LogError, read_log, virtual_s

LINES = ["(946684800.010000) simbench 0A0#680000FFFFFF4F00 R",
         "(946684800.020000) simbench 0A0#230100FFFFFF4F00 R"]


def test_a_bad_candump_line_names_the_file_and_line(tmp_path):
    bad = tmp_path / "bad.log"
    for n, line in ((2, "(946684800.03) simbench 0A0#23zz"), (2, "(946684800.03) simbench 0A0#2301F"),
                    (2, "(946684800.03) simbench"), (1, "garbage")):
        text = "\n".join(LINES[: n - 1] + [line] + LINES[n - 1:]) + "\n"
        bad.write_text(text)
        with pytest.raises(LogError, match=rf"^{re.escape(str(bad))}:{n}: not a candump -L line"):
            list(read_log(bad))


def test_a_truncated_last_line_is_skipped_with_a_warning(tmp_path):
    cut = tmp_path / "cut.log"
    cut.write_text("\n".join(LINES) + "\n(946684800.0300")         # the writer was stopped mid-line
    warnings = []
    msgs = list(read_log(cut, warn=warnings.append))
    assert [m.timestamp for m in msgs] == [946684800.01, 946684800.02]
    assert warnings == [f"{cut}:3: the last line is cut short ('(946684800.0300'), skipped"]
    whole = tmp_path / "whole.log"
    whole.write_text("\n".join(LINES) + "\n(946684800.0300\n")     # ... but a whole bad line is an error
    with pytest.raises(LogError, match=":3: "):
        list(read_log(whole))


@pytest.mark.parametrize("name,fragment", [
    ("garbage.blf", "garbage.blf: not a readable .blf log: "),
    ("bus.mf4", "bus.mf4: python-can cannot read .mf4 logs without the asammdf package; use one of .asc"),
    ("bus.xyz", 'No read support for unknown log format ".xyz" (python-can reads .asc'),
])
def test_inspect_of_an_unreadable_file_is_one_line(tmp_path, name, fragment):
    f = tmp_path / name
    f.write_bytes(b"\x00garbage" * 20)
    r = subprocess.run([sys.executable, "-m", "harness", "inspect", "--plain", str(f)], cwd=paths.ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and fragment in r.stderr, r.stderr


def test_trace_refuses_a_log_format_it_cannot_write(tmp_path):
    r = subprocess.run([sys.executable, "-m", "harness", "trace", "--can-log", str(tmp_path / "bus.mf4")],
                       cwd=paths.ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "cannot write .mf4 logs without the asammdf package" in r.stderr


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    s = cosim.run(scenario.load(paths.ROOT / "plant" / "scenarios" / "nt_standstill.toml"), report_dir=out)
    return out / "can.log", s


def test_a_run_log_carries_the_epoch_and_the_virtual_time(run_log):
    log, s = run_log
    msgs = list(read_log(log))
    assert len(msgs) == s["can"]["frames"]
    assert all(m.timestamp >= LOG_EPOCH_S for m in msgs)
    t = [virtual_s(m.timestamp) for m in msgs]
    assert 0 < t[0] < 0.02 and t[-1] <= s["virtual_time_s"]     # GW_Status every 10 ms from the start


@pytest.mark.skipif(shutil.which("log2asc") is None, reason="can-utils not installed (make deps)")
def test_log2asc_reads_a_run_log_with_one_header_and_its_timestamps(run_log, tmp_path):
    """can-utils' log2asc: one header, dated 2000-01-01 (the epoch), each frame's time
    from the first frame as log2asc writes it, equal to the log's to the microsecond.
    A log stamped from 0 made it take every frame of the first second for the first."""
    log, s = run_log
    asc = tmp_path / "run.asc"
    subprocess.run(["log2asc", "-I", str(log), "-O", str(asc), "simbench"], check=True)
    text = asc.read_text()
    assert text.count("date ") == 1 and text.startswith("date Sat Jan  1 00:00:00 2000")
    rows = [ln.split() for ln in text.splitlines() if re.match(r"\s+\d+\.\d{6} 1 ", ln)]
    msgs = list(read_log(log))
    assert len(rows) == len(msgs) == s["can"]["frames"]
    t0 = msgs[0].timestamp
    for row, m in zip(rows, msgs):
        assert float(row[0]) == pytest.approx(m.timestamp - t0, abs=1.5e-6)
        assert int(row[2], 16) == m.arbitration_id
        assert bytes(int(b, 16) for b in row[6:6 + int(row[5])]) == bytes(m.data)
    # python-can reads log2asc's file back: the same frames
    back = list(can.LogReader(str(asc)))
    assert [m.arbitration_id for m in back] == [m.arbitration_id for m in msgs]
