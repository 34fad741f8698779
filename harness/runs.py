"""``python -m harness run``: one scenario, several, or a folder of them (the library in
one command), each judged against its ``[expect]`` section, with JUnit XML for CI.

    python -m harness run plant/scenarios/                  # the whole library
    python -m harness run a.toml b.toml --junit junit.xml --report out/

A summary carries its verdict (docs/scenarios.md, "The summary"):

    "verdict": {"expected": {"triggered": false}, "passed": false,
                "reasons": ["triggered at 1.234 s: expected no trigger"]}

``passed`` is None when the scenario expects nothing. A run that contradicts its
expectation makes ``run`` exit 1. On Ctrl-C the run in progress stops: its CAN log
and air capture are closed and renamed ``*.partial.*``, its summary says
``"complete": false`` and how far it got, and the runs not started are listed.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from xml.etree import ElementTree as ET

from . import scenario
from .bench import BenchError

#: the [expect] keys and how a summary answers them
EXPECT_KEYS = tuple(scenario.SCHEMA["expect"])


def verdict(sc: scenario.Scenario, summary: dict) -> dict:
    """The scenario's [expect] against what the run did."""
    expected = {k: v for k, v in sc["expect"].items() if v is not None}
    reasons = []
    if "triggered" in expected:
        want, got = expected["triggered"], bool(summary.get("triggered"))
        if want and not got:
            reasons.append("no trigger: expected one")
        elif got and not want:
            reasons.append(f"triggered at {summary.get('trigger_time_s')} s: expected no trigger")
    return {"expected": expected, "passed": (not reasons) if expected else None, "reasons": reasons}


def scenario_files(args: list[str]) -> list[Path]:
    """Files and folders (a folder: its *.toml, sorted) -> scenario paths, in order."""
    out: list[Path] = []
    for a in args:
        p = Path(a)
        if p.is_dir():
            found = sorted(p.glob("*.toml"))
            if not found:
                raise scenario.ScenarioError(f"{p}: a folder without scenario files (*.toml)")
            out += found
        else:
            out.append(p)
    return out


