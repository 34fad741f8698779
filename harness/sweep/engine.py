"""The Dask side of a sweep: the cluster, the runs as futures, rows as they come.

By default an embedded ``LocalCluster``: one single-threaded worker process per
core (a run is a Python process talking to a simbench process: one run per
core keeps both busy without oversubscribing). With a scheduler address the
same runs go to an existing cluster (``dask scheduler`` / ``dask worker
--nthreads 1`` on the machines, docs/sweeps.md). Dask reschedules the runs of a
worker that is lost (up to its ``distributed.scheduler.allowed-failures``); a
run that still cannot finish is a failed row naming why. No scheduler, pool or
queue of our own.
"""
from __future__ import annotations

import logging
import math
import os
import sys
import time
from pathlib import Path

from . import report, store
from .spec import Sweep, SweepError
from .worker import run_task, worker_build_id

CONNECT_TIMEOUT_S = 10.0      # wall clock: how long to try to reach a scheduler
PLAIN_EVERY_S = 10.0          # a plain progress line at least this often (not a terminal)


def open_client(workers: int | None, scheduler: str | None, connect_timeout_s: float = CONNECT_TIMEOUT_S):
    """A dask.distributed Client, and the number of workers it has."""
    logging.getLogger("distributed").setLevel(logging.ERROR)
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=f"{connect_timeout_s}s")
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: "
                             f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
        except ValueError as exc:
            raise SweepError(f"--scheduler {scheduler}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=connect_timeout_s)
        except TimeoutError:
            client.close()
            raise SweepError(f"the Dask scheduler at {scheduler} has no workers (start some: "
                             f"dask worker {scheduler} --nthreads 1)") from None
        return client, len(client.scheduler_info()["workers"])
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR)
    return Client(cluster), n


def check_builds(client, build_id: str) -> None:
    """Every worker must run the firmware the run keys name."""
    ids = client.run(worker_build_id)
    wrong = {addr: b for addr, b in ids.items() if b != build_id}
    if wrong:
        addr, b = next(iter(wrong.items()))
        raise SweepError(f"worker {addr} has firmware build {b}, this sweep {build_id} (build the same "
                         f"commit on every machine: make firmware simbench)")


