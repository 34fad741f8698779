"""Longitudinal dynamics of the ego vehicle and of the obstacle.

Model (docs/plant.md, section "Vehicle"):

* deceleration = brake part + resistances (seed Eq. 2.1):
  ``-dv/dt = min(a_demand(t), mu_eff * (g + F_down/m)) + (F_air + F_roll)/m - a_prop``
  with ``F_air = rho/2 * cw*A * v^2`` and ``F_roll = f_R * m * g``;
* the brake demand builds up linearly from its current level to the requested
  deceleration over a ramp time, after an optional dead time; a ramp time of zero
  is a step (the obstacle's braking);
* before its first brake command a vehicle holds its speed (propulsion balances
  the resistances); from the brake command on it has no propulsion;
* a vehicle that reaches v = 0 while braking stands still for good (never reverses);
* the friction coefficient can depend on tyre pressure (:class:`PressureFrictionModel`,
  fitted to the seed's braking tests by :func:`fit_braking_tests`).

Co-simulation: :class:`Scene` integrates the ego vehicle and (optionally) the obstacle
with ``advance_to(t_s)`` / ``step(dt_s)``; :meth:`Scene.state_at` returns position,
speed and acceleration at any time already simulated. Standstill and collision
(gap = 0) are solve_ivp events, located by root finding on the dense output, not on
the step grid.

Internally SI units (m, s, m/s); positions are along the lane, the ego's front at
x = 0 at t0, the obstacle's rear at x = gap_m.
"""
from __future__ import annotations

import bisect
import csv
import functools
import math
from collections import defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Optional, Sequence, Union

import numpy as np
from scipy.integrate import solve_ivp

# --------------------------------------------------------------------------- constants
#: standard acceleration of gravity, m/s^2 (3rd CGPM 1901; ISO 80000-3)
G_MPS2 = 9.80665
#: density of dry air at 20 degC and 101.325 kPa, kg/m^3 (ideal gas, R = 287.05 J/(kg K))
AIR_DENSITY_KGPM3 = 101325.0 / (287.05 * 293.15)
#: km/h -> m/s
KMH = 1.0 / 3.6

#: integration tolerances (relative, absolute in m and m/s)
_RTOL = 1e-10
_ATOL = 1e-9
#: the farthest one solver call looks ahead of the time asked for, s (a standstill,
#: a contact or a brake-demand kink ends it earlier)
LOOKAHEAD_S = 30.0