def check_output_file(path: str, option: str) -> None:
    """A file the run will write: fail now, naming the option, rather than after the run."""
    p = Path(path)
    if p.is_dir():
        raise BenchError(f"{option} {path}: is a folder, give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise BenchError(f"{option} {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise BenchError(f"{option} {path}: not writable")


def check_output_dir(path: str, option: str) -> None:
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise BenchError(f"{option} {path}: is a file, give a folder (it gets summary.json, plots, logs)")
    probe = p
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK):
        raise BenchError(f"{option} {path}: cannot create or write in {probe}")


PARTIAL_OUTPUTS = ("can.log", "air.pcap")


def mark_partial(report_dir: Path) -> list[str]:
    """Rename the outputs written during the run: can.log -> can.partial.log (still a
    candump log), air.pcap -> air.partial.pcap. Returns the new names."""
    out = []
    for name in PARTIAL_OUTPUTS:
        f = report_dir / name
        if f.exists():
            stem, _, ext = name.partition(".")
            new = f.with_name(f"{stem}.partial.{ext}")
            f.replace(new)
            out.append(new.name)
    return out


def run_one(path: Path, report_dir: Path | None, progress=None, gdb: dict | None = None,
            on_bench=None) -> dict:
    """Run one scenario; on KeyboardInterrupt, raise Interrupted carrying the partial summary."""
    from . import cosim

    sc = scenario.load(path)
    reached = [0.0]

    def track(t, end):
        reached[0] = t
        if progress:
            progress(t, end)

    t0 = time.perf_counter()
    try:
        return cosim.run(sc, report_dir=report_dir, progress=track, gdb=gdb, on_bench=on_bench)
    except KeyboardInterrupt:
        summary = {"scenario": sc.name, "complete": False, "virtual_time_s": round(reached[0], 6),
                   "duration_s": sc.duration_s, "wall_time_s": round(time.perf_counter() - t0, 3),
                   "verdict": {"expected": {k: v for k, v in sc["expect"].items() if v is not None},
                               "passed": None, "reasons": ["interrupted (Ctrl-C)"]}}
        if report_dir is not None and report_dir.is_dir():
            summary["partial_outputs"] = mark_partial(report_dir)
            (report_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        raise Interrupted(summary) from None


class Interrupted(Exception):
    def __init__(self, summary: dict):
        super().__init__("interrupted")
        self.summary = summary


def junit_xml(summaries: list[dict], not_run: list[str], wall_s: float) -> bytes:
    """One <testcase> per scenario (classname harness.run): a contradicted expectation is a
    <failure>, an interrupted or unstarted one <skipped>, one without [expect] passes with
    a property saying so."""
    suite = ET.Element("testsuite", name="harness.run", tests=str(len(summaries) + len(not_run)),
                       time=f"{wall_s:.3f}")
    failures = skipped = 0
    for s in summaries:
        case = ET.SubElement(suite, "testcase", classname="harness.run", name=s["scenario"],
                             time=f"{s.get('wall_time_s', 0):.3f}")
        v = s.get("verdict") or {}
        if s.get("complete") is False:
            ET.SubElement(case, "skipped", message=f"interrupted at {s.get('virtual_time_s')} s of virtual time")
            skipped += 1
        elif v.get("passed") is False:
            ET.SubElement(case, "failure", message="; ".join(v["reasons"]), type="expectation")
            failures += 1
        elif v.get("passed") is None:
            props = ET.SubElement(case, "properties")
            ET.SubElement(props, "property", name="expect", value="none")
        out = ET.SubElement(case, "system-out")
        out.text = json.dumps(s, indent=2)
    for name in not_run:
        case = ET.SubElement(suite, "testcase", classname="harness.run", name=name, time="0")
        ET.SubElement(case, "skipped", message="not run (interrupted before)")
        skipped += 1
    suite.set("failures", str(failures))
    suite.set("errors", "0")
    suite.set("skipped", str(skipped))
    return ET.tostring(suite, xml_declaration=True, encoding="utf-8")


def one_line(s: dict) -> str:
    v = s.get("verdict") or {}
    if s.get("complete") is False:
        tag = "INTERRUPTED"
    else:
        tag = {True: "PASS", False: "FAIL", None: "RAN"}[v.get("passed")]
    what = f"triggered at {s['trigger_time_s']} s" if s.get("triggered") else "no trigger"
    if s.get("complete") is False:
        what = f"stopped at {s['virtual_time_s']} of {s['duration_s']} s"
    elif v.get("passed") is False:
        what = "; ".join(v["reasons"])
    return f"{tag:<11} {s['scenario']}: {what}"


def main(args) -> int:
    from .bench import parse_gdb_option
    files = scenario_files(args.scenario)
    gdb = parse_gdb_option(getattr(args, "gdb", None))    # --gdb: each run's chips wait for avr-gdb
    on_bench = getattr(args, "on_bench", None)
    for f in files:                           # every file checked before the first runs
        scenario.load(f)
    if args.json:
        check_output_file(args.json, "--json")
    if args.junit:
        check_output_file(args.junit, "--junit")
    if args.report:
        check_output_dir(args.report, "--report")
    several = len(files) > 1
    names = [scenario.load(f).name for f in files]
    if several and len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise scenario.ScenarioError(f"two scenarios named {', '.join(dup)}: their report folders would clash")
    summaries: list[dict] = []
    interrupted = False
    t_wall = time.perf_counter()
    bar = None
    if sys.stderr.isatty():
        from rich.progress import Progress
        bar = Progress(transient=True)
        bar.start()
    try:
        for f, name in zip(files, names):
            report = None
            if args.report:
                report = Path(args.report) / name if several else Path(args.report)
            progress = None
            if bar is not None:
                task = bar.add_task(name, total=scenario.load(f).duration_s)
                progress = lambda t, end, task=task: bar.update(task, completed=t)  # noqa: E731
            try:
                s = run_one(f, report, progress, gdb=gdb, on_bench=on_bench)
            except Interrupted as exc:
                summaries.append(exc.summary)
                interrupted = True
                break
            finally:
                if bar is not None:
                    bar.remove_task(task)
            summaries.append(s)
            if several:
                print(one_line(s), flush=True)
    finally:
        if bar is not None:
            bar.stop()
    not_run = names[len(summaries):]
    wall = time.perf_counter() - t_wall
    if several:
        result = {"complete": not interrupted, "scenarios": len(files),
                  "passed": sum(1 for s in summaries if (s.get("verdict") or {}).get("passed") is True),
                  "failed": [s["scenario"] for s in summaries if (s.get("verdict") or {}).get("passed") is False],
                  "not_run": not_run, "runs": summaries}
    else:
        result = summaries[0]
    text = json.dumps(result, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    if args.junit:
        Path(args.junit).write_bytes(junit_xml(summaries, not_run, wall))
    if several and args.report:
        (Path(args.report) / "summary.json").write_text(text + "\n")
    if several:
        n_none = sum(1 for s in summaries if (s.get("verdict") or {}).get("passed") is None)
        print(f"{result['passed']} passed, {len(result['failed'])} failed, {n_none} without [expect]"
              + (f", {len(not_run)} not run" if not_run else ""))
    else:
        print(text)
    if interrupted:
        done = len(summaries) - 1
        print(f"interrupted: {done} of {len(files)} scenarios ran to the end; "
              f"{summaries[-1]['scenario']} stopped at {summaries[-1]['virtual_time_s']} s"
              + (", its partial outputs renamed *.partial.*" if args.report else ""), file=sys.stderr)
        return 130
    failed = [s for s in summaries if (s.get("verdict") or {}).get("passed") is False]
    for s in failed:
        print(f"expectation not met: {one_line(s)}", file=sys.stderr)
    return 1 if failed else 0
