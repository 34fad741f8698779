"""Rows as they complete: nothing a finished run produced is lost.

Every row is appended to ``DIR/runs.jsonl`` (one JSON object a line, flushed
and synced) the moment its run completes: that journal is what a killed sweep
leaves behind and what ``--resume`` reads. ``DIR/runs.parquet`` (pyarrow) and
``DIR/runs.csv`` are rewritten from it, each atomically (a temporary file
renamed over the old one), at most every ``checkpoint_s`` while the sweep runs
and once at its end; ``summary.json`` says whether the sweep was complete.
A rewrite costs in proportion to the rows (1.2 s at 4900 rows of 135 columns):
the next one waits at least CHECKPOINT_COST_RATIO times the last one's time, so
the tables never take more than 1/CHECKPOINT_COST_RATIO of the client, which
runs the embedded cluster's scheduler too (every 5 s at 4400 rows they had cut
decision_space from 192 to 57 runs a minute: the scheduler waited on them).
A journal line cut short by a power cut is skipped on reading, and counted.
"""
from __future__ import annotations

import csv
import json
import math
import os
import time
from pathlib import Path

JOURNAL, PARQUET, CSV = "runs.jsonl", "runs.parquet", "runs.csv"
CHECKPOINT_S = 5.0
CHECKPOINT_COST_RATIO = 50.0    # wall time between table rewrites >= 50 x the last one's
#: column order: who, what was varied, the inputs, the verdict, the outputs
_ORDER = ("run", "key", "outcome", "passed", "reasons", "error", "wall_s", "cpu_s", "bench_cpu_s", "worker", "build_id")


def read_journal(out: Path) -> tuple[list[dict], int]:
    """The rows of DIR's journal (the last row of a key wins) and the number of
    lines that were not whole rows (a cut-off write)."""
    path = Path(out) / JOURNAL
    rows: dict[str, dict] = {}
    bad = 0
    if not path.exists():
        return [], 0
    with open(path) as f:
        for line in f:
            try:
                row = json.loads(line)
                rows[row["key"]] = row
            except (json.JSONDecodeError, KeyError, TypeError):
                bad += 1
    return list(rows.values()), bad


def _column_order(cols: set[str]) -> list[str]:
    def rank(c: str):
        if c in _ORDER:
            return (0, _ORDER.index(c), c)
        for i, p in enumerate(("axis.", "in.", "window_", "trigger_limit", "latency_max", "out.")):
            if c.startswith(p):
                return (1 + i, 0, c)
        return (9, 0, c)
    return sorted(cols, key=rank)


def _normalise(rows: list[dict], cols: list[str]) -> dict[str, list]:
    """One type per column: ints among floats become floats, anything mixed with
    text becomes text (Parquet columns are typed)."""
    table = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        present = [v for v in vals if v is not None]
        kinds = {("bool" if isinstance(v, bool) else "num" if isinstance(v, (int, float)) else "str")
                 for v in present}
        if kinds == {"num"} and any(isinstance(v, float) for v in present):
            vals = [None if v is None else float(v) for v in vals]
        elif len(kinds) > 1:
            vals = [None if v is None else (v if isinstance(v, str) else json.dumps(v)) for v in vals]
        table[c] = vals
    return table


def write_tables(out: Path, rows: list[dict]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    rows = sorted(rows, key=lambda r: r.get("run", math.inf))
    cols = _column_order({c for r in rows for c in r})
    table = _normalise(rows, cols)
    tmp = out / f".{PARQUET}.tmp"
    pq.write_table(pa.table(table) if rows else pa.table({c: [] for c in cols}), tmp)
    os.replace(tmp, out / PARQUET)
    tmp = out / f".{CSV}.tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for i in range(len(rows)):
            w.writerow(["" if table[c][i] is None else table[c][i] for c in cols])
    os.replace(tmp, out / CSV)


class RowStore:
    """The journal and the tables of one sweep's output folder."""

    def __init__(self, out: Path, rows: list[dict] | None = None, checkpoint_s: float = CHECKPOINT_S,
                 wanted: set[str] | None = None):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.rows: dict[str, dict] = {r["key"]: r for r in rows or []}
        self.wanted = wanted          # the keys of this sweep (None: every key of the journal)
        self.checkpoint_s = checkpoint_s
        self._journal = open(self.out / JOURNAL, "a")
        self._last = -math.inf
        self._cost = 0.0              # wall s of the last table rewrite
        self._dirty = True

    def add(self, row: dict) -> None:
        self._journal.write(json.dumps(row, separators=(",", ":"), allow_nan=True) + "\n")
        self._journal.flush()
        os.fsync(self._journal.fileno())
        self.rows[row["key"]] = row
        self._dirty = True
        if time.monotonic() - self._last >= max(self.checkpoint_s, CHECKPOINT_COST_RATIO * self._cost):
            self.flush()

    def flush(self) -> None:
        if self._dirty:
            t0 = time.monotonic()
            write_tables(self.out, list(self.rows.values()))
            self._cost = time.monotonic() - t0
            self._dirty = False
        self._last = time.monotonic()

    def close(self) -> None:
        """The tables from the journal as it is on disk: a row written there just
        before an interrupt (Ctrl-C between the journal and memory) is in them too."""
        self._journal.close()
        rows, _ = read_journal(self.out)
        self.rows = {r["key"]: r for r in rows if self.wanted is None or r["key"] in self.wanted}
        self._dirty = True
        self.flush()
