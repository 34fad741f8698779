"""Black-box tests: the trigger chain seen only through its CAN bus and its UARTs.

They run unchanged on every bench (tests/conftest.py, harness/rig.py):
``pytest tests/test_blackbox.py`` (a fresh simulated bench per test, virtual time),
``pytest --bench live`` (the live bench of ``make flash-sim`` over SocketCAN) and
``pytest --bench hil`` (real boards). The test is the vehicle: it plays the forward
sensor's ``SNS_Object`` and the ESC's ``ESC_VehicleDynamics`` from the plant of a
library scenario (plant/, open loop: the tyres' venting does not feed back), encoded
from the DBC with cantools and E2E profile 2, and it reads ``GW_Status``,
``GW_TriggerAck``, ``GW_RimStatusXX``, ``GW_RejectCounters``, ``GW_SelfTest`` and what the boards
print.

Acceptance band of a trigger (as tests/test_gateway_decision.py, from the oracle
harness/oracle.py): after the first sensor frame at which the oracle's minimum gap is
at most +0.3 m, and no later than the first at which it is at most -0.3 m plus one
sensor period (the gateway confirms with a second frame) plus 15 ms. The bus shows the
trigger as the first ``GW_Status`` in state Triggered (10 ms cycle), so the upper
bound gains one status period and the frame's time on the wire. Times are the rig's:
virtual in sim, the interface's timestamps times the time scale live and on hardware,
each widened by the rig's stated uncertainty (rig.uncertainty_s()).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from dataclasses import dataclass
from functools import lru_cache

import can
import pytest

from harness import dbc, paths
from harness.paths import ROOT
from harness.rig import frame_time_s

pytestmark = pytest.mark.blackbox

SNS, ESC = dbc.message("SNS_Object"), dbc.message("ESC_VehicleDynamics")
STATUS, ACK, COUNTERS = dbc.message("GW_Status"), dbc.message("GW_TriggerAck"), dbc.message("GW_RejectCounters")
WHEELS = ("FL", "FR", "RL", "RR")
RIM_STATUS = {w: dbc.message(f"GW_RimStatus{w}") for w in WHEELS}
CYCLE_S = SNS.cycle_time / 1000
STATUS_CYCLE_S = STATUS.cycle_time / 1000
RIM_STATUS_CYCLE_S = RIM_STATUS["FL"].cycle_time / 1000
ESC_LEAD_S = 0.0004           # ESC first, the sensor 0.4 ms later: both describe the same instant
BAND_M = 0.3
LATE_S = CYCLE_S + 0.015
LEAD_S = 0.3                  # frames before the band: inputs valid and consistent well before
TAIL_S = 0.6                  # after the window: the acknowledgement and the rims' valve state
ACK_WITHIN_S = 0.3            # the gateway follows a delivery at most that long (test_gateway_decision)
ARM_SETTLE_S = 0.3            # a command acts ~1.5 ms after it (its MAC); room for a paced live bench
COARSE = 5                    # the oracle on every 5th frame first, then on the frames between
ARM, SELF_TEST = 1, 4
SELFTEST = dbc.message("GW_SelfTest")
P2_SERVER_MAX_S = 0.050       # ISO 14229-2: a server answers a request within P2server_max (default 50 ms)
KAT_STATES, KAT_TOL_MM = 7, 5     # docs/can_database.md, GW_SelfTest
BUDGET_US = 0.5 * SNS.cycle_time * 1000
SCENARIOS = ROOT / "plant" / "scenarios"
TRIGGERING = ("ccrs_50", "ccrb_12m_6mps2")
NOT_TRIGGERING = ("nt_ghost_frame", "nt_accelerates_away")


@dataclass
class Cycle:
    t_s: float
    esc: dict
    sns: dict | None          # None: the sensor sent nothing this cycle


# The plant and the oracle in Python cost about a minute per scenario in the QEMU
# guest of `make test-live` (TCG), a second on the host. Their results are kept in
# build/blackbox/, keyed by a hash of every source they depend on: the host's run
# (`--bench sim`) computes them, the guest's runs reuse them.
CACHE_DIR = paths.BUILD / "blackbox"
CACHE_SOURCES = ("harness/cosim.py", "harness/oracle.py", "harness/dbc.py", "harness/scenario.py",
                 "dbc/trigger_chain.dbc", "plant/vehicle.py", "plant/sensor.py", "plant/pneumatics.py",
                 "tests/test_blackbox.py")


def _cache_key(name: str) -> str:
    h = hashlib.sha256()
    for rel in (f"plant/scenarios/{name}.toml", *CACHE_SOURCES):
        h.update(rel.encode() + b"\0" + (ROOT / rel).read_bytes())
    return h.hexdigest()


def _cached(name: str, what: str, compute):
    """compute() once for this scenario and these sources; JSON-able results only."""
    path = CACHE_DIR / f"{name}.json"
    key = _cache_key(name)
    try:
        entry = json.loads(path.read_text())
        if entry.get("key") != key:
            entry = {"key": key}
    except (FileNotFoundError, json.JSONDecodeError):
        entry = {"key": key}
    if what not in entry:
        entry[what] = compute()
        CACHE_DIR.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")     # xdist workers share the cache
        tmp.write_text(json.dumps(entry))
        tmp.replace(path)
    return entry[what]


def _play(name: str) -> list[dict]:
    from harness import cosim, scenario
    sc = scenario.load(SCENARIOS / f"{name}.toml")
    plant = cosim.build_plant(sc, venting=False)
    cycles = []
    for k in range(int(round(sc.duration_s / CYCLE_S))):
        t = k * CYCLE_S
        plant.scene.advance_to(t)
        samples = plant.sensor.poll(t)
        sns = cosim.sensor_signals(samples[-1]) if samples else None
        cycles.append(dataclasses.asdict(Cycle(t, cosim.esc_signals(plant, t), sns)))
    return cycles


@lru_cache(maxsize=None)
def play(name: str):
    """The scenario (its TOML) and its sensor and ESC frames, cycle by cycle (open loop)."""
    from harness import scenario            # light: the plant is imported only to compute
    sc = scenario.load(SCENARIOS / f"{name}.toml")
    return sc, [Cycle(**c) for c in _cached(name, "cycles", lambda: _play(name))]


def oracle_state(sns: dict, esc: dict) -> dict:
    """The decision state from the frames as the bus carries them (quantised by the
    DBC), by the DBC's sign conventions (relative values: object minus ego)."""
    o = SNS.decode(dbc.encode(SNS, 0, **sns), decode_choices=False)
    e = ESC.decode(dbc.encode(ESC, 0, **esc), decode_choices=False)
    v = e["ESC_VehicleSpeed"]
    return dict(v_mps=v, a0_mps2=max(0.0, -e["ESC_LongAccel"]), gap_m=o["SNS_ObjDistance"],
                v_obst_mps=max(0.0, v + o["SNS_ObjRelSpeed"]),
                d_obst_mps2=max(0.0, -(e["ESC_LongAccel"] + o["SNS_ObjRelAccel"])))


