"""``python -m harness sweep SWEEP.toml [--workers N] [--scheduler ADDR] [--out DIR] [--resume]``."""
from __future__ import annotations

import sys
from pathlib import Path

from .. import paths


def add_parser(sub) -> None:
    sw = sub.add_parser("sweep", help="run a sweep over the operating space on Dask (docs/sweeps.md)")
    sw.add_argument("sweep", help="a sweep file (TOML, docs/sweeps.md)")
    sw.add_argument("--workers", type=int, default=None,
                    help="worker processes of the embedded cluster (default: one per core)")
    sw.add_argument("--scheduler", default=None, metavar="ADDR",
                    help="an existing Dask scheduler, e.g. tcp://host:8786, instead of the embedded cluster")
    sw.add_argument("--out", default=None, metavar="DIR",
                    help="rows, summary, plots and JUnit here (default build/sweeps/<sweep name>)")
    sw.add_argument("--resume", action="store_true", help="run only the runs DIR has no row for (and the failed)")
    sw.add_argument("--connect-timeout", type=float, default=None, metavar="S",
                    help="seconds to try to reach --scheduler (default 10)")
    sw.add_argument("--list", action="store_true", help="print the runs (key and axis values) and stop")


def main(args) -> int:
    from . import engine, report, spec

    if args.workers is not None and args.workers < 1:
        raise spec.SweepError(f"--workers: must be at least 1, not {args.workers}")
    if args.workers is not None and args.scheduler:
        raise spec.SweepError("--workers is for the embedded cluster; with --scheduler the cluster has its own")
    sweep = spec.load(args.sweep)
    if args.list:
        for r in sweep.runs:
            print(r.key, " ".join(f"{k}={v}" for k, v in r.point.items()))
        print(f"{len(sweep.runs)} runs ({sweep.duplicates} duplicate points skipped)", file=sys.stderr)
        return 0
    out = Path(args.out) if args.out else paths.BUILD / "sweeps" / sweep.name
    kw = {}
    if args.connect_timeout is not None:
        kw["connect_timeout_s"] = args.connect_timeout
    try:
        s = engine.run(sweep, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume, **kw)
    except KeyboardInterrupt:
        return 130
    print("\n".join(report.lines(s)))
    print(f"  rows: {out / 'runs.parquet'}, {out / 'runs.csv'}; summary: {out / report.SUMMARY}; "
          f"JUnit: {out / report.JUNIT}")
    return 0 if s["passed"] == s["rows"] else 1