#: the seed's braking tests, one row per run (Tables 5.1-5.4 and 5.6-5.7 of the thesis)
BRAKING_TESTS_CSV = Path(__file__).resolve().parent / "data" / "braking_tests.csv"


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of a vehicle body for longitudinal dynamics.

    ``drag_area_m2`` is cw*A; ``rolling_resistance`` is f_R (dimensionless);
    ``downforce_area_m2`` is c_z*A with positive = downforce (the mu*F_aero/m term of
    seed Eq. 2.1; passenger cars have a small lift, set to 0 here).
    ``resistances=False`` switches air drag and rolling resistance off (a scenario that
    wants pure kinematics).
    """
    mass_kg: float
    drag_area_m2: float
    rolling_resistance: float
    downforce_area_m2: float = 0.0
    air_density_kgpm3: float = AIR_DENSITY_KGPM3
    resistances: bool = True


#: A compact car (VW Golf VII class, the car of Table 5.4):
#: mass 1400 kg = kerb mass about 1270-1320 kg (VW data for the 1.2/1.4 TSI) + driver and
#: measuring equipment; cw = 0.27-0.29 and A = 2.19 m^2 (VW press data, Golf VII 2012)
#: -> cw*A = 0.62 m^2; f_R = 0.012, the middle of 0.010-0.015 for passenger-car tyres on
#: asphalt (Bosch Automotive Handbook, rolling-resistance table). Lift is neglected.
COMPACT_CAR = VehicleParams(mass_kg=1400.0, drag_area_m2=0.28 * 2.19, rolling_resistance=0.012)

#: Obstacle: kinematics only (its deceleration is what the scenario prescribes).
OBSTACLE = VehicleParams(mass_kg=1400.0, drag_area_m2=0.0, rolling_resistance=0.0, resistances=False)


# --------------------------------------------------------------------------- tyre pressure
#: reference inflation pressure of the braking tests, bar gauge (seed Tables 5.2-5.4)
P_REF_BAR_GAUGE = 2.2


@dataclass(frozen=True)
class PressureFrictionModel:
    """mu(p) = mu_ref * exp(-k * (p - p_ref)): lower pressure, (slightly) more friction.

    ``k_per_bar`` and its standard error come from :func:`fit_braking_tests`.
    """
    k_per_bar: float
    k_se_per_bar: float = 0.0
    p_ref_bar_gauge: float = P_REF_BAR_GAUGE

    def factor(self, pressure_bar_gauge: float) -> float:
        return math.exp(-self.k_per_bar * (pressure_bar_gauge - self.p_ref_bar_gauge))


# --------------------------------------------------------------------------- brake demand
@dataclass(frozen=True)
class BrakeCommand:
    t_cmd_s: float
    decel_mps2: float       # target (>= 0)
    ramp_s: float           # time to go 0 -> decel (the build-up *rate* is decel/ramp)
    dead_s: float = 0.0

    @property
    def t_start_s(self) -> float:
        return self.t_cmd_s + self.dead_s


class BrakeDemand:
    """Piecewise-linear requested deceleration (m/s^2, >= 0).

    Each command starts at ``t_cmd + dead`` from the level the demand has then and moves
    linearly towards its target at the rate ``decel/ramp`` (a ramp of 0 is a step);
    it stays at the target until the next command.
    """

    def __init__(self):
        self.commands: list[BrakeCommand] = []
        self._segs = None

    def add(self, cmd: BrakeCommand) -> None:
        if cmd.decel_mps2 < 0 or cmd.ramp_s < 0 or cmd.dead_s < 0:
            raise ValueError("deceleration, ramp and dead time must be >= 0")
        if self.commands and cmd.t_start_s < self.commands[-1].t_start_s:
            raise ValueError("brake commands must take effect in time order")
        self.commands.append(cmd)
        self._segs = None

    def _segments(self):
        """[(t_start, level_at_start, target, rate, t_reach)] in time order (cached)."""
        if self._segs is None:
            self._segs = self._build_segments()
        return self._segs

    def _build_segments(self):
        segs = []
        level_fn = lambda t: 0.0  # noqa: E731
        for c in self.commands:
            l0 = level_fn(c.t_start_s)
            if c.ramp_s == 0.0:
                rate, t_reach = math.inf, c.t_start_s
            else:
                # the rate is set by the command's own full build-up (0 -> decel in ramp_s);
                # a release (decel 0) drops at the rate of the level it releases from.
                ref = c.decel_mps2 if c.decel_mps2 > 0 else max(l0, 1e-12)
                rate = ref / c.ramp_s
                t_reach = c.t_start_s + abs(c.decel_mps2 - l0) / rate
            segs.append((c.t_start_s, l0, c.decel_mps2, rate, t_reach))

            def level_fn(t, _prev=level_fn, _s=segs[-1]):
                ts, l0_, tgt, rate_, tr = _s
                if t < ts:
                    return _prev(t)
                if t >= tr:
                    return tgt
                return l0_ + math.copysign(rate_ * (t - ts), tgt - l0_)
        return segs

    def value(self, t: float) -> float:
        level = 0.0
        for ts, l0, tgt, rate, tr in self._segments():
            if t < ts:
                break
            level = tgt if t >= tr else l0 + math.copysign(rate * (t - ts), tgt - l0)
        return level

    def breakpoints(self) -> list[float]:
        pts = []
        for ts, _l0, _tgt, _rate, tr in self._segments():
            pts += [ts, tr]
        return sorted(set(pts))

    @property
    def first_command_s(self) -> float:
        return self.commands[0].t_cmd_s if self.commands else math.inf


# --------------------------------------------------------------------------- vehicle
PressureSource = Union[float, Callable[[float], float]]


class Vehicle:
    """One vehicle: parameters, road friction, tyre pressure, brake demand.

    ``mu`` is the friction coefficient the brakes can use (ABS at its limit) at the
    reference pressure; ``pressure_model`` (optional) scales it with the tyre pressure
    given by ``tyre_pressure_bar_gauge`` (a number or a function of t_s, e.g. the
    pneumatics model). Integration is done by :class:`Scene`.
    """

    def __init__(self, speed_kmh: float, params: VehicleParams = COMPACT_CAR, mu: float = 0.9,
                 pressure_model: Optional[PressureFrictionModel] = None,
                 tyre_pressure_bar_gauge: PressureSource = P_REF_BAR_GAUGE,
                 hold_speed: bool = True, name: str = "vehicle"):
        if speed_kmh < 0:
            raise ValueError("the model drives forwards only")
        self.params = params
        self.mu = mu
        self.pressure_model = pressure_model
        self.tyre_pressure_bar_gauge = tyre_pressure_bar_gauge
        self.hold_speed = hold_speed
        self.speed0_mps = speed_kmh * KMH
        self.brake_demand = BrakeDemand()
        self.name = name

    @classmethod
    def obstacle(cls, speed_kmh: float, mu: float = 1.2, name: str = "obstacle") -> "Vehicle":
        """Kinematic obstacle: no resistances, keeps its speed until told to brake."""
        return cls(speed_kmh, params=OBSTACLE, mu=mu, name=name)

    # -- commands (issued by a scenario or the co-simulation; t_cmd >= scene time)
    def brake(self, t_s: float, decel_mps2: float, ramp_s: float = 0.0, dead_s: float = 0.0) -> None:
        """Request ``decel_mps2`` from ``t_s + dead_s`` on, built up linearly over ``ramp_s``."""
        self.brake_demand.add(BrakeCommand(t_s, decel_mps2, ramp_s, dead_s))

    def brake_full(self, t_s: float, ramp_s: float = 0.0, dead_s: float = 0.0) -> None:
        """Full (ABS) braking: the demand rises at mu*g/ramp_s and is then held above the
        friction limit, so the friction cap (with the tyre pressure at each instant) rules."""
        a_fric = self.friction_limit_mps2(t_s + dead_s, self.speed0_mps)
        target = 4.0 * a_fric                       # far above the limit: the cap governs
        self.brake_demand.add(BrakeCommand(t_s, target, ramp_s * 4.0, dead_s))

    def breakpoints(self) -> list[float]:
        """Times where this vehicle's dv/dt has a kink or a jump (the integration is split
        there): the brake demand's and the end of the propulsion at the first command."""
        return self.brake_demand.breakpoints() + [self.brake_demand.first_command_s]

    # -- physics
    def mu_eff(self, t_s: float) -> float:
        if self.pressure_model is None:
            return self.mu
        p = self.tyre_pressure_bar_gauge
        p = p(t_s) if callable(p) else p
        return self.mu * self.pressure_model.factor(p)

    def friction_limit_mps2(self, t_s: float, v_mps: float) -> float:
        """mu * (g + F_down/m): the brake deceleration the road can give (seed Eq. 2.1)."""
        p = self.params
        f_down = 0.5 * p.air_density_kgpm3 * p.downforce_area_m2 * v_mps * v_mps if p.resistances else 0.0
        return self.mu_eff(t_s) * (G_MPS2 + f_down / p.mass_kg)

    def resistance_mps2(self, v_mps: float) -> float:
        """(F_air + F_roll)/m, the F_delay/m term of seed Eq. 2.1 (0 when switched off)."""
        p = self.params
        if not p.resistances or v_mps <= 0.0:
            return 0.0
        return (0.5 * p.air_density_kgpm3 * p.drag_area_m2 * v_mps * v_mps) / p.mass_kg \
            + p.rolling_resistance * G_MPS2

    def brake_decel_mps2(self, t_s: float, v_mps: float) -> float:
        return min(self.brake_demand.value(t_s), self.friction_limit_mps2(t_s, v_mps))

    def accel_mps2(self, t_s: float, v_mps: float) -> float:
        """dv/dt of a moving vehicle (negative when braking)."""
        a_res = self.resistance_mps2(v_mps)
        a_prop = a_res if (self.hold_speed and t_s < self.brake_demand.first_command_s) else 0.0
        return a_prop - a_res - self.brake_decel_mps2(t_s, v_mps)