def oracle_min_gap(st: dict) -> float:
    from harness import oracle
    return oracle.min_gap(**st).min_gap_m if st["v_mps"] > 0 else st["gap_m"]


@lru_cache(maxsize=None)
def min_gap(name: str, k: int) -> float:
    """The oracle's minimum gap at cycle k's sensor frame (inf: no valid object)."""
    c = play(name)[1][k]
    if c.sns is None or not c.sns["SNS_ObjValid"]:
        return math.inf
    return oracle_min_gap(oracle_state(c.sns, c.esc))


def first_at_most(name: str, limit_m: float, k_from: int = 0) -> int | None:
    """The first cycle from k_from whose frame the oracle puts at most limit_m
    (coarse steps, then the frames between: the minimum gap shrinks as the
    situation closes in)."""
    return _cached(name, f"first_at_most({limit_m!r}, {k_from})", lambda: _first_at_most(name, limit_m, k_from))


def _first_at_most(name: str, limit_m: float, k_from: int) -> int | None:
    n = len(play(name)[1])
    for k in range(k_from, n, COARSE):
        if min_gap(name, k) <= limit_m:
            return next(j for j in range(max(k_from, k - COARSE + 1), k + 1) if min_gap(name, j) <= limit_m)
    return None


def ttc_focus(name: str) -> int:
    """The cycle whose frame shows the shortest time to collision (no integration:
    where a scenario that must not trigger comes closest)."""
    return _cached(name, "ttc_focus", lambda: _ttc_focus(name))


