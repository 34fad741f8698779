"""Sweeps over the operating space (docs/sweeps.md).

A sweep file (TOML) names a base scenario, axes over its keys, repetitions and
what each run is judged on; ``python -m harness sweep`` expands it into runs,
runs them on Dask (an embedded ``LocalCluster`` or an existing scheduler),
keeps one row per run as it completes, and reports counts, bounds and plots.

    spec     the sweep file: parsing, validation, the runs and their keys
    worker   one run in a Dask worker process (what it reuses between runs)
    judge    the verdict of a run: [expect], the oracle's window, the latency
    store    rows as they complete: a journal, Parquet and CSV, resume
    engine   the Dask side: cluster, submission, retries, progress
    report   summary.json, the 95 % bounds, the plots, JUnit XML
    cli      ``python -m harness sweep`` (harness/__main__.py adds it)
"""
from .spec import SweepError, load, parse  # noqa: F401