# --------------------------------------------------------------------------- scene
@dataclass(frozen=True)
class VehicleState:
    t_s: float
    position_m: float
    speed_mps: float
    accel_mps2: float
    standstill: bool

    @property
    def speed_kmh(self) -> float:
        return self.speed_mps / KMH


@dataclass(frozen=True)
class SceneState:
    t_s: float
    ego: VehicleState
    obstacle: Optional[VehicleState]

    @property
    def gap_m(self) -> float:
        """obstacle rear - ego front; <= 0 from the collision on."""
        return math.nan if self.obstacle is None else self.obstacle.position_m - self.ego.position_m

    @property
    def rel_speed_mps(self) -> float:
        """d(gap)/dt = v_obstacle - v_ego (negative while closing in)."""
        return math.nan if self.obstacle is None else self.obstacle.speed_mps - self.ego.speed_mps

    @property
    def rel_accel_mps2(self) -> float:
        return math.nan if self.obstacle is None else self.obstacle.accel_mps2 - self.ego.accel_mps2


@dataclass(frozen=True)
class Collision:
    t_s: float
    closing_speed_mps: float          # v_ego - v_obstacle at contact (> 0)
    ego_speed_mps: float
    obstacle_speed_mps: float

    @property
    def closing_speed_kmh(self) -> float:
        return self.closing_speed_mps / KMH