def _ttc_focus(name: str) -> int:
    best, best_k = math.inf, 0
    for k, c in enumerate(play(name)[1]):
        if c.sns is None or not c.sns["SNS_ObjValid"] or c.sns["SNS_ObjRelSpeed"] >= 0:
            continue
        ttc = c.sns["SNS_ObjDistance"] / -c.sns["SNS_ObjRelSpeed"]
        if ttc < best:
            best, best_k = ttc, k
    return best_k


# -- driving the rig ------------------------------------------------------------------


def status(rig, since_s: float = -1e9) -> list[tuple[float, dict]]:
    return [(s.t_s, STATUS.decode(bytes(s.msg.data))) for s in rig.frames(STATUS, since_s)]


def ensure_armed(rig) -> None:
    """A trigger latches (the gateway disarms itself): re-arm with the tester's
    authenticated command when an earlier run left it disarmed."""
    rig.wait(rig.settle_s)          # a fresh bench boots; any: the status frames, the rims' relayed
    seen = status(rig)
    assert seen, f"no GW_Status from the gateway within {rig.settle_s} s ({rig.describe()})"
    if str(seen[-1][1]["GW_Armed"]) != "Armed":
        rig.command(ARM)
        rig.wait(ARM_SETTLE_S)
        last = status(rig)[-1][1]
        assert str(last["GW_Armed"]) == "Armed", f"the gateway did not re-arm: {last}"


def valve_states(rig, since_s: float = -1e9) -> dict[str, str | None]:
    out = {}
    for w, msg in RIM_STATUS.items():
        frames = rig.frames(msg, since_s)
        out[w] = str(msg.decode(bytes(frames[-1].msg.data))[f"RIM_{w}_ValveState"]) if frames else None
    return out


@dataclass
class Played:
    t_start: float
    sns_echo: list[tuple[int, float]]     # (cycle, when the bus carried our frame)
    valves_before: dict
    uart_before: dict


def drive(rig, name: str, k0: int, k1: int, *, tail_s: float = TAIL_S) -> Played:
    """Play cycles k0..k1 of the scenario onto the bus at their pace, then listen."""
    _, cycles = play(name)
    ensure_armed(rig)
    valves_before = valve_states(rig)
    uart_before = {chip: rig.uart(chip) for chip in rig.uarts.ports}
    t_start = rig.now_s() + 0.002
    sent_k = []
    for k in range(k0, k1 + 1):
        c = cycles[k]
        t_k = t_start + c.t_s - cycles[k0].t_s
        rig.wait_until(t_k)
        rig.send(ESC.frame_id, dbc.encode(ESC, rig.next_counter(ESC), **c.esc))
        if c.sns is not None:
            rig.wait_until(t_k + ESC_LEAD_S)
            rig.send(SNS.frame_id, dbc.encode(SNS, rig.next_counter(SNS), **c.sns))
            sent_k.append(k)
    rig.wait(tail_s)
    echoes = [s.t_s for s in rig.frames(SNS, t_start, own=True)]
    assert len(echoes) == len(sent_k), f"{len(sent_k)} SNS_Object sent, {len(echoes)} seen on the bus"
    return Played(t_start, list(zip(sent_k, echoes)), valves_before, uart_before)


