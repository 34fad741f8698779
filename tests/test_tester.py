"""The tester (harness/tester.py, `python -m harness tester`): authenticated commands
on a python-can bus, judged from what the gateway puts on the bus.

Against the simulated bench: a self test answered and decoded; Disarm and Arm
shown by GW_Status; a command with another key and one with a stale freshness
value refused, and told apart by GW_RejectCounters; the FV file kept like a
tester's NVM; the CLI's errors one line each."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import can
import pytest

from harness import paths, tester
from harness.bench import Bench, BenchError
from test_gateway_selftest import RELAYED_S, rims_at



@pytest.fixture
def bench_bus():
    with Bench() as b:
        rims_at(b)                                      # the seed's rim: 2.2 bar tyre, 0.6 bar chamber
        b.run(RELAYED_S)
        with can.Bus(interface="simbench", bench=b, receive_own_messages=True, node="tester") as bus:
            yield b, bus


def test_self_test_disarm_arm(bench_bus, tmp_path):
    _, bus = bench_bus
    t = tester.Tester(bus, tmp_path / "fv.json")
    a = t.command("SelfTest")
    assert a.ok and a.accepted and a.fv == 1
    assert str(a.self_test["STR_Result"]) == "Pass" and 0 < a.self_test_ms <= 50   # ISO 14229-2 P2server_max
    assert any(line.startswith("GW_SelfTest after ") for line in a.lines())
    d = t.command("Disarm")
    assert d.ok and str(d.status["GW_Armed"]) == "Disarmed" and d.fv == 2
    r = t.command("Arm")
    assert r.ok and str(r.status["GW_Armed"]) == "Armed"
    assert json.loads((tmp_path / "fv.json").read_text()) == {"fv": 3}


def test_wrong_key_freshness_and_counter_refusals_are_told_apart(bench_bus, tmp_path):
    """docs/can_database.md: a wrong MAC counts as GWC_BadCrc, a freshness value
    outside the window (FV - L > 128, or not after L) as GWC_OutOfRange; a command
    whose E2E counter is out of sequence never reaches either (GWC_BadCounter)."""
    _, bus = bench_bus
    fv = tmp_path / "fv.json"
    t = tester.Tester(bus, fv)
    assert t.command("Disarm").ok                                   # FV 1 (counter 1) accepted: L = 1
    a = tester.Tester(bus, fv, key=b"not-the-key-0001").command("Arm")
    assert not a.ok and "wrong MAC" in a.refusal                    # FV 2, counter 2
    fv.write_text(json.dumps({"fv": 129}) + "\n")                   # the next FV is 130
    b = t.command("Arm")                                            # its counter, 130 % 16 = 2, repeats FV 2's
    assert not b.ok and "out of sequence" in b.refusal
    c = t.command("Arm")                                            # FV 131, counter 3: E2E passes, 131 - 1 > 128
    assert not c.ok and "outside the gateway's window" in c.refusal
    assert str(c.status["GW_Armed"]) == "Disarmed"                  # none acted
    fv.write_text(json.dumps({"fv": 3}) + "\n")                     # FV 4, counter 4: in sequence, in the window
    assert t.command("Arm").ok


def test_a_rim_not_ready_is_told_with_the_gateways_reason(tmp_path):
    """No pressures set: the gateway's console says FL=sensor ...; the tester tells the
    same from GW_RimStatus (both pressures NotAvailable), and one rim whose chamber is
    as full as its tyre as 'drop' (seed Eq. 4.4: nothing to gain)."""
    with Bench() as b:
        b.set_adc("rim_rr", 0, 1100)
        b.set_adc("rim_rr", 1, 1100)                    # tyre = chamber: no drop
        b.run(RELAYED_S)
        with can.Bus(interface="simbench", bench=b, receive_own_messages=True, node="tester") as bus:
            a = tester.Tester(bus, tmp_path / "fv.json").command("SelfTest")
        console = b.uart_lines("gateway")[-1][1]
    assert not a.ok and str(a.self_test["STR_Result"]) == "Fail"
    assert console.endswith("FL=sensor FR=sensor RL=sensor RR=drop"), console
    assert {w: r.split(":")[0] for w, r in a.rim_reasons.items()} == \
        {"FL": "sensor", "FR": "sensor", "RL": "sensor", "RR": "drop"}
    assert "tyre and chamber pressure not measured" in a.rim_reasons["FL"]
    assert "rim FL not ready: sensor: " in "\n".join(a.lines())


def test_fv_file_and_key_errors_are_clear(tmp_path):
    bad = tmp_path / "fv.json"
    bad.write_text("{not json")
    with pytest.raises(BenchError, match="not a freshness-value file"):
        tester.next_fv(bad)
    assert tester.next_fv(tmp_path / "new" / "fv.json") == 1
    assert tester.parse_key("bench-gateway-01") == b"bench-gateway-01"
    assert tester.parse_key("00" * 16) == bytes(16)
    with pytest.raises(BenchError, match="32 hex digits or 16 ASCII"):
        tester.parse_key("short")


def cli(env, *args):
    return subprocess.run([sys.executable, "-m", "harness", *args], env=env, cwd=paths.ROOT,
                          capture_output=True, text=True)


def test_cli_against_the_flash_sim_bench(tmp_path):
    env = dict(os.environ, TRIGGER_CHAIN_SIM_DIR=str(tmp_path / "sim"))
    r = cli(env, "tester", "selftest")
    assert r.returncode == 2 and r.stderr.strip() == "error: no bench is running: start one with `make flash-sim`"
    assert cli(env, "sim", "start", "--no-pty").returncode == 0
    try:
        r = cli(env, "tester", "selftest")             # at once: the rims have not reported yet
        assert r.returncode == 1 and "rim FL not ready: stale: no status from the rim" in r.stdout
        subprocess.run([sys.executable, "-c", "from harness.bench import Bench\n"
                        f"with Bench.attach() as b: b.run({RELAYED_S})"], env=env, cwd=paths.ROOT, check=True)
        r = cli(env, "tester", "selftest", "--json")
        # the idle bench's rims read the seed's pressures (harness/sim.py idle_rims): a ready vehicle
        out = json.loads(r.stdout)
        assert r.returncode == 0 and out["accepted"] is True and out["fv"] == 2, out
        assert out["self_test"]["STR_Result"] == "Pass" and out["rim_reasons"] == {}
        r = cli(env, "tester", "disarm")
        assert r.returncode == 0 and "GW_Status: " in r.stdout and "Disarmed" in r.stdout
        r = cli(env, "tester", "set-calibration")
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "needs --param" in r.stderr
        r = cli(env, "tester", "arm", "--key", "xyz")
        assert r.returncode == 2 and "32 hex digits" in r.stderr and "Traceback" not in r.stderr
    finally:
        cli(env, "sim", "stop", "--quiet")


def test_reset_counters_accepted_is_not_read_as_a_refusal(bench_bus, tmp_path):
    """GW_RejectCounters saturate and ResetCounters sets them to 0: a fall from 1 to 0
    is the reset taking effect, not 255 rejections (the tester read the deltas
    modulo 256 and printed a literal '+1'). A reset with another key is refused."""
    _, bus = bench_bus
    fv = tmp_path / "fv.json"
    t = tester.Tester(bus, fv)
    for _ in range(2):
        a = tester.Tester(bus, fv, key=b"not-the-key-0001").command("Arm")
        assert not a.ok and a.refusal.endswith("(GWC_BadCrc +1)")
    wrong = tester.Tester(bus, fv, key=b"not-the-key-0001").command("ResetCounters")
    assert not wrong.ok and "wrong MAC" in wrong.refusal
    r = t.command("ResetCounters")
    assert r.ok and r.accepted and r.refusal is None, r.lines()
    assert r.counters_after == {"GWC_BadCounter": 0, "GWC_BadCrc": 0, "GWC_OutOfRange": 0}
    assert t.command("Arm").ok                      # and the next command is judged from 0