@dataclass
class _Segment:
    t0: float
    t1: float
    sol: Callable            # dense output: t -> y
    stopped: tuple           # per vehicle, fixed over the segment
    y1: np.ndarray


class Scene:
    """The ego vehicle and optionally an obstacle ``gap_m`` ahead, integrated together.

    ``advance_to(t_s)`` integrates up to ``t_s`` (or to the collision, if
    ``stop_at_collision``: the scene then ends there, :attr:`collision` holds the event
    and ``t_s`` stays at the collision time). :meth:`state_at` works for any time in
    [t0, t_s]. Brake commands may be given to the vehicles at any time >= ``t_s``.
    """

    def __init__(self, ego: Vehicle, obstacle: Optional[Vehicle] = None, gap_m: Optional[float] = None,
                 t0_s: float = 0.0, stop_at_collision: bool = True, max_history_s: float = math.inf):
        if (obstacle is None) != (gap_m is None):
            raise ValueError("an obstacle needs a gap and a gap needs an obstacle")
        if gap_m is not None and gap_m <= 0:
            raise ValueError("the initial gap must be > 0")
        self.vehicles = [ego] + ([obstacle] if obstacle is not None else [])
        self.ego, self.obstacle = ego, obstacle
        self.stop_at_collision = stop_at_collision
        self.max_history_s = max_history_s
        y = []
        for veh, x0 in zip(self.vehicles, [0.0, gap_m]):
            y += [x0, veh.speed0_mps]
        self._y = np.array(y, dtype=float)
        self._stopped = tuple(v.speed0_mps == 0.0 for v in self.vehicles)
        self._t = float(t0_s)
        self.t0_s = float(t0_s)
        self._segments: list[_Segment] = []
        self._starts: list[float] = []
        self.collision: Optional[Collision] = None
        self._ahead = None            # (segment, inputs version, stopped at its end, terminal events)
        self.solver_calls = 0
        self.standstill_s: list[Optional[float]] = [t0_s if s else None for s in self._stopped]

    @property
    def t_s(self) -> float:
        return self._t

    @property
    def ended(self) -> bool:
        return self.collision is not None and self.stop_at_collision

    # -- integration
    def _rhs(self, stopped):
        vehicles = self.vehicles

        def f(t, y):
            dy = np.zeros_like(y)
            for i, veh in enumerate(vehicles):
                if stopped[i]:
                    continue
                v = y[2 * i + 1]
                dy[2 * i] = v
                dy[2 * i + 1] = veh.accel_mps2(t, v)
            return dy
        return f

    def _events(self, stopped):
        evs, kinds = [], []
        for i, _veh in enumerate(self.vehicles):
            if stopped[i]:
                continue
            ev = (lambda t, y, _i=i: y[2 * _i + 1])
            ev.terminal, ev.direction = True, -1
            evs.append(ev)
            kinds.append(("stop", i))
        if self.obstacle is not None and self.collision is None:
            ev = (lambda t, y: y[2] - y[0])
            ev.terminal, ev.direction = True, -1
            evs.append(ev)
            kinds.append(("collision", None))
        return evs, kinds

    def _inputs_version(self) -> tuple:
        """What the look-ahead solution was computed for: the brake commands (they only
        ever get appended) and each pressure source's version (see :meth:`_known_until`)."""
        return tuple((len(v.brake_demand.commands), getattr(v.tyre_pressure_bar_gauge, "version", 0))
                     for v in self.vehicles)

    def _known_until(self, t_s: float) -> float:
        """Until when every input is known from ``t_s`` on. A number or a plain function of
        time is known for ever; a source with ``known_until_s(t)`` (the co-simulation's
        rims, whose future depends on the firmware) only as far as it says."""
        out = math.inf
        for v in self.vehicles:
            src = v.tyre_pressure_bar_gauge
            if v.pressure_model is not None and hasattr(src, "known_until_s"):
                out = min(out, src.known_until_s(t_s))
        return out

    def _solve_ahead(self, t_s: float) -> None:
        """One solver call from now to the next instant the dynamics need: a kink of a
        brake demand, the end of what the inputs are known for (but at least ``t_s``),
        or LOOKAHEAD_S; standstill and contact end it earlier (terminal events)."""
        bps = [b for veh in self.vehicles for b in veh.breakpoints() if b > self._t + 1e-15]
        t_known = max(t_s, min(self._known_until(self._t), self._t + LOOKAHEAD_S))
        t_next = min([t_known] + bps)
        stopped = self._stopped
        evs, kinds = self._events(stopped)
        sol = solve_ivp(self._rhs(stopped), (self._t, t_next), self._y, method="DOP853",
                        rtol=_RTOL, atol=_ATOL, dense_output=True, events=evs)
        self.solver_calls += 1
        if sol.status < 0:
            raise RuntimeError(sol.message)
        t_end = float(sol.t[-1])
        y_end = sol.y[:, -1].copy()
        new_stopped = list(stopped)
        event = None
        if sol.status == 1:                              # a terminal event
            for (kind, i), te in zip(kinds, sol.t_events):
                if len(te) and abs(te[0] - t_end) <= 1e-12 * max(1.0, abs(t_end)):
                    if kind == "stop":
                        new_stopped[i] = True
                        y_end[2 * i + 1] = 0.0
                    event = event or []
                    event.append((kind, i))
        seg = _Segment(self._t, t_end, sol.sol, stopped, y_end)
        self._ahead = (seg, self._inputs_version(), tuple(new_stopped), event)
        self._append(seg)

    def _commit_ahead_end(self) -> Optional[Collision]:
        seg, _version, new_stopped, event = self._ahead
        new_collision = None
        for kind, i in event or ():
            if kind == "stop":
                self.standstill_s[i] = seg.t1
            else:
                # recorded once; without stop_at_collision the vehicles then
                # move on freely (overlapping: no impact model)
                self.collision = new_collision = self._collision_at(seg.t1, seg.y1)
        self._t, self._y, self._stopped = seg.t1, seg.y1, new_stopped
        self._ahead = None
        return new_collision

    def advance_to(self, t_s: float) -> Optional[Collision]:
        """Integrate to ``t_s``; returns the collision if it happened in this call.

        The solution is computed ahead, as far as the inputs are known, and only
        committed up to ``t_s``: the next call costs no solver call unless a brake
        command or a pressure source changed in between (then the look-ahead is cut
        at the present and solved again from there)."""
        if t_s < self._t - 1e-12:
            raise ValueError(f"cannot go back in time ({t_s} < {self._t})")
        new_collision = None
        while self._t < t_s and not self.ended:
            if self._ahead is not None and self._ahead[1] != self._inputs_version():
                seg = self._ahead[0]            # inputs changed: keep the solution up to now
                seg.t1, seg.y1 = self._t, self._y
                self._ahead = None
            if self._ahead is None:
                self._solve_ahead(t_s)
            seg = self._ahead[0]
            if t_s >= seg.t1:
                new_collision = self._commit_ahead_end() or new_collision
            else:
                self._t, self._y = float(t_s), np.asarray(seg.sol(t_s), dtype=float)
        return new_collision

    def step(self, dt_s: float) -> Optional[Collision]:
        return self.advance_to(self._t + dt_s)

    def run_until_standstill(self, t_max_s: float = 120.0) -> float:
        """Advance until the ego stands still (or collides, or t_max_s); returns that time.
        The scene is then at the end of the integration chunk in which this happened."""
        while not self._stopped[0] and not self.ended and self._t < t_max_s:
            self.advance_to(min(t_max_s, self._t + 10.0))
        if self.standstill_s[0] is not None:
            return self.standstill_s[0]
        return self.collision.t_s if self.collision is not None else self._t

    def _append(self, seg: _Segment) -> None:
        if seg.t1 <= seg.t0 and self._segments:
            return
        self._segments.append(seg)
        self._starts.append(seg.t0)
        if self.max_history_s < math.inf:
            while self._segments and self._segments[0].t1 < self._t - self.max_history_s:
                self._segments.pop(0)
                self._starts.pop(0)

    def _collision_at(self, t, y) -> Collision:
        v_e, v_o = y[1], y[3]
        return Collision(t_s=t, closing_speed_mps=v_e - v_o, ego_speed_mps=v_e, obstacle_speed_mps=v_o)

    # -- queries
    def state_at(self, t_s: Optional[float] = None) -> SceneState:
        """Position, speed and acceleration of each vehicle at ``t_s`` (default: now)."""
        if t_s is None:
            t_s = self._t
        if t_s > self._t + 1e-12 or (t_s < self.t0_s - 1e-12):
            raise ValueError(f"t_s = {t_s} outside the simulated interval [{self.t0_s}, {self._t}]")
        if not self._segments or t_s >= self._t:
            y, stopped, t = self._y, self._stopped, self._t
        else:
            k = max(0, bisect.bisect_right(self._starts, t_s) - 1)
            seg = self._segments[k]
            if t_s < seg.t0 - 1e-12:
                raise ValueError("t_s lies before the kept history")
            y, stopped, t = seg.sol(t_s), seg.stopped, t_s
        states = []
        for i, veh in enumerate(self.vehicles):
            v = float(y[2 * i + 1])
            still = stopped[i] or v <= 0.0
            a = 0.0 if still else veh.accel_mps2(t, v)
            states.append(VehicleState(t, float(y[2 * i]), max(v, 0.0), a, still))
        return SceneState(t, states[0], states[1] if len(states) > 1 else None)