class Progress:
    """A rich progress bar on a terminal; plain lines otherwise."""

    def __init__(self, total: int, done: int, tty: bool | None = None, stream=None):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.total, self.done, self.failed = total, done, 0
        self.t0 = time.monotonic()
        self.new = 0
        self._last_line = -math.inf
        self._every = max(1, (total - done) // 20)
        if self.tty:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress as Bar, TextColumn, \
                TimeRemainingColumn
            self.bar = Bar(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(),
                           TextColumn("{task.fields[rate]} runs/min"), TextColumn("ETA"), TimeRemainingColumn(),
                           TextColumn("[red]{task.fields[failed]} failed"), console=Console(file=self.stream))
            self.task = self.bar.add_task("sweep", total=total, completed=done, rate="-", failed=0)
            self.bar.start()

    def rate(self) -> float | None:
        dt = time.monotonic() - self.t0
        return self.new / dt * 60 if self.new and dt > 0 else None

    def update(self, row: dict) -> None:
        self.done += 1
        self.new += 1
        self.failed += row.get("outcome") == "failed"
        rate = self.rate()
        if self.tty:
            self.bar.update(self.task, completed=self.done, rate=f"{rate:.1f}" if rate else "-", failed=self.failed)
            return
        now = time.monotonic()
        if self.done == self.total or self.new % self._every == 0 or now - self._last_line >= PLAIN_EVERY_S:
            self._last_line = now
            left = self.total - self.done
            eta = f"{left / rate:.1f} min" if rate else "-"
            print(f"sweep: {self.done}/{self.total} runs, {rate or 0:.1f} runs/min, ETA {eta}, "
                  f"{self.failed} failed", file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty:
            self.bar.stop()


def _close(client) -> None:
    cluster = client.cluster            # the embedded LocalCluster; None for --scheduler
    client.close()
    if cluster is not None:
        cluster.close()


def _lost_row(task: dict, exc: BaseException) -> dict:
    """A run that Dask could not finish (its workers kept dying): a failed row."""
    msg = str(exc).splitlines()[0] if str(exc) else ""
    return {"run": task["index"], "key": task["key"], "build_id": task["build_id"], "worker": None,
            **{f"axis.{k}": v for k, v in task["point"].items()},
            "outcome": "failed", "passed": False, "reasons": "", "wall_s": None,
            "error": f"{type(exc).__name__}: {msg}"}


#: runs submitted ahead per worker (and at least IN_FLIGHT_MIN): enough that no
#: worker waits for its next run between two results
IN_FLIGHT_PER_WORKER = 4
IN_FLIGHT_MIN = 8


def run(sweep: Sweep, out: Path, *, workers: int | None = None, scheduler: str | None = None,
        resume: bool = False, tty: bool | None = None, connect_timeout_s: float = CONNECT_TIMEOUT_S,
        checkpoint_s: float = store.CHECKPOINT_S, stream=None) -> dict:
    """Run the sweep into ``out``; its summary (also ``out/summary.json``)."""
    stream = stream or sys.stderr
    out = Path(out)
    wanted = {r.key for r in sweep.runs}
    old, bad_lines = store.read_journal(out)
    if old and not resume:
        raise SweepError(f"{out} holds the rows of a sweep already ({len(old)} in {out / store.JOURNAL}): "
                         f"--resume to run the missing ones, or another --out")
    kept = [r for r in old if r["key"] in wanted and r.get("outcome") != "failed"]
    ignored = sum(1 for r in old if r["key"] not in wanted)
    done = {r["key"] for r in kept}
    todo = [r for r in sweep.runs if r.key not in done]

    t0 = time.monotonic()
    n_workers = 0
    client = None
    if todo:        # a cluster that cannot be had is an error before anything is written
        client, n_workers = open_client(workers, scheduler, connect_timeout_s)
        try:
            check_builds(client, sweep.build_id)
        except SweepError:
            _close(client)
            raise
    rows = store.RowStore(out, kept, checkpoint_s=checkpoint_s, wanted=wanted)
    complete = False
    progress = None
    try:
        if todo:
            from dask.distributed import as_completed
            progress = Progress(len(sweep.runs), len(kept), tty=tty, stream=stream)
            # A window of runs in flight, topped up as they finish: the scheduler
            # holds a few per worker instead of the whole sweep (10 176 resolved
            # scenarios were a 16.6 MiB graph, and Dask warned of it on the terminal).
            pending = iter(todo)
            owner: dict = {}

            def submit_next():
                r = next(pending, None)
                if r is None:
                    return None
                task = r.task(sweep.judge, sweep.build_id)
                fut = client.submit(run_task, task, key=f"run-{r.key}", pure=False)
                owner[fut.key] = task
                return fut

            in_flight = as_completed()
            for _ in range(max(IN_FLIGHT_PER_WORKER * n_workers, IN_FLIGHT_MIN)):
                fut = submit_next()
                if fut is None:
                    break
                in_flight.add(fut)
            for fut in in_flight:
                try:
                    row = fut.result()
                except Exception as exc:      # KilledWorker and the like: not the run's own failure
                    row = _lost_row(owner[fut.key], exc)
                owner.pop(fut.key, None)
                fut.release()
                rows.add(row)
                progress.update(row)
                nxt = submit_next()
                if nxt is not None:
                    in_flight.add(nxt)
        complete = True
    except KeyboardInterrupt:
        pass
    finally:
        if progress is not None:
            progress.close()
        rate = progress.rate() if progress is not None else None
        rows.close()
        if client is not None:
            _close(client)
        wall = time.monotonic() - t0
        final = list(rows.rows.values())           # the journal's rows of this sweep
        extra = {"runs_per_wall_min": round(rate, 2) if rate else None, "resumed_rows": len(kept),
                 "rows_of_other_sweeps_ignored": ignored, "journal_lines_unreadable": bad_lines,
                 "scheduler": scheduler or "embedded LocalCluster"}
        summary = report.summarise(sweep, final, complete=complete and len(final) == len(sweep.runs),
                                   wall_s=wall, workers=n_workers, extra=extra)
        summary["plots"] = report.write_plots(out, sweep, final)
        report.write_junit(out, sweep, final)
        report.write_summary(out, summary)
    if not complete:
        print(f"\ninterrupted: {len(final)} of {len(sweep.runs)} rows kept in {out / store.JOURNAL}; "
              f"--resume runs the rest", file=stream)
        raise KeyboardInterrupt
    return summary
