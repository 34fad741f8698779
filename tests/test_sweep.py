"""Sweep files, run keys, judging, bounds and rows (harness/sweep/), without Dask.

The sweeps themselves on Dask (embedded and distributed) are in
tests/test_sweep_dask.py.
"""
from __future__ import annotations

import json
import socket
import subprocess
import sys
import types

import pytest
from scipy.optimize import brentq
from scipy.stats import binom

from harness import paths, scenario
from harness.sweep import judge, report, spec, store

BASE = """
name = "t"
base = "ccrs_50"
"""


def parse(text: str, build_id: str = "b1") -> spec.Sweep:
    return spec.parse(BASE + text, "t.toml", build_id=build_id)


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "harness", "sweep", *args], capture_output=True, text=True,
                          cwd=paths.ROOT)


# -- the file --------------------------------------------------------------------------


def test_the_shipped_sweeps_list_what_their_comments_say():
    """What the README's first sweep and the big one would run, without running them:
    3 speeds x 2 gaps x 2 repetitions, and 192 cases x 53 random draws."""
    for name, runs in (("ccr_speed_gap", 3 * 2 * 2), ("decision_space", 192 * 53)):
        r = cli(f"sweeps/{name}.toml", "--list")
        assert r.returncode == 0, r.stderr
        assert r.stderr == f"{runs} runs (0 duplicate points skipped)\n", r.stderr
        assert len(r.stdout.splitlines()) == runs


def test_a_range_includes_its_end_and_a_list_is_taken_as_given():
    s = parse("[axes]\nego.speed_kmh = {from = 10, to = 160, step = 10}\n"
              '"obstacle.gap_m" = [20.0, 40.5]\n[axes.road]\nmu = {from = 0.3, to = 0.9, step = 0.1}\n')
    assert [a.name for a in s.axes] == ["ego.speed_kmh", "obstacle.gap_m", "road.mu"]
    assert s.axes[0].values == tuple(range(10, 161, 10))            # 16 values, 160 included
    assert s.axes[2].values == (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)   # no 0.30000000000000004, 0.9 included
    assert len(s.runs) == 16 * 2 * 7
    r = s.runs[-1]
    assert r.point == {"ego.speed_kmh": 160, "obstacle.gap_m": 40.5, "road.mu": 0.9}
    assert r.scenario["ego"]["speed_kmh"] == 160.0 and r.scenario["road"]["mu"] == 0.9
    # the rest is the base scenario's, defaults filled
    lib = scenario.load(scenario.LIBRARY / "ccrs_50.toml")
    assert r.scenario["ego"]["brake_start_s"] == lib["ego"]["brake_start_s"]
    assert r.scenario["sensor"] == lib["sensor"]
    assert scenario.parse(r.toml).values == r.scenario.values


def test_random_axes_are_seeded_joint_samples_in_their_range():
    text = ('[axes]\n"sensor.dropout" = {dist = "uniform", lo = 0.0, hi = 0.3}\n'
            '"sensor.seed" = {dist = "integers", lo = 1, hi = 1000}\n"ego.speed_kmh" = [30, 60]\n'
            "[random]\nsamples = 50\nseed = 7\n")
    a, b = parse(text), parse(text)
    assert len(a.runs) == 100 and [r.key for r in a.runs] == [r.key for r in b.runs]
    drops = [r.point["sensor.dropout"] for r in a.runs]
    assert all(0.0 <= d <= 0.3 for d in drops) and len(set(drops)) == 50
    # the same 50 draws at each grid point
    assert [r.point["ego.speed_kmh"] for r in a.runs[::50]] == [30, 60] and drops[:50] == drops[50:]
    assert all(isinstance(r.point["sensor.seed"], int) and 1 <= r.point["sensor.seed"] <= 1000 for r in a.runs)
    c = parse(text.replace("seed = 7", "seed = 8"))
    assert [r.key for r in c.runs] != [r.key for r in a.runs]


def test_repetitions_step_the_seeds_and_the_key_follows_scenario_and_build():
    s = parse("repetitions = 3\n[axes]\nego.speed_kmh = [40, 50]\n")
    assert len(s.runs) == 6
    assert [r.scenario["sensor"]["seed"] for r in s.runs[:3]] == [1, 2, 3]
    assert [r.scenario["radio"]["seed"] for r in s.runs[:3]] == [1, 2, 3]
    assert [r.point["repetition"] for r in s.runs[:3]] == [0, 1, 2]
    assert len({r.key for r in s.runs}) == 6
    again = parse("repetitions = 3\n[axes]\nego.speed_kmh = [40, 50]\n")
    assert [r.key for r in again.runs] == [r.key for r in s.runs]
    other_build = parse("repetitions = 3\n[axes]\nego.speed_kmh = [40, 50]\n", build_id="b2")
    assert not {r.key for r in other_build.runs} & {r.key for r in s.runs}
    # a point that resolves to a scenario already in the sweep runs once
    dup = parse("[axes]\nego.speed_kmh = [50, 50.0, 60]\n")
    assert len(dup.runs) == 2 and dup.duplicates == 1


