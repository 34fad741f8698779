"""The tester: authenticated ``TST_Command`` frames on any python-can bus, and what
the gateway answers (docs/can_database.md, "The authenticated command").

    python -m harness tester selftest                    # the bench of `make flash-sim`
    python -m harness tester arm -i socketcan -c can0     # real boards
    python -m harness tester set-calibration --param 0x60 --context hil

A command is the DBC's ``TST_Command``: E2E profile 2, the code and parameter,
the low 8 bits of the tester's 32-bit freshness value (FV) and 24 bits of
AES-128-CMAC over the identifier, payload bytes 1-3 and the full FV. The FV is
kept in a file, as a tester keeps it in non-volatile memory: the same file as the
HIL tests' (``build/hil/tester_fv.json``) on a real bus, one per bench run for the
bench of ``make flash-sim`` (its gateway's EEPROM starts erased). After sending,
the tester listens: ``GW_SelfTest`` for a self test, the next ``GW_Status`` for
Arm and Disarm, and ``GW_RejectCounters`` before and after to tell a refused
command (``GWC_BadCrc``: wrong MAC or key; ``GWC_OutOfRange``: a stale FV) from
an accepted one.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import can

from . import dbc, paths
from .bench import BenchError
from .rig import BENCH_KEY, CMD, command_frame

STATUS, COUNTERS, SELFTEST = dbc.message("GW_Status"), dbc.message("GW_RejectCounters"), dbc.message("GW_SelfTest")
#: CLI names of the DBC's CMD_Code choices
COMMANDS = {str(name): code for code, name in CMD.get_signal_by_name("CMD_Code").choices.items()}
CLI_NAMES = {"arm": "Arm", "disarm": "Disarm", "reset-counters": "ResetCounters", "selftest": "SelfTest",
             "set-calibration": "SetCalibration"}
WHEELS = ("FL", "FR", "RL", "RR")
RIM_STATUS = {w: dbc.message(f"GW_RimStatus{w}") for w in WHEELS}
#: ISO 14229-2: a server answers within P2server_max (50 ms); the counters come every 100 ms
ANSWER_WAIT_S = 0.25
HIL_FV_FILE = paths.BUILD / "hil" / "tester_fv.json"
E2E_MODULO = 16
COUNTER_MAX = 255              # GW_RejectCounters' 8-bit signals saturate here


def next_fv(path: Path) -> int:
    """The tester's next freshness value, kept in path (1 when there is none yet)."""
    try:
        fv = int(json.loads(path.read_text())["fv"]) + 1
    except FileNotFoundError:
        fv = 1
    except (json.JSONDecodeError, KeyError, TypeError, ValueError):
        raise BenchError(f"{path}: not a freshness-value file ({{\"fv\": N}}); fix it or delete it "
                         "(a new tester starts at 1, and a gateway that accepted more refuses it)") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"fv": fv}) + "\n")
    return fv


def parse_key(text: str) -> bytes:
    """A 128-bit key: 32 hex digits, or 16 ASCII characters."""
    t = text.strip()
    if len(t) == 32:
        try:
            return bytes.fromhex(t)
        except ValueError:
            pass
    if len(t) == 16 and t.isascii():
        return t.encode()
    raise BenchError(f"a key is 16 bytes: 32 hex digits or 16 ASCII characters (got {len(t)} characters)")


@dataclass
class Answer:
    """What the gateway showed after one command."""
    command: str
    fv: int
    accepted: bool | None = None        # None: no GW_RejectCounters seen to tell
    refusal: str | None = None
    status: dict | None = None          # the first GW_Status after the command
    self_test: dict | None = None       # GW_SelfTest, for SelfTest
    self_test_ms: float | None = None   # its time after the command
    notes: list[str] = field(default_factory=list)
    counters_after: dict | None = None  # ResetCounters: the judged counters after it
    rim_reasons: dict = field(default_factory=dict)   # SelfTest: wheel -> why it is not ready

    @property
    def ok(self) -> bool:
        if self.accepted is False:
            return False
        if self.command == "SelfTest":
            return self.self_test is not None and str(self.self_test["STR_Result"]) == "Pass"
        if self.command in ("Arm", "Disarm") and self.status is not None:
            return str(self.status["GW_Armed"]) == ("Armed" if self.command == "Arm" else "Disarmed")
        return self.accepted is True

    def lines(self) -> list[str]:
        out = [f"{self.command} sent (FV {self.fv})"]
        if self.refusal:
            out.append(f"refused by the gateway: {self.refusal}")
        elif self.accepted:
            out.append("accepted (no rejection counted)")
        if self.self_test is not None:
            st = self.self_test
            out.append(f"GW_SelfTest after {self.self_test_ms:.1f} ms: {st['STR_Result']} (seq {st['STR_TestSeq']})")
            if str(st["STR_Result"]) in ("Pass", "Fail"):
                out.append(f"  criterion {st['STR_Criterion']}: {st['STR_CriterionStates']} known states, "
                           f"worst error {st['STR_CriterionError']} mm, longest run {st['STR_CriterionTime']} us")
                out.append(f"  SPI link {st['STR_Link']}, calibration {st['STR_Calibration']}")
                out.append("  rims " + ", ".join(f"{w} {st[f'STR_RimReady{w}']}" for w in WHEELS))
                for w, why in self.rim_reasons.items():
                    out.append(f"  rim {w} not ready: {why}")
        if self.status is not None:
            out.append(f"GW_Status: {self.status['GW_State']}, {self.status['GW_Armed']}")
        out.extend(self.notes)
        return out


