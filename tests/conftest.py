"""Shared fixtures: every test gets a fresh bench of its own.

`make test` runs the suite on every core (pytest-xdist, ``-n auto``): each
worker process runs the session fixtures once, so anything they build in
build/ is made under one lock (``run_make``); every bench has its own
socketpair, and a test that needs a file or a state folder takes it from
``tmp_path`` (or names it after its xdist worker).
"""
from __future__ import annotations

import contextlib
import fcntl
import subprocess

import pytest

from harness import paths
from harness.bench import Bench


def _built() -> bool:
    needed = [paths.BENCH_BINARY, *paths.DEFAULT_IMAGES.values()]
    return all(p.exists() for p in needed)


@contextlib.contextmanager
def _make_lock():
    """One make at a time in this build tree: the xdist workers (and a second
    pytest) would otherwise write the same objects at once, or rewrite a shared
    object that another worker has loaded."""
    paths.BUILD.mkdir(parents=True, exist_ok=True)
    with open(paths.BUILD / ".make.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)          # released when the file closes
        yield


def run_make(*args: str, **kw) -> subprocess.CompletedProcess:
    """``make ARGS`` under the build tree's lock (make is incremental: the
    first worker builds, the others find it up to date)."""
    with _make_lock():
        return subprocess.run(["make", "--no-print-directory", *args], check=True, **kw)


@pytest.fixture(scope="session", name="run_make")
def run_make_fixture():
    """``run_make`` for a test module's own build step."""
    return run_make


@pytest.fixture(scope="session", autouse=True)
def built_images():
    """Build the firmware and the bench if a user runs pytest before make."""
    with _make_lock():
        if not _built():
            subprocess.run(["make", "-C", str(paths.ROOT), "--no-print-directory", "firmware", "simbench"],
                           check=True)
    return paths.FIRMWARE


@pytest.fixture(scope="session")
def gateway_host_lib(built_images):
    """firmware/Makefile's gateway-host target: the gateway's pure logic (E2E,
    acceptance checks) as a host shared object; its path."""
    run_make("-C", str(paths.ROOT / "firmware"), "gateway-host", f"BUILD={paths.FIRMWARE}",
             f"BUILD_ID={paths.build_id()}", capture_output=True)
    return paths.FIRMWARE / "host" / "libgateway_logic.so"


@pytest.fixture
def bench():
    with Bench() as b:
        yield b


def make_bench(**kw) -> Bench:
    return Bench(**kw)


# -- which bench: --bench sim (virtual time), live (the live bench over SocketCAN), hil --

BENCHES = ("sim", "live", "hil")


def pytest_addoption(parser):
    g = parser.getgroup("bench", "which bench the black-box tests (tests/test_blackbox.py) run on")
    g.addoption("--bench", choices=BENCHES, default="sim",
                help="sim: a fresh simulated bench per test, virtual time (default); live: the live bench "
                     "of `make flash-sim` over SocketCAN; hil: real boards on a CAN adapter and serial ports")
    g.addoption("--can-interface", default=None, help="python-can interface for live/hil (default socketcan)")
    g.addoption("--can-channel", default=None, help="python-can channel for live/hil (default vcan0)")
    g.addoption("--can-bitrate", type=int, default=None, help="bit rate for interfaces that set one")
    g.addoption("--can-context", default=None, help="a python-can config context (~/.canrc) instead")
    g.addoption("--uart", action="append", default=[], metavar="CHIP=PORT",
                help="a board's USART0 for hil (repeat: --uart gateway=/dev/ttyUSB0 --uart rim_fl=...); "
                     "live: the live bench's ptys by default")
    g.addoption("--tester-fv-file", default=None, metavar="FILE",
                help="live/hil: where the tester keeps the freshness value of its authenticated commands "
                     "(re-arming); default: one per live bench in build/sim, build/hil/tester_fv.json for hil")
    g.addoption("--time-scale", type=float, default=None,
                help="virtual seconds per wall second of the bench under test (live: the running live "
                     "bench's; hil: 1.0, less only for a dry run against a slowed simulator)")


def pytest_configure(config):
    config.addinivalue_line("markers", "blackbox: observes only the CAN bus and the UARTs; runs on every "
                                       "--bench (sim, live, hil)")


def pytest_collection_modifyitems(config, items):
    kind = config.getoption("--bench")
    if kind == "sim":
        return
    skip = pytest.mark.skip(reason=f"--bench {kind}: only the black-box tests (-m blackbox) run on the "
                                   f"{kind} bench; this one looks inside the simulator")
    for item in items:
        if item.get_closest_marker("blackbox") is None:
            item.add_marker(skip)


def _uart_options(values: list[str]) -> dict[str, str]:
    out = {}
    for v in values:
        chip, sep, port = v.partition("=")
        if not sep or not port:
            pytest.exit(f"--uart expects CHIP=PORT, got {v!r}", returncode=4)
        out[chip] = port
    return out


@pytest.fixture(scope="session")
def bench_kind(request) -> str:
    return request.config.getoption("--bench")


@pytest.fixture
def rig(request, bench_kind):
    """The system under test as the black-box tests see it (harness/rig.py)."""
    from harness import rig as rigs
    from harness.bench import BenchError
    from harness.live import check_time_scale

    opt = request.config.getoption
    if bench_kind == "sim":
        with rigs.SimRig() as r:
            yield r
        return
    uarts = _uart_options(opt("--uart"))
    scale = opt("--time-scale")
    try:
        if scale is not None:
            scale = check_time_scale(scale)
        info = rigs.live_bench_info() if bench_kind == "live" else rigs.LiveBenchInfo()
        if bench_kind == "live":
            if info.time_scale is not None and scale is not None and abs(scale - info.time_scale) > 1e-9:
                pytest.exit(f"--bench live: --time-scale {scale:g}, but the live bench runs at "
                            f"{info.time_scale:g}", returncode=4)
            scale = scale if scale is not None else (info.time_scale or 1.0)
            uarts = uarts or info.ptys
        bus = rigs.open_bus(opt("--can-interface"), opt("--can-channel") or info.channel,
                            opt("--can-bitrate"), opt("--can-context"))
        fv_file = opt("--tester-fv-file") or info.fv_file or (paths.BUILD / "hil" / "tester_fv.json")
        r = rigs.LiveRig(bench_kind, bus, uarts, time_scale=scale or 1.0,
                         bitrate=opt("--can-bitrate") or rigs.DEFAULT_BITRATE, fv_file=fv_file,
                         pacer_stats=info.stats)
    except BenchError as exc:
        pytest.exit(f"--bench {bench_kind}: {exc}", returncode=4)
    with r:
        yield r