@pytest.mark.parametrize("text,message", [
    ("[axes]\nego.speeed_kmh = [1]\n", "t.toml: axes.ego.speeed_kmh: 'ego.speeed_kmh' is not a scenario key"),
    ('[axes]\n"tyre.mu" = [1]\n', "t.toml: axes.tyre.mu: 'tyre.mu' is not a scenario key"),
    ("[axes]\nego.speed_kmh = []\n", "t.toml: axes.ego.speed_kmh: empty axis (an empty list)"),
    ("[axes]\nego.speed_kmh = {from = 50, to = 10, step = 10}\n",
     "t.toml: axes.ego.speed_kmh: empty axis (from 50 to 10 gives no value)"),
    ("[axes]\nego.speed_kmh = {from = 10, to = 50, step = 0}\n", "t.toml: axes.ego.speed_kmh.step: must be > 0"),
    ("[axes]\nego.speed_kmh = {from = 10, to = 50}\n", "t.toml: axes.ego.speed_kmh: a range needs from, to and step"),
    ('[axes]\nego.speed_kmh = {dist = "uniform", lo = 60, hi = 10}\n[random]\nsamples = 3\n',
     "t.toml: axes.ego.speed_kmh: empty axis (lo 60 > hi 10)"),
    ('[axes]\nego.speed_kmh = {dist = "uniform", lo = 10, hi = 60}\n',
     "t.toml: random.samples: required: axes ego.speed_kmh are random"),
    ("[axes]\nego.speed_kmh = [300]\n", "ego.speed_kmh: 300.0 is out of range [0.0, 250.0]"),
    ("[axes]\nego.brake_start_s = [7.0]\n", "ego.brake_start_s: 7.0 s is after the end of the scenario"),
    ("repetitions = 0\n", "t.toml: repetitions: must be an integer >= 1"),
    ("[judge]\nlate_s = 1\n", "t.toml: judge.late_s: unknown key"),
    ("speed = 3\n", "t.toml: speed: unknown key"),
    ('[axes]\n"image.rim_xx" = ["x.elf"]\n', "t.toml: axes.image.rim_xx: no chip 'rim_xx'"),
])
def test_a_mistake_is_one_line_naming_the_key(text, message):
    with pytest.raises(spec.SweepError) as e:
        parse(text)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_no_base_and_no_inline_scenario_and_a_missing_base():
    with pytest.raises(spec.SweepError, match=r"t.toml: base: required"):
        spec.parse('name = "x"\n', "t.toml", build_id="b")
    with pytest.raises(spec.SweepError, match=r"t.toml: base: no scenario 'ccrs_500'"):
        spec.parse('base = "ccrs_500"\n', "t.toml", build_id="b")
    inline = spec.parse('[scenario]\nname = "i"\nduration_s = 2.0\n[scenario.ego]\nspeed_kmh = 30.0\n'
                        '[scenario.obstacle]\ngap_m = 20.0\n', "t.toml", build_id="b")
    assert inline.runs[0].scenario["ego"]["speed_kmh"] == 30.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cli_bad_input_is_one_line_without_a_traceback(tmp_path):
    f = tmp_path / "s.toml"
    cases = [
        ('base = "ccrs_50"\n[axes]\nego.speeed_kmh = [10]\n', [],
         f"error: {f}: axes.ego.speeed_kmh: 'ego.speeed_kmh' is not a scenario key"),
        ('base = "ccrs_50"\n[axes]\nobstacle.gap_m = []\n', [], f"error: {f}: axes.obstacle.gap_m: empty axis"),
        # nothing listens on that port: the scheduler is unreachable
        ('base = "ccrs_50"\n', ["--scheduler", f"tcp://127.0.0.1:{_free_port()}", "--connect-timeout", "1"],
         "error: cannot reach the Dask scheduler at tcp://127.0.0.1:"),
        ('base = "ccrs_50"\n', ["--workers", "0"], "error: --workers: must be at least 1"),
    ]
    for text, extra, message in cases:
        f.write_text(text)
        r = cli(str(f), "--out", str(tmp_path / "out"), *extra)
        assert r.returncode == 2, r
        assert r.stderr.startswith(message) and r.stderr.count("\n") == 1, r.stderr
        assert "Traceback" not in r.stderr + r.stdout
    r = cli(str(tmp_path / "none.toml"))
    assert r.returncode == 2 and r.stderr == f"error: {tmp_path / 'none.toml'}: no such sweep file\n"
    # nothing was run, nothing written
    assert not (tmp_path / "out" / store.JOURNAL).exists()