# --------------------------------------------------------------------------- closed forms
def stopping_distance_closed_form_m(speed_mps: float, decel_mps2: float, ramp_s: float = 0.0,
                                    dead_s: float = 0.0) -> float:
    """Distance from the brake command to standstill for a linear build-up 0 -> a over
    ``ramp_s`` after ``dead_s``, without resistances: v0*t_d + v0*tau/2 + v0^2/(2a) - a*tau^2/24
    (if the car is still moving at the end of the ramp; else v0*t_d + the ramp-only stop)."""
    v0, a, tau = speed_mps, decel_mps2, ramp_s
    if tau > 0 and v0 <= a * tau / 2:       # stops during the ramp: v0 = a t^2/(2 tau)
        t_stop = math.sqrt(2 * v0 * tau / a)
        return v0 * dead_s + v0 * t_stop - a * t_stop ** 3 / (6 * tau)
    return v0 * dead_s + v0 * tau / 2 + v0 * v0 / (2 * a) - a * tau * tau / 24


def simulated_stopping_distance_m(speed_kmh: float, mu: float, params: VehicleParams = COMPACT_CAR,
                                  ramp_s: float = 0.0, dead_s: float = 0.0) -> float:
    """Full (ABS) braking from ``speed_kmh`` with the plant model: distance to standstill."""
    ego = Vehicle(speed_kmh, params=params, mu=mu)
    ego.brake_full(0.0, ramp_s=ramp_s, dead_s=dead_s)
    scene = Scene(ego)
    scene.run_until_standstill()
    return scene.state_at().ego.position_m


