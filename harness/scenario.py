"""Scenario files (TOML): loading and validation.

Every key has a type, a range and, except ``name``, ``duration_s``,
``ego.speed_kmh`` and ``obstacle.gap_m``, a default; docs/scenarios.md lists them
all (it is checked against ``SCHEMA`` by a test). A key that is unknown, missing
where required, of the wrong type or out of range is a :class:`ScenarioError`
that names the file, the key and the reason, in one line.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REQUIRED = object()
OPTIONAL = object()          # no default: absent means "not used" (e.g. no braking)
DBC_CYCLE = object()         # default: SNS_Object's GenMsgCycleTime in the firmware build's DBC


def build_dbc_path() -> Path:
    """The DBC the firmware in paths.FIRMWARE was built from (firmware/Makefile
    copies it there), else the project's."""
    from . import dbc, paths
    built = paths.FIRMWARE / "trigger_chain.dbc"
    return built if built.exists() else dbc.DBC_PATH


def sensor_cycle_s(dbc_path: str | Path | None = None) -> float:
    """SNS_Object's GenMsgCycleTime [s] in dbc_path (default: the build's DBC)."""
    from . import dbc
    db = dbc.database(str(dbc_path or build_dbc_path()))
    return db.get_message_by_name("SNS_Object").cycle_time / 1000.0


@dataclass(frozen=True)
class Key:
    type: type | tuple
    default: Any
    lo: float | None = None
    hi: float | None = None
    choices: tuple | None = None
    doc: str = ""


SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "name": Key(str, REQUIRED, doc="scenario name, used in reports"),
        "duration_s": Key(float, REQUIRED, 0.1, 600.0, doc="virtual time simulated"),
        "description": Key(str, "", doc="free text"),
    },
    "ego": {
        "speed_kmh": Key(float, REQUIRED, 0.0, 250.0, doc="initial speed"),
        "road_resistance": Key(bool, True, doc="aerodynamic drag and rolling resistance (seed Eq. 2.1)"),
        "brake_start_s": Key(float, OPTIONAL, 0.0, 600.0, doc="driver/AEB braking starts; absent: no braking"),
        "brake_decel_mps2": Key(float, 9.0, 0.0, 15.0, doc="requested deceleration (capped by friction)"),
        "brake_ramp_s": Key(float, 0.15, 0.0, 2.0, doc="linear build-up from 0 to the requested deceleration"),
        "reverse": Key(bool, False, doc="the ego reverses (speed_kmh backwards): must never trigger"),
    },
    "obstacle": {
        "gap_m": Key(float, REQUIRED, 0.0, 500.0, doc="ego front to obstacle rear at t = 0"),
        "speed_kmh": Key(float, 0.0, 0.0, 250.0, doc="initial speed"),
        "brake_start_s": Key(float, OPTIONAL, 0.0, 600.0, doc="the obstacle brakes with a step"),
        "brake_decel_mps2": Key(float, 6.0, 0.0, 15.0, doc="... to this deceleration, until standstill"),
        "accel_start_s": Key(float, OPTIONAL, 0.0, 600.0, doc="the obstacle accelerates away"),
        "accel_mps2": Key(float, 2.0, 0.0, 10.0, doc="... with this acceleration"),
        "leave_lane_s": Key(float, OPTIONAL, 0.0, 600.0, doc="the obstacle leaves the lane (the sensor loses it)"),
    },
    "sensor": {
        "period_s": Key(float, DBC_CYCLE, 0.005, 0.2,
                        doc="frame period; default: SNS_Object's GenMsgCycleTime in the DBC of the firmware build"),
        "jitter_s": Key(float, 0.0, 0.0, 0.1, doc="cycle jitter: each frame's instant off its nominal one, "
                                                  "up to this (uniform) or with this standard deviation (normal)"),
        "jitter_dist": Key(str, "uniform", choices=("uniform", "normal"), doc="the jitter's distribution"),
        "latency_s": Key(float, 0.0, 0.0, 0.5, doc="measurement to frame on the bus"),
        "distance_noise_m": Key(float, 0.0, 0.0, 5.0, doc="standard deviation of the distance"),
        "dropout": Key(float, 0.0, 0.0, 1.0, doc="probability that a frame is not sent"),
        "range_m": Key(float, 200.0, 1.0, 500.0, doc="no object beyond this distance (valid = 0)"),
        "seed": Key(int, 1, 0, 2**31 - 1, doc="noise and dropout seed"),
        "ghost_at_s": Key(list, [], doc="times of single implausible frames (a ghost object)"),
        "ghost_gap_m": Key(float, 2.0, 0.0, 500.0, doc="distance reported by a ghost frame"),
        "stop_at_s": Key(float, OPTIONAL, 0.0, 600.0, doc="the sensor stops sending (stale data)"),
        "invalid_from_s": Key(float, OPTIONAL, 0.0, 600.0, doc="the sensor reports 'not valid' from then on"),
    },
    "road": {
        "mu": Key(float, 1.0, 0.05, 1.5, doc="peak friction coefficient"),
        "mu_left": Key(float, OPTIONAL, 0.05, 1.5, doc="split friction: the left wheels' road (wheel model); absent: mu"),
        "mu_right": Key(float, OPTIONAL, 0.05, 1.5, doc="... the right wheels' road; absent: mu"),
    },
    "vehicle": {
        "model": Key(str, "point_mass", choices=("point_mass", "wheels"),
                     doc="point_mass: friction-capped braking; wheels: four wheels, mu-slip, ABS, yaw"),
        "mass_kg": Key(float, 1400.0, 100.0, 5000.0, doc="ego mass (both models)"),
        "wheelbase_m": Key(float, 2.637, 1.0, 5.0, doc="wheel model: wheelbase"),
        "track_m": Key(float, 1.535, 0.8, 2.5, doc="wheel model: track width"),
        "front_load_share": Key(float, 0.61, 0.2, 0.8, doc="wheel model: static front axle load share"),
        "cg_height_m": Key(float, 0.55, 0.2, 1.5, doc="wheel model: centre of gravity height (load transfer)"),
        "brake_balance_front": Key(float, 0.7, 0.3, 0.9, doc="wheel model: front share of the brake torque"),
        "wheel_radius_m": Key(float, 0.30, 0.15, 0.6, doc="wheel model: rolling radius"),
        "wheel_inertia_kgm2": Key(float, 0.4, 0.05, 5.0, doc="wheel model: wheel inertia (seed Ch. 8: 0.4)"),
        "cornering_front_n_per_rad": Key(float, 100e3, 1e3, 1e6, doc="wheel model: front axle cornering stiffness"),
        "cornering_rear_n_per_rad": Key(float, 120e3, 1e3, 1e6, doc="wheel model: rear axle cornering stiffness"),
    },
    "abs": {
        "algorithm": Key(str, "threshold", choices=("threshold", "gradient"),
                         doc="seed Ch. 8: (a) slip threshold, (b) force/slip gradient (Eq. 8.1/8.2)"),
        "delta_torque_nm": Key(float, 200.0, 1.0, 2000.0, doc="brake torque step (seed: 200 Nm)"),
        "period_s": Key(float, 0.03, 0.001, 0.5, doc="control period (seed: 0.03 s)"),
        "slip_target": Key(float, 0.05, 0.005, 0.5, doc="algorithm (a): slip threshold s* (seed: 0.05)"),
    },
    "rim": {
        "actuator": Key(str, "burst_disc", choices=("burst_disc", "valve"), doc="what opens the link"),
        "tyre_volume_l": Key(float, 11.0, 1.0, 100.0, doc="tyre volume"),
        "tyre_pressure_bar": Key(float, 2.2, 0.5, 10.0, doc="tyre pressure, gauge"),
        "chamber_volume_l": Key(float, 3.0, 0.1, 100.0, doc="second chamber volume"),
        "chamber_pressure_bar": Key(float, 0.6, -1.0, 10.0, doc="second chamber pressure, gauge"),
        "thermodynamics": Key(str, "adiabatic", choices=("adiabatic", "isothermal"), doc="gas exchange"),
        "valve_c_dm3_s_bar": Key(float, 0.166, 0.001, 100.0, doc="ISO 6358 sonic conductance"),
        "valve_b": Key(float, 0.4, 0.0, 0.99, doc="ISO 6358 critical pressure ratio"),
        "valve_delay_s": Key(float, 0.01, 0.0, 1.0, doc="valve switching delay"),
        "disc_area_mm2": Key(float, 150.0, 0.1, 2000.0, doc="burst disc effective area"),
        "disc_delay_s": Key(float, 0.002, 0.0, 1.0, doc="initiator and rupture delay (plant.pneumatics' default)"),
        "failed": Key(list, [], choices=("FL", "FR", "RL", "RR"),
                      doc="rims whose link never opens (dead rim, cut radio link, stuck valve)"),
    },
    "radio": {
        "frame_loss": Key(float, 0.0, 0.0, 1.0, doc="per-link frame loss probability"),
        "seed": Key(int, 1, 0, 2**31 - 1, doc="air channel seed"),
    },
    "can": {
        "bitrate": Key(int, 500_000, choices=(125_000, 250_000, 500_000, 1_000_000), doc="bit rate"),
        "background_load": Key(float, 0.0, 0.0, 0.95, doc="share of the bus taken by other traffic"),
    },
    "expect": {
        "triggered": Key(bool, OPTIONAL, doc="the library's expectation: must (not) trigger"),
    },
}


