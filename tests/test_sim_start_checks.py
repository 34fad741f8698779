"""`sim start` checks first and replaces after (issue 14, point 6): a bad image or quantum
leaves the running bench alone and says the bench's own reason in one line."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from harness import paths


def cli(env, *args):
    return subprocess.run([sys.executable, "-m", "harness", *args], env=env, cwd=paths.ROOT,
                          capture_output=True, text=True)


@pytest.fixture
def sim_env(tmp_path):
    env = dict(os.environ, TRIGGER_CHAIN_SIM_DIR=str(tmp_path / "sim"))
    yield env, tmp_path / "sim"
    cli(env, "sim", "stop", "--quiet")


BAD = [
    (["--image", "gateway={rim}"], "error: gateway: {rim} is built for atmega128rfa1"),
    (["--quantum-cyc", "-5"], "error: --quantum-cyc -5: the quantum is a positive number of cycles"),
    (["--quantum-cyc", "0"], "error: --quantum-cyc 0: the quantum is a positive number of cycles"),
    (["--quantum-cyc", "2000000"], "error: --quantum-cyc must be 1..1000000 cycles"),
]


def test_a_bad_start_leaves_the_running_bench_alone(sim_env):
    env, state_dir = sim_env
    assert cli(env, "sim", "start", "--no-pty").returncode == 0
    pid = json.loads((state_dir / "bench.json").read_text())["pid"]
    rim = str(paths.FIRMWARE / "rim.elf")
    for args, reason in BAD:
        r = cli(env, "sim", "start", "--no-pty", *[a.format(rim=rim) for a in args])
        assert r.returncode == 2 and "replaced" not in r.stdout, args
        assert r.stderr.startswith(reason.format(rim=rim)) and r.stderr.count("\n") == 1, r.stderr
        assert "simavr" not in r.stderr
        st = cli(env, "sim", "status", "--json")
        assert st.returncode == 0 and json.loads(st.stdout)["pid"] == pid      # still the same bench
