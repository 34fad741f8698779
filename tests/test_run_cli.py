"""`python -m harness run` (harness/runs.py): each scenario judged by its [expect], several
scenarios or a folder in one command, JUnit XML for CI, outputs checked before the run,
and Ctrl-C losing nothing."""
from __future__ import annotations

import json
import subprocess
import sys
from xml.etree import ElementTree as ET

import pytest

from harness import paths

LIB = paths.ROOT / "plant" / "scenarios"

# a trigger the library would not expect: 50 km/h, 13 m before a stationary target
TRIGGERS = """name = "{name}"
duration_s = {duration}
[ego]
speed_kmh = 50.0
brake_start_s = 0.2
brake_decel_mps2 = 15.0
[obstacle]
gap_m = 13.0
[expect]
triggered = {expect}
"""


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "harness", "run", *map(str, args)], cwd=paths.ROOT,
                          capture_output=True, text=True, **kw)


def scenario(tmp_path, name="wrongly_expected", expect="false", duration=0.3):
    f = tmp_path / f"{name}.toml"
    f.write_text(TRIGGERS.format(name=name, expect=expect, duration=duration))
    return f


def test_a_run_that_contradicts_its_expectation_fails(tmp_path):
    r = run(scenario(tmp_path), "--json", tmp_path / "o.json")
    assert r.returncode == 1, r.stderr
    s = json.loads(r.stdout)
    assert s["triggered"] is True and s["complete"] is True
    assert s["verdict"]["expected"] == {"triggered": False} and s["verdict"]["passed"] is False
    assert s["verdict"]["reasons"] == [f"triggered at {s['trigger_time_s']} s: expected no trigger"]
    assert "expectation not met" in r.stderr and "wrongly_expected" in r.stderr
    assert json.loads((tmp_path / "o.json").read_text()) == s


def test_several_files_and_a_folder_with_junit(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    scenario(lib, "a_wrong", "false")
    scenario(lib, "b_right", "true")
    (lib / "c_none.toml").write_text(TRIGGERS.format(name="c_none", expect="true", duration=0.3)
                                     .replace("[expect]\ntriggered = true\n", ""))
    standstill = tmp_path / "nt_standstill.toml"          # the library's, shortened
    standstill.write_text((LIB / "nt_standstill.toml").read_text().replace("duration_s = 2.0", "duration_s = 0.3"))
    r = run(lib, standstill, "--junit", tmp_path / "junit.xml", "--report", tmp_path / "rep",
            "--json", tmp_path / "all.json")
    assert r.returncode == 1, r.stderr
    lines = r.stdout.splitlines()
    assert [ln.split()[0] for ln in lines[:4]] == ["FAIL", "PASS", "RAN", "PASS"]
    assert lines[4] == "2 passed, 1 failed, 1 without [expect]"
    all_ = json.loads((tmp_path / "all.json").read_text())
    assert all_["complete"] is True and all_["failed"] == ["a_wrong"] and len(all_["runs"]) == 4
    for name in ("a_wrong", "b_right", "c_none", "nt_standstill"):
        assert (tmp_path / "rep" / name / "summary.json").exists()
    suite = ET.parse(tmp_path / "junit.xml").getroot()
    assert suite.tag == "testsuite" and suite.get("tests") == "4" and suite.get("failures") == "1"
    cases = {c.get("name"): c for c in suite.iter("testcase")}
    assert set(cases) == {"a_wrong", "b_right", "c_none", "nt_standstill"}
    assert cases["a_wrong"].find("failure").get("message").endswith("expected no trigger")
    assert cases["b_right"].find("failure") is None and cases["nt_standstill"].find("failure") is None
    assert cases["c_none"].find("properties/property").get("value") == "none"


@pytest.mark.parametrize("option,target,fragment", [
    ("--json", "/nonexistent/o.json", "--json /nonexistent/o.json: the folder /nonexistent does not exist"),
    ("--junit", "{tmp}", "--junit {tmp}: is a folder, give a file name"),
    ("--report", "{tmp}/afile", "--report {tmp}/afile: is a file, give a folder"),
])
def test_an_output_that_cannot_be_written_is_refused_before_the_run(tmp_path, option, target, fragment):
    (tmp_path / "afile").write_text("")
    target, fragment = target.format(tmp=tmp_path), fragment.format(tmp=tmp_path)
    r = run(LIB / "nt_standstill.toml", option, target)
    assert r.returncode == 2 and r.stdout == ""           # nothing ran: no summary
    assert r.stderr == f"error: {fragment}" + r.stderr[len(fragment) + 7:] and r.stderr.count("\n") == 1


def test_benchmark_and_trace_check_their_outputs_first():
    for args in (["benchmark", "--json", "/nonexistent/b.json"],
                 ["trace", "--can-log", "/nonexistent/bus.log"]):
        r = subprocess.run([sys.executable, "-m", "harness", *args], cwd=paths.ROOT, capture_output=True, text=True)
        assert r.returncode == 2 and r.stdout == "" and r.stderr.startswith(f"error: {args[1]} /nonexistent/")
