"""Sweeps on Dask for real (docs/sweeps.md): the embedded LocalCluster, and a
`dask scheduler` with two `dask worker` processes on the loopback address.

The sweep is small and short (0.6 s of virtual time a run): two speeds at
which CCRs-like runs must trigger, each with the project's images and with
rim_fr running the bad_opcode test image (a chip crash: a failed run that must
be a row, not the end of the sweep). The resume goes through the scheduler of
the distributed test (the engine is the same; its workers are up already),
and there a worker is killed in the middle of a run: Dask runs it again.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from harness import cosim, paths, scenario
from harness.sweep import report, spec, store
from tests.test_interrupt import sigint_as_a_terminal_leaves_it

SWEEP = f"""
name = "dask_small"
base = "ccrs_50"
[scenario]
duration_s = 0.6
[scenario.ego]
brake_start_s = 0.5
[scenario.obstacle]
gap_m = 25.0
[axes]
ego.speed_kmh = [60, 66]
"image.rim_fr" = ["", "{paths.test_image('bad_opcode')}"]
[judge]
latency_limit_ms = 5.0
"""
DASK = Path(sys.executable).parent / "dask"
# columns that depend on where and when a run ran, not on what it computed
WHERE = {"wall_s", "cpu_s", "bench_cpu_s", "worker"}


def sweep_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "harness", "sweep", *args], capture_output=True, text=True,
                          cwd=paths.ROOT)


def table(out: Path) -> list[dict]:
    import pyarrow.parquet as pq
    return pq.read_table(out / store.PARQUET).to_pylist()


def what(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in WHERE} for r in rows]


pytestmark = [pytest.mark.xdist_group("sweep_dask"),     # one worker: the embedded sweep runs once
              pytest.mark.slow]                        # make test-slow (a cluster of its own)


@pytest.fixture(scope="module")
def embedded(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    f = d / "small.toml"
    f.write_text(SWEEP)
    r = sweep_cli(str(f), "--workers", "2", "--out", str(d / "out"))
    return f, d / "out", r


def test_a_small_sweep_on_the_embedded_cluster(embedded):
    f, out, r = embedded
    assert r.returncode == 1, r.stderr          # two runs failed: the sweep says so
    assert "sweep: 4/4 runs" in r.stderr          # plain progress lines (no terminal here)
    sw = spec.load(f)
    rows = table(out)
    assert [x["key"] for x in rows] == [x.key for x in sw.runs]
    crashed = [x for x in rows if x["axis.image.rim_fr"]]
    good = [x for x in rows if not x["axis.image.rim_fr"]]
    assert len(crashed) == 2 and len(good) == 2
    for x in crashed:
        assert x["outcome"] == "failed" and x["passed"] is False
        assert x["error"].startswith("ChipError: rim_fr: crash at t=") and "invalid opcode" in x["error"].lower()
        assert x["in.image.rim_fr"] == str(paths.test_image("bad_opcode"))
    for x in good:
        assert x["outcome"] == "triggered" and x["passed"], x["reasons"]
        assert x["in.ego.speed_kmh"] == x["axis.ego.speed_kmh"] and x["in.obstacle.gap_m"] == 25.0
        assert x["window_open_s"] <= x["out.trigger_time_s"] <= x["trigger_limit_s"]
        assert x["build_id"] == paths.build_id() and x["error"] is None
        assert 0 < x["bench_cpu_s"] < x["cpu_s"]
    # the same run outside the sweep and Dask gives the same trigger and collision
    run0 = next(r for r in sw.runs if r.key == good[0]["key"])
    direct = cosim.run(scenario.parse(run0.toml))
    assert good[0]["out.trigger_time_s"] == direct["trigger_time_s"]
    assert good[0]["out.latency_ms.FL"] == direct["latency_ms"]["FL"]
    assert good[0]["out.baseline_collision.occurred"] == direct["baseline_collision"]["occurred"]
    # the CSV beside it: the same rows and columns
    lines = (out / store.CSV).read_text().splitlines()
    assert len(lines) == 5 and lines[0].split(",") == list(rows[0])
    s = json.loads((out / report.SUMMARY).read_text())
    assert s["complete"] and s["rows"] == s["runs"] == 4 and s["workers"] == 2
    assert s["counts"] == {"triggered": 2, "not_triggered": 0, "missed": 0, "false": 0, "failed": 2}
    assert s["rates"]["false"] == {"events": 0, "runs": 2, "rate": 0.0, "upper_95": 1.5}   # 3/N
    assert set(s["plots"]) == {"collision_speed.png", "trigger_vs_window.png", "latency_per_wheel.png"}
    suite = ET.parse(out / report.JUNIT).getroot()
    cases = suite.findall("testcase")
    assert suite.get("tests") == "4" and suite.get("errors") == "2" and len(cases) == 4
    assert sum(c.find("error") is not None for c in cases) == 2
    assert all("ego.speed_kmh=" in c.get("name") for c in cases)


def resume_after_a_run_is_removed(f: Path, out: Path, where: list[str]) -> None:
    """--resume runs only the run whose row was removed, and the failed ones."""
    before = {x["key"]: x for x in table(out)}
    journal = (out / store.JOURNAL).read_text().splitlines()
    lost = next(json.loads(j) for j in journal if json.loads(j)["outcome"] != "failed")
    (out / store.JOURNAL).write_text("".join(j + "\n" for j in journal if json.loads(j)["key"] != lost["key"]))
    # a second sweep into the same folder without --resume loses nothing: refused
    r = sweep_cli(str(f), "--out", str(out))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--resume" in r.stderr, r.stderr
    r = sweep_cli(str(f), *where, "--out", str(out), "--resume")
    assert r.returncode == 1, r.stderr
    again = (out / store.JOURNAL).read_text().splitlines()
    rerun = [json.loads(j) for j in again[len(journal) - 1:]]
    assert sorted(x["run"] for x in rerun) == sorted([lost["run"]] + [x["run"] for x in before.values()
                                                                       if x["outcome"] == "failed"])
    after = {x["key"]: x for x in table(out)}
    assert what(list(after.values())) == what(list(before.values()))
    s = json.loads((out / report.SUMMARY).read_text())
    assert s["complete"] and s["resumed_rows"] == 1


def _scheduler_address(p: Path, procs: list[subprocess.Popen]) -> str:
    """The address in the scheduler's file, once the file is whole: the scheduler
    creates it before it writes it (test-slow once read it empty)."""
    while True:
        try:
            return json.loads(p.read_text())["address"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            pass
        for pr in procs:
            assert pr.poll() is None, f"{pr.args[:2]} ended with {pr.returncode}"
        time.sleep(0.05)


def test_the_same_sweep_through_a_dask_scheduler_and_two_workers(embedded, tmp_path):
    from dask.distributed import Client

    f, out0, _ = embedded
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, DASK_DISTRIBUTED__LOGGING__DISTRIBUTED="error")
    common = dict(cwd=paths.ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sched_file)], **common)]
    try:
        addr = _scheduler_address(sched_file, procs)
        assert addr.startswith("tcp://127.0.0.1:")
        for _ in range(2):
            procs.append(subprocess.Popen([str(DASK), "worker", addr, "--nthreads", "1", "--host", "127.0.0.1",
                                           "--no-dashboard"], **common))
        out = tmp_path / "out"
        good = {r.key for r in spec.load(f).runs if not r.images}
        with Client(addr) as c:
            c.wait_for_workers(2)
            sweep = subprocess.Popen([sys.executable, "-m", "harness", "sweep", str(f), "--scheduler", addr,
                                      "--out", str(out)], cwd=paths.ROOT, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
            # a worker is lost in the middle of a run: kill the process running one
            busy = None
            while busy is None:
                assert sweep.poll() is None, "the sweep ended before a run was seen in progress"
                busy = next(((w, k) for w, ks in c.processing().items() for k in ks
                             if str(k).startswith("run-") and str(k)[4:] in good), None)
                time.sleep(0.01)
            worker, key = busy
            pid = c.run(os.getpid, workers=[worker])[worker]
            os.kill(pid, signal.SIGKILL)
            stdout, stderr = sweep.communicate()
        assert sweep.returncode == 1, stderr
        rows = table(out)
        # Dask ran the lost run again on a worker that was alive: the same rows
        assert what(rows) == what(table(out0))
        rerun = next(x for x in rows if x["key"] == key[4:])
        assert rerun["outcome"] == "triggered" and not rerun["worker"].endswith(f":{pid}")
        s = json.loads((out / report.SUMMARY).read_text())
        assert s["workers"] == 2 and s["scheduler"] == addr and s["complete"]
        resume_after_a_run_is_removed(f, out, ["--scheduler", addr])
    finally:
        # the workers first: a worker whose scheduler is gone waits to reconnect
        for p in procs[1:]:
            p.terminate()
        for p in procs[1:]:
            p.wait()
        procs[0].terminate()
        procs[0].wait()


def test_ctrl_c_keeps_every_finished_row_and_marks_the_summary_partial(embedded, tmp_path):
    f, out0, _ = embedded
    out = tmp_path / "out"
    journal = out / store.JOURNAL
    p = subprocess.Popen([sys.executable, "-m", "harness", "sweep", str(f), "--workers", "1", "--out", str(out)],
                         cwd=paths.ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=sigint_as_a_terminal_leaves_it)
    while not (journal.exists() and journal.read_text().endswith("\n")):
        assert p.poll() is None, "the sweep ended before its first row"
        time.sleep(0.02)
    p.send_signal(signal.SIGINT)
    _, stderr = p.communicate()
    assert p.returncode == 130, stderr
    kept, bad = store.read_journal(out)
    assert kept and bad == 0 and f"interrupted: {len(kept)} of 4 rows kept" in stderr
    s = json.loads((out / report.SUMMARY).read_text())
    assert s["partial"] and not s["complete"] and s["rows"] == len(kept) < 4
    assert [x["key"] for x in table(out)] == [x["key"] for x in sorted(kept, key=lambda r: r["run"])]
    # the same values as the whole sweep's rows (a table of fewer rows has fewer columns)
    def given(x: dict) -> dict:
        return {k: v for k, v in x.items() if v is not None}
    same = {x["key"]: given(x) for x in what(table(out0))}
    assert all(same[x["key"]] == given(x) for x in what(table(out)))