class Tester:
    """Sends authenticated commands on bus (opened with receive_own_messages, so
    that the command's own frame gives its time) and reads the answers. Times are
    the bus's timestamps: virtual seconds on simbench, wall seconds elsewhere,
    divided by time_scale (the live bench's pace) to get the system's seconds."""

    def __init__(self, bus: can.BusABC, fv_file: Path, key: bytes = BENCH_KEY, time_scale: float = 1.0):
        self.bus = bus
        self.fv_file = Path(fv_file)
        self.key = key
        self.time_scale = time_scale

    def _listen(self, seconds: float, since: float | None = None) -> list[can.Message]:
        """The frames of the next `seconds` of system time, counted from `since`
        (a bus timestamp) or from the first frame heard; stops early when the bus
        stays silent that long."""
        span = seconds / self.time_scale            # in the bus's own seconds
        out: list[can.Message] = []
        t_end = None if since is None else since + span
        wall_guard = time.monotonic() + 5.0 + 4 * span
        while time.monotonic() < wall_guard:
            msg = self.bus.recv(timeout=span)
            if msg is None:
                break
            if msg.is_error_frame:
                continue
            out.append(msg)
            if t_end is None:
                t_end = msg.timestamp + span
            if msg.timestamp >= t_end:
                break
        return out

    @staticmethod
    def _decode(msg_def, frames: list[can.Message], after: float | None = None) -> list[tuple[float, dict]]:
        return [(m.timestamp, msg_def.decode(bytes(m.data))) for m in frames
                if m.arbitration_id == msg_def.frame_id and len(m.data) == msg_def.length
                and (after is None or m.timestamp > after)
                and (not dbc.data_ids(msg_def) or dbc.e2e_ok(msg_def, bytes(m.data)))]

    def _judge(self, ans: Answer, name: str, before: dict, after: dict) -> None:
        """Accepted or refused, from GW_RejectCounters before and after the command.
        The counters saturate at 255 (firmware/gateway/gw_frames.c) and ResetCounters
        sets them to 0: a difference is signed, never taken modulo 256."""
        judged = ("GWC_BadCounter", "GWC_BadCrc", "GWC_OutOfRange")
        d = {sig: int(after[sig]) - int(before[sig]) for sig in judged}
        went_down = [sig for sig in judged if d[sig] < 0]
        saturated = [sig for sig in judged if int(before[sig]) >= COUNTER_MAX]
        fv = ans.fv
        if d["GWC_BadCounter"] > 0:
            ans.refusal = (f"E2E alive counter {fv % E2E_MODULO} out of sequence (GWC_BadCounter "
                           f"+{d['GWC_BadCounter']}): {self.fv_file} was reset or edited, or another tester "
                           "used the bus; the gateway takes this counter as its new reference, so the next "
                           "command passes E2E")
        elif d["GWC_BadCrc"] > 0:
            ans.refusal = f"wrong MAC: another key, or a frame damaged after its CRC (GWC_BadCrc +{d['GWC_BadCrc']})"
        elif d["GWC_OutOfRange"] > 0:
            ans.refusal = (f"freshness value {fv} outside the gateway's window (GWC_OutOfRange "
                           f"+{d['GWC_OutOfRange']}): not after the last it accepted, or more than 128 ahead "
                           f"of it; set the FV in {self.fv_file} just past the gateway's (its console "
                           "prints `auth fv=`)")
        if ans.refusal:
            ans.accepted = False
        elif went_down and name != "ResetCounters":
            ans.notes.append(f"GW_RejectCounters went down ({', '.join(went_down)}): the gateway reset "
                             "them or restarted meanwhile; acceptance not known")
        elif saturated:
            ans.notes.append(f"{', '.join(saturated)} at {COUNTER_MAX} (saturated): a refusal would not "
                             "show; acceptance not known (reset-counters first)")
        else:
            ans.accepted = True
            if name == "ResetCounters":
                ans.counters_after = {sig: int(after[sig]) for sig in judged}

    def _latest_rim_status(self, frames: list[can.Message]) -> dict:
        """wheel -> the latest GW_RimStatus<wheel> signals heard (the gateway relays every 100 ms)."""
        out = {}
        for w, msg in RIM_STATUS.items():
            got = self._decode(msg, frames)
            if got:
                out[w] = got[-1][1]
        return out

    def command(self, name: str, param: int = 0) -> Answer:
        if name not in COMMANDS:
            raise BenchError(f"unknown command {name!r}: the DBC has {', '.join(COMMANDS)}")
        if not 0 <= param <= 255:
            raise BenchError(f"the parameter is one byte (0-255), got {param}")
        # the counters before (every 100 ms)
        c0_frames = self._listen(COUNTERS.cycle_time / 1000 + 0.02)
        c0 = self._decode(COUNTERS, c0_frames)
        fv = next_fv(self.fv_file)
        data = command_frame(fv % E2E_MODULO, COMMANDS[name], param, fv, self.key)
        self.bus.send(can.Message(arbitration_id=CMD.frame_id, data=data, is_extended_id=False))
        after = self._listen(ANSWER_WAIT_S)
        echo = [m.timestamp for m in after if m.arbitration_id == CMD.frame_id and bytes(m.data) == data]
        t_sent = echo[0] if echo else (after[0].timestamp if after else None)
        ans = Answer(name, fv)
        c1 = self._decode(COUNTERS, after, t_sent)
        if c0 and c1:
            self._judge(ans, name, c0[-1][1], c1[-1][1])
        else:
            ans.notes.append("no GW_RejectCounters on the bus: acceptance not known")
        st = self._decode(STATUS, after, t_sent)
        if st:
            ans.status = st[-1][1]
        if name == "SelfTest":
            s = self._decode(SELFTEST, after, t_sent)
            if s:
                ans.self_test = s[0][1]
                ans.self_test_ms = (s[0][0] - t_sent) * self.time_scale * 1e3 if echo else float("nan")
                # the relayed rim status as it stood when the gateway answered
                before = [m for m in c0_frames + after if m.timestamp <= s[0][0]]
                ans.rim_reasons = rim_reasons(ans.self_test, self._latest_rim_status(before))
            elif ans.accepted is not False:
                ans.notes.append(f"no GW_SelfTest within {ANSWER_WAIT_S * 1e3:.0f} ms")
        if not echo:
            ans.notes.append("the interface does not give the tester its own frames back: times are "
                             "from the first frame after the command")
        return ans