# --------------------------------------------------------------------------- braking-test fit
@dataclass(frozen=True)
class BrakingRun:
    table: str
    car: str
    tyre: str
    pressure_bar_gauge: float
    run: int
    distance_m: float


def load_braking_tests(path: Path = BRAKING_TESTS_CSV) -> list[BrakingRun]:
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            if r["quantity"] != "braking_distance_m":
                continue
            out.append(BrakingRun(r["table"], r["car"], r["tyre"], float(r["pressure_bar_gauge"]),
                                  int(r["run"]), float(r["value"])))
    return out


#: the braking tests of Tables 5.2-5.4 start at 100 km/h (seed 5.2)
ABS_TEST_SPEED_KMH = 100.0
#: brake build-up assumed for the test drivers' emergency stops, s (not given by the seed;
#: the middle of the 150-300 ms of scenarios.md); its effect on k is tested in docs/plant.md
ABS_TEST_RAMP_S = 0.2


@dataclass
class GroupFit:
    table: str
    car: str
    tyre: str
    mu_ref: float                 # at p_ref, from the common-k fit
    k_per_bar: float              # this group's own slope
    k_se_per_bar: float
    measured_mean_m: dict         # pressure -> mean distance
    measured_sd_m: dict           # pressure -> run-to-run sd
    n_runs: dict
    model_m: dict = field(default_factory=dict)   # pressure -> modelled distance (common k)
    model_u_m: dict = field(default_factory=dict)  # pressure -> standard uncertainty of the comparison


@dataclass
class BrakingTestFit:
    """Result of :func:`fit_braking_tests`. See docs/plant.md for the meaning."""
    k_fixed_per_bar: float        # pooled common slope (curve_fit), SE from the run-to-run spread
    k_fixed_se_per_bar: float
    k_re_per_bar: float           # mean of the six group slopes (random effect)
    k_re_se_per_bar: float
    k_re_ci95_per_bar: tuple
    k_between_sd_per_bar: float   # between-group sd of the slope (tau, method of moments)
    heterogeneity_q: float
    heterogeneity_p: float
    groups: list
    ramp_s: float
    no_abs_slope_m_per_bar: float      # Table 5.1: linear trend of distance with pressure
    no_abs_slope_se_m_per_bar: float
    no_abs_slope_p: float
    no_abs_anova_p: float

    @property
    def model(self) -> PressureFrictionModel:
        return PressureFrictionModel(self.k_re_per_bar, self.k_re_se_per_bar)


