"""The fuzz targets (fuzz/, docs/fuzzing.md) built with clang's libFuzzer,
ASan and UBSan, each run a bounded number of executions (-runs, not a wall
clock) from its corpus in the repository; every target asserts its safety
invariants and aborts on a violation, so a pass means none broke.

Two checks that the targets can fail: the gateway's seed approach reaches
the trigger (the trigger invariants are evaluated, not skipped), and the same
target on a build that acts on unauthenticated commands
(GW_ACCEPT_UNAUTHENTICATED_COMMANDS=1) aborts on an input where an
unauthenticated Arm re-arms a latched trigger.
"""
from __future__ import annotations

import os
import re
import shutil
import struct
import subprocess

import pytest

from harness import paths

FUZZ = paths.ROOT / "fuzz"
BUILD = paths.BUILD / "fuzz"
RUNS = 3000                     # executions per target in the suite (make fuzz runs longer)

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(shutil.which("clang") is None,
                                 reason="clang is not installed (make deps installs clang and libclang-rt-14-dev)")]


def targets() -> list[str]:
    out = subprocess.run(["make", "-s", "-C", str(FUZZ), "list"], capture_output=True, text=True, check=True)
    return out.stdout.split()


@pytest.fixture(scope="module")
def built(run_make, built_images):
    run_make("-C", str(paths.ROOT / "firmware"), "gen", f"BUILD={paths.FIRMWARE}",
             f"BUILD_ID={paths.build_id()}", capture_output=True)
    run_make("-C", str(FUZZ), f"BUILD={BUILD}", f"GEN={paths.FIRMWARE / 'gen'}", "all",
             str(BUILD / "fuzz_gateway_rx_unauth"), capture_output=True)
    return BUILD


@pytest.mark.parametrize("target", targets())
def test_target_holds_its_invariants_on_its_corpus(built, target, tmp_path):
    corpus = FUZZ / "corpus" / target
    assert any(corpus.iterdir()), f"{corpus}: no seeds"
    work = tmp_path / "corpus"
    shutil.copytree(corpus, work)           # new inputs go here, not into the repository
    r = subprocess.run([str(built / f"fuzz_{target}"), f"-runs={RUNS}", "-seed=1",
                        f"-artifact_prefix={tmp_path}/", str(work)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    done = re.search(r"Done (\d+) runs", r.stderr)
    assert done and int(done.group(1)) >= RUNS, r.stderr[-2000:]


def run_input(binary, data: bytes, tmp_path, name="input") -> subprocess.CompletedProcess:
    f = tmp_path / name
    f.write_bytes(data)
    return subprocess.run([str(binary), str(f)], capture_output=True, text=True,
                          env={**os.environ, "FUZZ_VERBOSE": "1"})


def test_the_gateway_seed_reaches_the_trigger_and_standstill_does_not(built, tmp_path):
    corpus = FUZZ / "corpus" / "gateway_rx"
    r = run_input(built / "fuzz_gateway_rx", (corpus / "approach_20mps").read_bytes(), tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    # 20 m/s towards a standing object, default calibration (t_d 50 ms, t_r 200 ms,
    # D_max 9 m/s^2): stopping needs v (t_d + t_r / 2) + v^2 / (2 D_max) = 25.2 m,
    # so the second frame inside that (the confirmation) triggers, at 25.00 m.
    assert re.findall(r"trigger at t=\d+ ticks, gap (\d+) cm", r.stderr) == ["2500"]
    r = run_input(built / "fuzz_gateway_rx", (corpus / "standstill").read_bytes(), tmp_path)
    assert r.returncode == 0 and "trigger at" not in r.stderr


def test_an_unauthenticated_arm_on_the_unsafe_build_breaks_the_invariant(built, tmp_path):
    seed = (FUZZ / "corpus" / "gateway_rx" / "approach_20mps").read_bytes()
    # then a TST_Command Arm (code 1) whose MAC the tester got wrong (last byte 0),
    # then the approach's last frames again: the unsafe build re-arms
    arm = bytes([2]) + struct.pack("<H", 100) + bytes([0x03, 0, 0, 1, 0, 7, 0, 0, 0]) + b"\x00"
    tail = seed[1 + 24 * 27:]               # the last three cycles of 24 bytes each
    r = run_input(built / "fuzz_gateway_rx", seed + arm + tail, tmp_path, "safe")
    assert r.returncode == 0, r.stderr[-2000:]
    r = run_input(built / "fuzz_gateway_rx_unauth", seed + arm + tail, tmp_path, "unsafe")
    assert r.returncode != 0
    # the unsafe build unlatches on it: GW_State leaves Triggered at the next tick
    # (and the frames after it would fire a second time)
    assert "fuzz invariant broken: GW_State is Triggered exactly while latched" in r.stderr