def rim_reasons(self_test: dict, rim_status: dict) -> dict:
    """Why each rim the self test found not ready is so, in the gateway's own words
    (its console's FL=stale|valve|sensor|drop, gw_selftest.c, in that order of checks),
    read from the GW_RimStatus frame it relays: the console is not on the bus."""
    out = {}
    for w in WHEELS:
        if str(self_test.get(f"STR_RimReady{w}")) in ("1", "Ready"):
            continue
        st = rim_status.get(w)
        if st is None:
            out[w] = "no GW_RimStatus" + w + " heard to tell why"
            continue
        tyre, chamber = st[f"RIM_{w}_TyrePressure"], st[f"RIM_{w}_ChamberPressure"]
        if str(st[f"RIM_{w}_LinkOk"]) == "Lost":
            out[w] = "stale: no status from the rim within 1 s (the radio link)"
        elif str(st[f"RIM_{w}_ValveState"]) != "Closed":
            out[w] = f"valve: {st[f'RIM_{w}_ValveState']} (or the rim's counter store failed)"
        elif "NotAvailable" in (str(tyre), str(chamber)):
            which = [n for n, v in (("tyre", tyre), ("chamber", chamber)) if str(v) == "NotAvailable"]
            out[w] = (f"sensor: {' and '.join(which)} pressure not measured (NotAvailable; on the bench "
                      "of make flash-sim, set the rims' ADC inputs, docs/hil.md)")
        else:
            out[w] = (f"drop: opening would lower the tyre by less than 0.25 bar (tyre {tyre:.2f} bar, "
                      f"chamber {chamber:.2f} bar; seed Eq. 4.4)")
    return out


def default_fv_file(interface: str) -> Path:
    """The FV file: per bench run for the bench of make flash-sim, the HIL tests' own otherwise."""
    if interface == "simbench":
        from . import sim
        st = sim.state()
        if not st:
            raise BenchError("no bench is running: start one with `make flash-sim`")
        return paths.SIM_STATE_DIR / f"tester_fv-{st['pid']}.json"
    return HIL_FV_FILE