def new_uart(rig, played: Played, chip: str) -> str:
    return rig.uart(chip)[len(played.uart_before.get(chip, "")):] if chip in played.uart_before else ""


# -- the tests ----------------------------------------------------------------------


@pytest.mark.parametrize("name", TRIGGERING)
def test_library_scenario_triggers_in_the_oracles_band(rig, name):
    sc, cycles = play(name)
    k_plus = first_at_most(name, BAND_M)
    k_minus = first_at_most(name, -BAND_M, k_plus)
    assert k_plus is not None and k_minus is not None, "the scenario never enters the band (the premise)"
    k0 = max(0, k_plus - round(LEAD_S / CYCLE_S))
    k1 = min(len(cycles) - 1, k_minus + round(LATE_S / CYCLE_S) + 2)
    p = drive(rig, name, k0, k1)
    u = rig.uncertainty_s()
    echo = dict(p.sns_echo)
    sns_wire_s = frame_time_s(can.Message(arbitration_id=SNS.frame_id, data=bytes(8), is_extended_id=False),
                              rig.bitrate)
    status_wire_s = sns_wire_s          # both 8-byte frames with an 11-bit identifier

    triggered = [(t, s) for t, s in status(rig, p.t_start) if str(s["GW_State"]) == "Triggered"]
    assert triggered, f"{name}: no GW_Status in state Triggered ({rig.describe()})"
    t_status = triggered[0][0]
    # The frame that entered the band went on the wire before the trigger it may cause:
    # the status that reports the trigger comes later still.
    assert t_status > echo[k_plus], f"{name}: triggered before the oracle's band"
    latest_s = echo[k_minus] + sns_wire_s + u + LATE_S + STATUS_CYCLE_S + status_wire_s + u
    assert t_status <= latest_s, \
        f"{name}: late: Triggered {1e3 * (t_status - echo[k_minus]):.2f} ms after the first frame at -{BAND_M} m"
    s = triggered[0][1]
    assert (str(s["GW_Decision"]), str(s["GW_Armed"])) == ("CollisionInevitable", "Disarmed"), s
    assert str(s["GW_TriggerReason"]) in ("TtcBelowThreshold", "DecelAboveLimit", "TtcAndDecel"), s
    assert all(str(x["GW_State"]) == "Triggered" for t, x in status(rig, t_status)), "the trigger latches"

    acks = rig.frames(ACK, p.t_start)
    assert acks, f"{name}: no GW_TriggerAck"
    assert all(dbc.e2e_ok(ACK, bytes(a.msg.data)) for a in acks)
    last = ACK.decode(bytes(acks[-1].msg.data))
    assert all(str(last[f"ACK_Wheel{w}"]) == "Acknowledged" for w in WHEELS), last
    t_ack = acks[0].t_s
    assert t_ack - t_status < ACK_WITHIN_S + u

    valves = valve_states(rig, t_status)
    assert valves == {w: "Open" for w in WHEELS}, valves

    if rig.has_uarts:
        assert "trigger event=" in new_uart(rig, p, "gateway"), new_uart(rig, p, "gateway")
        for w in WHEELS:
            if p.valves_before.get(w) != "Open":       # a rim prints the first opening of its valve
                chip = f"rim_{w.lower()}"
                assert "fire event=" in new_uart(rig, p, chip), (chip, new_uart(rig, p, chip))

    deciding_k, t_deciding = max(((k, t) for k, t in p.sns_echo if t < t_status), key=lambda kt: kt[1])
    print(f"\n{name} on the {rig.describe()}: band frames {k_plus}..{k_minus}, deciding frame {deciding_k}; "
          f"end of deciding SNS_Object -> GW_Status Triggered {1e3 * (t_status - t_deciding):.3f} ms, "
          f"-> GW_TriggerAck {1e3 * (t_ack - t_deciding):.3f} ms "
          f"(+- {1e3 * (2 * u + sns_wire_s):.3f} ms; the status is cyclic: up to {1e3 * STATUS_CYCLE_S:.0f} ms "
          f"after the decision); ACK_Latency {last['ACK_Latency']} ms")