def _mu_from_distance(d_m, speed_kmh, ramp_s, params):
    """Invert the plant's full-braking stopping distance for mu (vectorised via a spline)."""
    grid = np.linspace(0.5, 1.5, 41)
    dist = np.array([simulated_stopping_distance_m(speed_kmh, m, params, ramp_s) for m in grid])
    # distance falls with mu: interpolate mu(d) on log scales (smooth, monotone)
    from scipy.interpolate import CubicSpline
    spline = CubicSpline(np.log(dist[::-1]), np.log(grid[::-1]))
    d_of_mu = CubicSpline(np.log(grid), np.log(dist))
    mu = np.exp(spline(np.log(np.asarray(d_m, dtype=float))))
    return mu, (lambda m: float(np.exp(d_of_mu(np.log(m)))))


@functools.lru_cache(maxsize=8)
def fit_braking_tests(ramp_s: float = ABS_TEST_RAMP_S, params: VehicleParams = COMPACT_CAR,
                      path: Path = BRAKING_TESTS_CSV) -> BrakingTestFit:
    """Fit mu(p) = mu_g * exp(-k (p - 2.2)) to Tables 5.2-5.4 (ABS, 100 km/h).

    Each run's distance is turned into the mu the plant model needs to stop in that
    distance (full braking, build-up ``ramp_s``, resistances of ``params``); then
    ln mu = a_g - k (p - 2.2) is fitted with one intercept per car/tyre group and a common
    k (scipy.optimize.curve_fit; SE from the residual, i.e. run-to-run, spread). Because the
    six groups' own slopes disagree more than their SEs allow (Cochran's Q), the
    recommended k is the mean of the group slopes with the SE from their spread
    (random effect). Table 5.1 (no ABS) gets a linear trend test and a one-way ANOVA.
    """
    from scipy import optimize, stats        # here: scipy.stats alone costs ~0.5 s to import
    runs = load_braking_tests(path)
    abs_runs = [r for r in runs if r.table in ("5.2", "5.3", "5.4")]
    mu_runs, d_of_mu = _mu_from_distance([r.distance_m for r in abs_runs], ABS_TEST_SPEED_KMH, ramp_s, params)
    keys = sorted({(r.table, r.car, r.tyre) for r in abs_runs})
    gidx = np.array([keys.index((r.table, r.car, r.tyre)) for r in abs_runs])
    dp = np.array([r.pressure_bar_gauge - P_REF_BAR_GAUGE for r in abs_runs])
    y = np.log(mu_runs)

    def model(X, k, *a):
        g, d = X
        return np.asarray(a)[g.astype(int)] - k * d

    p0 = [0.03] + [float(np.mean(y[gidx == i])) for i in range(len(keys))]
    popt, pcov = optimize.curve_fit(model, np.vstack([gidx, dp]), y, p0=p0)
    k_fixed, k_fixed_se = float(popt[0]), float(math.sqrt(pcov[0, 0]))

    groups, ks, kses = [], [], []
    for i, (table, car, tyre) in enumerate(keys):
        sel = gidx == i
        pressures = sorted({r.pressure_bar_gauge for r, s in zip(abs_runs, sel) if s})
        by_p = {p: np.array([r.distance_m for r, s in zip(abs_runs, sel) if s and r.pressure_bar_gauge == p])
                for p in pressures}
        lmu = {p: y[sel & np.isclose(dp + P_REF_BAR_GAUGE, p)] for p in pressures}
        lo, hi = pressures[0], pressures[-1]
        k_g = (lmu[lo].mean() - lmu[hi].mean()) / (hi - lo)
        k_g_se = math.sqrt(lmu[lo].var(ddof=1) / len(lmu[lo]) + lmu[hi].var(ddof=1) / len(lmu[hi])) / (hi - lo)
        ks.append(k_g)
        kses.append(k_g_se)
        groups.append(GroupFit(table, car, tyre, mu_ref=float(math.exp(popt[1 + i])), k_per_bar=k_g,
                               k_se_per_bar=k_g_se,
                               measured_mean_m={p: float(v.mean()) for p, v in by_p.items()},
                               measured_sd_m={p: float(v.std(ddof=1)) for p, v in by_p.items()},
                               n_runs={p: len(v) for p, v in by_p.items()}))
    ks, kses = np.array(ks), np.array(kses)
    w = 1.0 / kses ** 2
    k_w = float((w * ks).sum() / w.sum())
    q = float((w * (ks - k_w) ** 2).sum())
    dof = len(ks) - 1
    q_p = float(stats.chi2.sf(q, dof))
    tau2 = max(0.0, float(ks.var(ddof=1) - np.mean(kses ** 2)))
    k_re = float(ks.mean())
    k_re_se = float(ks.std(ddof=1) / math.sqrt(len(ks)))
    t95 = float(stats.t.ppf(0.975, dof))
    ci = (k_re - t95 * k_re_se, k_re + t95 * k_re_se)

    # modelled distances with the recommended (random-effect) k; mu_ref per group is
    # re-centred so that the group's mean ln mu is kept (the intercept of a common-k fit).
    for i, g in enumerate(groups):
        sel = gidx == i
        a_g = float(np.mean(y[sel] + k_re * dp[sel]))
        g.mu_ref = math.exp(a_g)
        for p in g.measured_mean_m:
            mu_p = g.mu_ref * math.exp(-k_re * (p - P_REF_BAR_GAUGE))
            d_model = d_of_mu(mu_p)
            g.model_m[p] = d_model
            # comparison uncertainty: SE of the measured mean, plus the spread of the true
            # group slope around k_re (tau) acting over half the pressure span
            half_span = (max(g.measured_mean_m) - min(g.measured_mean_m)) / 2
            u_mean = g.measured_sd_m[p] / math.sqrt(g.n_runs[p])
            u_slope = d_model * math.sqrt(tau2 + k_re_se ** 2) * half_span
            g.model_u_m[p] = math.hypot(u_mean, u_slope)

    t51 = [r for r in runs if r.table == "5.1"]
    p51 = np.array([r.pressure_bar_gauge for r in t51])
    d51 = np.array([r.distance_m for r in t51])
    lr = stats.linregress(p51, d51)
    anova = stats.f_oneway(*[d51[p51 == p] for p in np.unique(p51)])

    return BrakingTestFit(k_fixed_per_bar=k_fixed, k_fixed_se_per_bar=k_fixed_se, k_re_per_bar=k_re,
                          k_re_se_per_bar=k_re_se, k_re_ci95_per_bar=ci,
                          k_between_sd_per_bar=math.sqrt(tau2), heterogeneity_q=q, heterogeneity_p=q_p,
                          groups=groups, ramp_s=ramp_s, no_abs_slope_m_per_bar=float(lr.slope),
                          no_abs_slope_se_m_per_bar=float(lr.stderr), no_abs_slope_p=float(lr.pvalue),
                          no_abs_anova_p=float(anova.pvalue))