class ScenarioError(ValueError):
    """One line: file, key, reason."""


def _check(path: str, section: str, key: str, spec: Key, value: Any) -> Any:
    where = f"{path}: {section + '.' if section else ''}{key}"
    t = spec.type
    if t is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}: must be a number, not {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ScenarioError(f"{where}: must be finite, not {value!r}")
    elif t is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where}: must be an integer, not {type(value).__name__} {value!r}")
    elif t is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{where}: must be true or false, not {value!r}")
    elif t is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: must be a string, not {type(value).__name__} {value!r}")
    elif t is list and spec.choices is not None:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ScenarioError(f"{where}: must be a list of names ({', '.join(spec.choices)}), not {value!r}")
        bad = [v for v in value if v not in spec.choices]
        if bad or len(set(value)) != len(value):
            raise ScenarioError(f"{where}: {bad or value!r}: each must be one of {', '.join(spec.choices)}, once")
        return list(value)
    elif t is list:
        if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise ScenarioError(f"{where}: must be a list of numbers (seconds), not {value!r}")
        value = [float(v) for v in value]
    if spec.choices is not None and value not in spec.choices:
        raise ScenarioError(f"{where}: must be one of {', '.join(map(str, spec.choices))}, not {value!r}")
    if spec.lo is not None and value < spec.lo or spec.hi is not None and value > spec.hi:
        raise ScenarioError(f"{where}: {value!r} is out of range [{spec.lo}, {spec.hi}]")
    return value


@dataclass(frozen=True)
class Scenario:
    path: str
    values: dict[str, dict[str, Any]]

    def __getitem__(self, section: str) -> dict[str, Any]:
        return self.values[section]

    @property
    def name(self) -> str:
        return self.values[""]["name"]

    @property
    def duration_s(self) -> float:
        return self.values[""]["duration_s"]


def parse(text: str, path: str = "<scenario>", dbc_path: str | Path | None = None) -> Scenario:
    """dbc_path: the DBC whose SNS_Object cycle is the default sensor period
    (default: the firmware build's, build_dbc_path())."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    values: dict[str, dict[str, Any]] = {}
    top = {k: v for k, v in raw.items() if not isinstance(v, dict)}
    sections = {k: v for k, v in raw.items() if isinstance(v, dict)}
    for name in sections:
        if name not in SCHEMA or name == "":
            raise ScenarioError(f"{path}: [{name}]: unknown section (known: "
                                f"{', '.join(s for s in SCHEMA if s)})")
    for section, keys in SCHEMA.items():
        given = top if section == "" else sections.get(section, {})
        for key in given:
            if key not in keys:
                near = ", ".join(keys)
                raise ScenarioError(f"{path}: {section + '.' if section else ''}{key}: unknown key "
                                    f"(known here: {near})")
        out = {}
        for key, spec in keys.items():
            if key in given:
                out[key] = _check(path, section, key, spec, given[key])
            elif spec.default is REQUIRED:
                raise ScenarioError(f"{path}: {section + '.' if section else ''}{key}: required key missing")
            elif spec.default is OPTIONAL:
                out[key] = None
            elif spec.default is DBC_CYCLE:
                out[key] = sensor_cycle_s(dbc_path)
            else:
                out[key] = spec.default
        values[section] = out
    sen = values["sensor"]
    span = {"uniform": 1.0, "normal": 3.0}[sen["jitter_dist"]]
    if sen["jitter_s"] * span >= sen["period_s"] / 2:
        raise ScenarioError(f"{path}: sensor.jitter_s: {sen['jitter_s']} s ({sen['jitter_dist']}) must reach "
                            f"less than half the period ({sen['period_s']} s): frames would change order")
    dur = values[""]["duration_s"]
    for section, keys in values.items():
        for key, v in keys.items():
            if key.endswith("_s") and key != "duration_s" and isinstance(v, float) and v > dur:
                raise ScenarioError(f"{path}: {section}.{key}: {v} s is after the end of the "
                                    f"scenario (duration_s = {dur})")
    return Scenario(path, values)


def load(path: str | Path, dbc_path: str | Path | None = None) -> Scenario:
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{p}: no such scenario file") from None
    except (IsADirectoryError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: cannot read the scenario: {exc}") from None
    return parse(text, str(p), dbc_path)


LIBRARY = Path(__file__).resolve().parents[1] / "plant" / "scenarios"


def library() -> list[Path]:
    return sorted(LIBRARY.glob("*.toml"))