@pytest.mark.parametrize("name", NOT_TRIGGERING)
def test_library_scenario_that_must_not_trigger_does_not(rig, name):
    sc, cycles = play(name)
    assert sc["expect"]["triggered"] is False          # the premise: the library says so
    focus = ttc_focus(name)
    k0 = max(0, focus - round(LEAD_S / CYCLE_S))
    k1 = min(len(cycles) - 1, focus + round(LEAD_S / CYCLE_S))
    p = drive(rig, name, k0, k1, tail_s=0.1)
    seen = status(rig, p.t_start)
    assert len(seen) >= (k1 - k0) * CYCLE_S / STATUS_CYCLE_S / 2, "GW_Status is sent every 10 ms"
    assert not [s for _, s in seen if str(s["GW_State"]) == "Triggered"]
    assert str(seen[-1][1]["GW_Armed"]) == "Armed"
    assert rig.frames(ACK, p.t_start) == []
    if rig.has_uarts:
        assert "trigger event=" not in new_uart(rig, p, "gateway")
        assert all("fire event=" not in new_uart(rig, p, f"rim_{w.lower()}") for w in WHEELS)


def test_bad_input_never_triggers_and_is_counted(rig):
    """A safe approach (following at 15 m, same speed); between its good frames,
    frames that describe an object 0.5 m ahead, 20 m/s slower, each inevitable on its
    own, but malformed (7 bytes), with a bad CRC, a repeated alive counter, or a single
    ghost (a valid frame not confirmed by the next). None may trigger; the gateway
    counts each rejection class on the bus."""
    ensure_armed(rig)
    safe = dict(SNS_ObjValid=1, SNS_ObjDistance=15.0, SNS_ObjRelSpeed=0.0, SNS_ObjRelAccel=0.0, SNS_ObjQuality=90)
    ghost = dict(safe, SNS_ObjDistance=0.5, SNS_ObjRelSpeed=-20.0)
    esc = dict(ESC_BrakePedal=0, ESC_AbsActive=0, ESC_DriveDirection=1, ESC_VehicleSpeed=22.0, ESC_LongAccel=0.0)
    assert oracle_min_gap(oracle_state(ghost, esc)) < -BAND_M   # each bad frame, if believed, is inevitable
    uart_before = {chip: rig.uart(chip) for chip in rig.uarts.ports}
    n_lead = 30                     # good frames first: the inputs valid, a counter reference
    plan = ["good"] * n_lead + ["short", "good", "bad_crc", "good", "repeated", "good"] * 4 \
        + ["good", "ghost"] + ["good"] * 20
    sent = {"short": 0, "bad_crc": 0, "repeated": 0}
    t_start = rig.now_s() + 0.002
    last_good_counter = None
    for i, kind in enumerate(plan):
        t_k = t_start + i * CYCLE_S
        rig.wait_until(t_k)
        rig.send(ESC.frame_id, dbc.encode(ESC, rig.next_counter(ESC), **esc))
        rig.wait_until(t_k + ESC_LEAD_S)
        if kind == "repeated":
            data = dbc.encode(SNS, last_good_counter, **ghost)       # the counter of the frame before
        elif kind in ("short", "bad_crc"):
            # rejected before the counter check: the next good frame takes this counter
            data = dbc.encode(SNS, rig.next_counter(SNS, consume=False), **ghost)
            data = data[:7] if kind == "short" else bytes([data[0] ^ 0x5A]) + data[1:]
        else:
            last_good_counter = rig.next_counter(SNS)
            data = dbc.encode(SNS, last_good_counter, **(ghost if kind == "ghost" else safe))
        if kind in sent:
            sent[kind] += 1
        rig.send(SNS.frame_id, data)
    t_bad0 = t_start + n_lead * CYCLE_S
    t_bad1 = t_start + (len(plan) - 20) * CYCLE_S
    rig.wait(2 * COUNTERS.cycle_time / 1000 + 0.02)

    seen = status(rig, t_start)
    assert seen and not [s for _, s in seen if str(s["GW_State"]) == "Triggered"]
    assert rig.frames(ACK, t_start) == []
    # the counters just before the first bad frame, and once the last was taken
    before = [s for s in rig.frames(COUNTERS, t_start) if s.t_s < t_bad0]
    after = [s for s in rig.frames(COUNTERS, t_bad1 + 0.002)]
    assert before and after, "GW_RejectCounters is sent every 100 ms"
    c0, c1 = (COUNTERS.decode(bytes(x[-1].msg.data)) for x in (before, after))
    delta = {k: (c1[k] - c0[k]) % 256 for k in ("GWC_WrongDlc", "GWC_BadCrc", "GWC_BadCounter", "GWC_TooEarly")}
    # the length and the CRC are checked before the frame's time: exact
    assert (delta["GWC_WrongDlc"], delta["GWC_BadCrc"]) == (sent["short"], sent["bad_crc"]), (delta, sent)
    # A tester that is late once and then on time (the guest's, at 0.1x) makes a frame
    # sooner than half the cycle: dropped as too early before its counter is looked at
    # (docs/decision.md). That frame is a "repeated" one (counted TooEarly instead), or
    # the good one before a "repeated" one, whose counter is then in sequence. Either
    # way each early frame takes at most one from GWC_BadCounter, and adds none; on
    # the virtual-time bench none is early and the count is exact.
    early = delta["GWC_TooEarly"]
    assert sent["repeated"] - early <= delta["GWC_BadCounter"] <= sent["repeated"], (delta, sent)
    if rig.kind == "sim":
        assert early == 0 and delta["GWC_BadCounter"] == sent["repeated"], (delta, sent)
    if rig.has_uarts:
        assert "trigger event=" not in rig.uart("gateway")[len(uart_before.get("gateway", "")):]