# -- bounds ----------------------------------------------------------------------------


def test_the_upper_bounds_are_the_rule_of_three_and_clopper_pearson():
    assert report.upper_bound(0, 1000) == pytest.approx(0.003)
    assert report.upper_bound(0, 0) is None
    for k, n in [(1, 10), (3, 200), (17, 10_000)]:
        # independent: the p at which seeing k or fewer events has probability 5 %
        p = brentq(lambda p: binom.cdf(k, n, p) - 0.05, 1e-12, 1 - 1e-12)
        assert report.upper_bound(k, n) == pytest.approx(p, rel=1e-6)
    assert report.upper_bound(1, 10) == pytest.approx(0.3942, abs=1e-4)   # the textbook table value
    assert report.upper_bound(5, 5) == 1.0


# -- judging ---------------------------------------------------------------------------


def _summary(triggered: bool, t: float | None = None, lat: dict | None = None) -> dict:
    return {"triggered": triggered, "trigger_time_s": t, "latency_ms": lat or {},
            "pressure_bar": {w: {} for w in ("FL", "FR", "RL", "RR")}}


J = {"window": True, "band_m": 0.3, "slack_s": 0.005, "latency_limit_ms": 5.0}


W = (2.0, 2.02, 2.03)          # opens, closes, confirmation due: the limit is 2.035 s


@pytest.mark.parametrize("summary,window,outcome,reason", [
    (_summary(True, 2.005, dict(FL=3.3, FR=3.3, RL=3.3, RR=3.3)), W, "triggered", ""),
    (_summary(True, 1.990), W, "false", "before the window opened at 2.0 s"),
    (_summary(True, 2.036), W, "missed", "after the limit 2.035 s"),        # 2.03 + the 5 ms budget
    (_summary(False), W, "missed", "no trigger although the minimum gap fell to -0.3 m at 2.02 s (due by 2.035 s)"),
    (_summary(False), (2.0, None, None), "not_triggered", ""),         # in the band only: either is right
    (_summary(False), (None, None, None), "not_triggered", ""),
    (_summary(False), (5.99, 5.995, 5.998), "not_triggered", ""),      # due after the scenario's end
    (_summary(True, 2.0), (None, None, None), "false", "never fell to +0.3 m"),
    (_summary(True, 2.005, dict(FL=3.3, FR=5.2, RL=3.3, RR=3.3)), W, "triggered",
     "latency 5.2 ms over the limit 5.0 ms"),
    (_summary(True, 2.005, dict(FL=3.3, FR=3.3, RL=3.3)), W, "triggered", "only 3 of 4 valves opened"),
])
def test_the_verdict_against_the_window_and_the_latency_limit(summary, window, outcome, reason):
    sc = scenario.load(scenario.LIBRARY / "ccrs_50.toml")            # 6 s, no [expect]
    v = judge.verdict(summary, sc, judge.Window(*window, frames=0), J)
    assert v["outcome"] == outcome
    assert v["passed"] is (reason == "")
    assert reason in v["reasons"]


def test_the_default_slack_is_issue_12s_processing_budget():
    from harness import timing_campaign
    assert spec.Judge().slack_s == timing_campaign.PROCESSING_BUDGET_S


def test_the_verdict_against_the_scenarios_expectation():
    sc = scenario.load(scenario.LIBRARY / "nt_ghost_frame.toml")
    assert sc["expect"]["triggered"] is False
    v = judge.verdict(_summary(True, 1.0, dict(FL=3.3, FR=3.3, RL=3.3, RR=3.3)), sc, None, dict(J, window=False))
    assert v["outcome"] == "false" and "expect.triggered = false, but it did trigger" in v["reasons"]


# -- rows --------------------------------------------------------------------------------


