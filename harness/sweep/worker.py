"""One run of a sweep, in a Dask worker process.

A worker is a long-lived single-threaded process: the imports (scipy, cantools,
the DBC), the plant's fitted models and anything else a module caches stay
loaded from one run to the next; each run gets a fresh bench (a new simbench
process is about 4 ms, against seconds for the run: docs/sweeps.md
"Throughput" has the figures). ``run_task`` never raises for a run's own
failure (a chip crash, a plant error, a bad image): the failure is the row's
``error``, and the sweep goes on.
"""
from __future__ import annotations

import contextlib
import json
import os
import resource
import socket
import time
import traceback
from pathlib import Path

from .. import cosim, paths, scenario
from . import judge as judging

ROW_META = ("run", "key", "build_id", "outcome", "passed", "reasons", "error", "wall_s", "cpu_s", "bench_cpu_s",
            "worker")


def flatten(prefix: str, value, out: dict) -> dict:
    """Nested dicts to dotted columns; lists as JSON text (a column is a scalar)."""
    if isinstance(value, dict):
        for k, v in value.items():
            flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, (list, tuple)):
        out[prefix] = json.dumps(list(value))
    else:
        out[prefix] = value
    return out


def inputs(values: dict) -> dict:
    cols = {}
    for section, keys in values.items():
        for k, v in keys.items():
            flatten(f"in.{section + '.' if section else ''}{k}", v, cols)
    return cols


@contextlib.contextmanager
def _images(images: dict):
    """The run's replaced images as the project's defaults, for this run only
    (the worker is single-threaded; harness.bench.Bench reads them at start)."""
    saved = dict(paths.DEFAULT_IMAGES)
    try:
        paths.DEFAULT_IMAGES.update({c: Path(p) for c, p in images.items()})
        yield
    finally:
        paths.DEFAULT_IMAGES.clear()
        paths.DEFAULT_IMAGES.update(saved)


def _where(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return ""
    f = tb[-1]
    return f" (at {Path(f.filename).name}:{f.lineno})"


def _cpu_s() -> tuple[float, float]:
    """This process's CPU seconds and its finished children's (the benches it
    started and closed: a run's bench is closed before its row is made)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, kids.ru_utime + kids.ru_stime


def window_settled(sc, j: dict):
    """The run's stop_bench (harness.cosim.CoSim): the bench may stop once every
    valve has opened (the trigger and its latencies are in the trace) and the
    judging's window is settled: its due frame is on the bus (trigger_window stops
    at that frame, so later frames cannot change open, close or due), or the
    judging has no window. The verdict is then the full run's; the row's bus and
    radio counts and ``window_frames`` are up to ``out.bench_stopped_s``."""
    def stop(sim) -> bool:
        if not j["window"]:
            return True
        stop.window = judging.decision_window(sim, sc, j["band_m"], stop.frames)
        return stop.window.due_s is not None
    stop.window = None      # the last one asked: where the bench stopped, the run's window
    stop.frames = judging.BusFrames()
    return stop


def run_task(task: dict) -> dict:
    """Run one sweep run (spec.Run.task) and return its row."""
    t0 = time.perf_counter()
    cpu0 = _cpu_s()
    row: dict = {"run": task["index"], "key": task["key"], "build_id": worker_build_id(),
                 "worker": f"{socket.gethostname()}:{os.getpid()}"}
    row.update({f"axis.{k}": v for k, v in task["point"].items()})
    sc = scenario.parse(task["toml"], f"run {task['index']}")
    row.update(inputs(sc.values))
    row.update({f"in.image.{c}": p for c, p in task["images"].items()})
    try:
        if row["build_id"] != task["build_id"]:
            raise RuntimeError(f"this worker's firmware is build {row['build_id']}, the sweep's "
                               f"{task['build_id']}")
        keep: list = []
        j = task["judge"]
        stop = None if j.get("full_bench") else window_settled(sc, j)
        with _images(task["images"]):
            summary = cosim.run(sc, keep=keep, timeline=False, stop_bench=stop)
        window = None
        if j["window"]:
            stopped = stop is not None and keep[0].bench_stopped_s is not None
            window = stop.window if stopped else judging.decision_window(keep[0], sc, j["band_m"])
        row.update(judging.verdict(summary, sc, window, j))
        if window is not None:
            row["window_frames"] = window.frames
        summary = dict(summary)
        summary.pop("scenario", None)
        summary.pop("wall_time_s", None)
        row.update(flatten("out", summary, {}))
        row["error"] = None
    except Exception as exc:          # the run's failure is its row, never the sweep's end
        msg = str(exc).splitlines()[0] if str(exc) else ""
        row.update(outcome="failed", passed=False, reasons="", error=f"{type(exc).__name__}: {msg}{_where(exc)}")
    row["wall_s"] = round(time.perf_counter() - t0, 4)
    cpu1 = _cpu_s()
    # CPU seconds: the robust cost on a shared machine (the worker process, its
    # other threads included, and the run's simbench)
    row["bench_cpu_s"] = round(cpu1[1] - cpu0[1], 4)
    row["cpu_s"] = round(cpu1[0] - cpu0[0] + row["bench_cpu_s"], 4)
    return row


def worker_build_id() -> str:
    """For the client's check that every worker runs the same firmware."""
    try:
        return paths.build_id()
    except FileNotFoundError:
        return f"none ({paths.FIRMWARE / 'build_id.txt'} is missing)"