def test_self_test_answers_within_p2_and_the_criterion_and_link_pass(rig):
    """TST_Command SelfTest with no vehicle motion on the bus (the dynamics time out
    first): one GW_SelfTest within ISO 14229-2's P2server_max; on this bench's own
    chip the collision criterion agrees with the oracle's known answers within 5 mm
    and 5 ms per run, and the transmitter answers. The rims' readiness depends on
    their real pressures (on hardware) and is reported, not asserted."""
    rig.wait(rig.settle_s)
    rig.wait(3 * ESC.cycle_time / 1000 + 0.01)     # no valid dynamics: no trigger possible
    t0 = rig.now_s()
    rig.command(SELF_TEST)
    sent = rig.now_s()
    rig.wait(P2_SERVER_MAX_S + frame_time_s(can.Message(data=bytes(8))) + rig.uncertainty_s())
    got = rig.frames(SELFTEST, t0)
    assert len(got) == 1, f"{len(got)} GW_SelfTest frames after one SelfTest ({rig.describe()})"
    data = bytes(got[0].msg.data)
    assert dbc.e2e_ok(SELFTEST, data)
    m = SELFTEST.decode(data)
    assert str(m["STR_Result"]) in ("Pass", "Fail"), m
    assert (str(m["STR_Criterion"]), str(m["STR_Link"]), m["STR_CriterionStates"]) == ("Pass", "Ok", KAT_STATES), m
    assert m["STR_CriterionError"] <= KAT_TOL_MM and 0 < m["STR_CriterionTime"] <= BUDGET_US
    assert got[0].t_s - sent <= P2_SERVER_MAX_S + 2 * rig.uncertainty_s()
    print(f"self test on the {rig.describe()}: {m['STR_Result']}, calibration {m['STR_Calibration']}, "
          f"rims ready {[w for w in WHEELS if str(m[f'STR_RimReady{w}']) == 'Ready']}, "
          f"answered {(got[0].t_s - sent) * 1e3:.1f} ms after the command")