def test_rows_keep_their_types_and_a_cut_journal_line_is_counted(tmp_path):
    import pyarrow.parquet as pq

    st = store.RowStore(tmp_path, checkpoint_s=0.0)
    st.add({"run": 1, "key": "b", "outcome": "failed", "error": "ChipError: x", "axis.ego.speed_kmh": 40})
    st.add({"run": 0, "key": "a", "outcome": "triggered", "axis.ego.speed_kmh": 40.5, "out.latency_ms.FL": 3.3})
    st.close()
    with open(tmp_path / store.JOURNAL, "a") as f:
        f.write('{"run": 2, "key": "c", "outc')                     # a power cut mid-line
    rows, bad = store.read_journal(tmp_path)
    assert [r["key"] for r in rows] == ["b", "a"] and bad == 1
    t = pq.read_table(tmp_path / store.PARQUET).to_pylist()
    assert [r["key"] for r in t] == ["a", "b"]                     # by run
    assert t[0]["axis.ego.speed_kmh"] == 40.5 and t[1]["axis.ego.speed_kmh"] == 40.0
    assert t[1]["out.latency_ms.FL"] is None and t[1]["error"] == "ChipError: x"
    csv_lines = (tmp_path / store.CSV).read_text().splitlines()
    assert csv_lines[0].split(",")[:3] == ["run", "key", "outcome"] and len(csv_lines) == 3


def test_the_tables_take_a_bounded_share_of_the_client(tmp_path, monkeypatch):
    """A table rewrite costs in proportion to the rows; at 4400 rows every 5 s it
    held the client (and the embedded scheduler in it) for most of its time and
    decision_space fell from 192 to 57 runs a minute. On a fake clock: a rewrite of
    n rows takes n ms, a row comes every 50 ms; the rewrites take at most
    2 % of the time (+ the last one), and the journal has every row."""
    now = [0.0]
    writes = []

    def slow_write(out, rows):
        writes.append(len(rows))
        now[0] += 1e-3 * len(rows)

    monkeypatch.setattr(store, "write_tables", slow_write)
    monkeypatch.setattr(store, "time", types.SimpleNamespace(monotonic=lambda: now[0]))
    st = store.RowStore(tmp_path, checkpoint_s=5.0)
    rows_n, row_every_s = 4000, 0.05
    for i in range(rows_n):
        st.add({"run": i, "key": f"k{i}", "outcome": "triggered"})
        now[0] += row_every_s
    in_tables = sum(1e-3 * n for n in writes)
    assert len(writes) >= 3
    assert in_tables <= 0.02 * now[0] + 1e-3 * writes[-1]      # 2 %: 1/CHECKPOINT_COST_RATIO
    # every 5 s, as before this bound, it would have been far more
    assert len(writes) < rows_n * row_every_s / 5 / 2
    st.close()
    rows, bad = store.read_journal(tmp_path)
    assert len(rows) == rows_n and bad == 0


def test_junit_has_one_case_per_run(tmp_path):
    import xml.etree.ElementTree as ET

    s = parse("[axes]\nego.speed_kmh = [40, 50, 60]\n")
    rows = [{"run": 0, "key": "a", "axis.ego.speed_kmh": 40, "outcome": "triggered", "passed": True, "wall_s": 1.0},
            {"run": 1, "key": "b", "axis.ego.speed_kmh": 50, "outcome": "missed", "passed": False,
             "reasons": "no trigger", "wall_s": 1.0},
            {"run": 2, "key": "c", "axis.ego.speed_kmh": 60, "outcome": "failed", "passed": False,
             "error": "ChipError: rim_fr: invalid opcode", "wall_s": 0.1}]
    suite = ET.parse(report.write_junit(tmp_path, s, rows)).getroot()
    assert suite.tag == "testsuite" and suite.get("tests") == "3"
    assert suite.get("failures") == "1" and suite.get("errors") == "1"
    cases = suite.findall("testcase")
    assert [c.get("name") for c in cases] == ["run 0 (ego.speed_kmh=40)", "run 1 (ego.speed_kmh=50)",
                                              "run 2 (ego.speed_kmh=60)"]
    assert cases[1].find("failure").get("message") == "no trigger"
    assert "invalid opcode" in cases[2].find("error").get("message")
    assert json.loads(json.dumps(report.counts(rows))) == {"triggered": 1, "not_triggered": 0, "missed": 1,
                                                           "false": 0, "failed": 1}


@pytest.mark.parametrize("tty", [False, True])
def test_progress_on_a_terminal_and_off_it(tty):
    import io

    from harness.sweep.engine import Progress

    buf = io.StringIO()
    pr = Progress(total=3, done=1, tty=tty, stream=buf)
    pr.update({"outcome": "triggered"})
    pr.update({"outcome": "failed"})
    pr.close()
    text = buf.getvalue()
    if tty:
        assert "3/3" in text and "1 failed" in text
    else:
        assert text.splitlines()[-1].startswith("sweep: 3/3 runs, ") and text.endswith(", 1 failed\n")