#: the fit's result, written by ``python -m plant.report`` (``write_pressure_fit``) so
#: that a run does not refit (about 1 s); a test checks it against a fresh fit
PRESSURE_FIT_JSON = Path(__file__).resolve().parent / "data" / "pressure_friction_fit.json"


def _fit_inputs_key() -> str:
    """What the stored fit depends on: the data, the build-up and the car."""
    import hashlib
    h = hashlib.sha256(BRAKING_TESTS_CSV.read_bytes())
    h.update(repr((ABS_TEST_RAMP_S, COMPACT_CAR, _RTOL, _ATOL)).encode())
    return h.hexdigest()


def write_pressure_fit(path: Path = PRESSURE_FIT_JSON) -> dict:
    import json
    fit = fit_braking_tests()
    data = {"inputs_sha256": _fit_inputs_key(), "k_per_bar": fit.k_re_per_bar, "k_se_per_bar": fit.k_re_se_per_bar,
            "p_ref_bar_gauge": P_REF_BAR_GAUGE,
            "about": "plant.vehicle.fit_braking_tests(): random-effect k of mu(p) = mu_g exp(-k (p - 2.2)), "
                     "seed Tables 5.2-5.4; regenerate with python -m plant.report"}
    path.write_text(json.dumps(data, indent=1) + "\n")
    return data


@functools.lru_cache(maxsize=1)
def fitted_pressure_model() -> PressureFrictionModel:
    """The pressure-friction model with k from the braking tests (random-effect estimate):
    from PRESSURE_FIT_JSON when it was made from the same inputs, else fitted now (with a
    warning naming the stale file)."""
    import json
    import warnings
    try:
        data = json.loads(PRESSURE_FIT_JSON.read_text())
        if data.get("inputs_sha256") == _fit_inputs_key():
            return PressureFrictionModel(data["k_per_bar"], data["k_se_per_bar"], data["p_ref_bar_gauge"])
        reason = "made from other inputs"
    except (OSError, ValueError, KeyError) as exc:
        reason = f"unreadable ({exc})"
    warnings.warn(f"{PRESSURE_FIT_JSON}: {reason}; fitting the braking tests now "
                  "(python -m plant.report rewrites it)", stacklevel=2)
    return fit_braking_tests().model
