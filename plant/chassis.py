"""The ego car on four wheels: per-wheel tyre pressure, load, rotation, mu-slip and ABS
(plant.wheel), and a single-track yaw model driven by the left/right difference of the
braking forces. docs/plant.md, section "Wheels, ABS and yaw".

* Normal loads: static axle split from the centre of gravity (l_f, l_r of the wheelbase L)
  plus the longitudinal load transfer m a_x h / L (seed 2.2, Eq. 2.8-2.11), half per wheel
  (no roll); a_x is the previous step's deceleration.
* Each wheel: plant.wheel.wheel_step with its own curve mu_road,side / 1.1 * f(p_i) * mu_seed(s)
  (f the fitted pressure-friction factor, p_i its rim's tyre pressure) and its own ABS.
  The driver's brake demand a_dem(t) (plant.vehicle.BrakeDemand) asks each wheel for the
  torque a_dem m R share (share: the brake balance, half per wheel); ABS takes torque away.
* Body: m dv/dt = -Sum F_x - F_air - F_roll (before the first brake command the speed is
  held, as in plant.vehicle).
* Yaw, linear single-track model (steering straight, delta = 0) with the yaw moment of the
  braking forces M_z = (b/2) (F_left - F_right) (more braking on the left turns the car to
  the left: positive yaw rate, z up):
      m v (beta' + r) = F_yf + F_yr,  I_z r' = l_f F_yf - l_r F_yr + M_z,
      F_yf = -C_f (beta + l_f r / v),  F_yr = -C_r (beta - l_r r / v);
  implicit Euler (the lateral modes are stiff at low speed); below LATERAL_SPEED_MIN_MPS
  the model stops (its 1/v terms) and beta, r are set to 0. Lateral offset y' = v (psi + beta).
Fixed step DT_S from the first brake command on; a constant-speed stretch before it is one
closed-form segment. Positions between steps: cubic Hermite on (x, v).
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Callable, Optional

from plant.vehicle import (AIR_DENSITY_KGPM3, COMPACT_CAR, G_MPS2, KMH, BrakeDemand, BrakeCommand, Collision,
                           PressureFrictionModel, SceneState, Vehicle, VehicleParams, VehicleState)
from plant.wheel import (AbsController, SEED_ABS_DELTA_NM, SEED_ABS_PERIOD_S, SEED_ABS_SLIP_TARGET, SEED_MU_SLIP,
                         SEED_WHEEL_INERTIA_KGM2, WHEEL_RADIUS_M, MuSlipCurve, wheel_step)

WHEELS = ("FL", "FR", "RL", "RR")
#: integration step of the wheel model, s (the ABS period 30 ms is 60 steps; halving it
#: changes the seed's 27 -> 10 m/s time by < 0.5 %, tests/test_plant_wheel.py)
DT_S = 0.0005
#: below this speed the single-track model stops (beta and r set to 0), m/s
LATERAL_SPEED_MIN_MPS = 1.0


@dataclass(frozen=True)
class ChassisParams:
    """A compact car (VW Golf VII class, as plant.vehicle.COMPACT_CAR).

    Wheelbase 2.637 m and track 1.549 / 1.520 m (VW data, Golf VII 2012; the mean is used);
    static front axle load 61 % (front engine, front drive: typical of the class); centre of
    gravity height 0.55 m (typical for a compact car, not published by VW); yaw inertia
    I_z = m l_f l_r (the common estimate with a dynamic index of 1); axle cornering
    stiffnesses 100 / 120 kN/rad front/rear (a typical understeering passenger car); brake
    balance 70 % front; wheel: the seed's I = 0.4 kg m^2 and R = 0.30 m (plant.wheel)."""
    body: VehicleParams = COMPACT_CAR
    wheelbase_m: float = 2.637
    track_m: float = 1.535
    front_load_share: float = 0.61
    cg_height_m: float = 0.55
    yaw_inertia_kgm2: Optional[float] = None          # None: m l_f l_r
    cornering_front_n_per_rad: float = 100e3
    cornering_rear_n_per_rad: float = 120e3
    brake_balance_front: float = 0.70
    wheel_inertia_kgm2: float = SEED_WHEEL_INERTIA_KGM2
    wheel_radius_m: float = WHEEL_RADIUS_M

    @property
    def l_f(self) -> float:
        """CG to front axle, m."""
        return self.wheelbase_m * (1.0 - self.front_load_share)

    @property
    def l_r(self) -> float:
        return self.wheelbase_m * self.front_load_share

    @property
    def i_z(self) -> float:
        return self.yaw_inertia_kgm2 if self.yaw_inertia_kgm2 is not None else \
            self.body.mass_kg * self.l_f * self.l_r


@dataclass
class AbsParams:
    algorithm: str = "threshold"
    delta_nm: float = SEED_ABS_DELTA_NM
    period_s: float = SEED_ABS_PERIOD_S
    slip_target: float = SEED_ABS_SLIP_TARGET


PressureFn = Callable[[float], float]


class WheeledVehicle:
    """The ego car with four wheels. ``mu`` is the road's peak friction (both sides unless
    ``mu_left``/``mu_right``); ``tyre_pressure`` maps a wheel name to a number or a function
    of t (bar gauge), ``pressure_model`` scales each wheel's curve with its pressure."""

    def __init__(self, speed_kmh: float, params: ChassisParams = ChassisParams(), mu: float = 1.0,
                 mu_left: Optional[float] = None, mu_right: Optional[float] = None,
                 pressure_model: Optional[PressureFrictionModel] = None,
                 tyre_pressure: Optional[dict] = None, abs_params: AbsParams = AbsParams(),
                 curve: MuSlipCurve = SEED_MU_SLIP, name: str = "ego"):
        self.params, self.name = params, name
        self.speed0_mps = speed_kmh * KMH
        self.brake_demand = BrakeDemand()
        self.pressure_model = pressure_model
        self.tyre_pressure = tyre_pressure or {w: 2.2 for w in WHEELS}
        self.abs_params = abs_params
        self.curve = curve
        self.mu_side = {"L": mu if mu_left is None else mu_left, "R": mu if mu_right is None else mu_right}
        self.hold_speed = True
        self._factor_cache: dict = {}

    def brake(self, t_s: float, decel_mps2: float, ramp_s: float = 0.0, dead_s: float = 0.0) -> None:
        self.brake_demand.add(BrakeCommand(t_s, decel_mps2, ramp_s, dead_s))

    def pressure_bar(self, w: str, t: float) -> float:
        p = self.tyre_pressure[w]
        return p(t) if callable(p) else p

    def friction_factor(self, w: str, t: float) -> float:
        """This wheel's curve relative to the seed's (peak 1.1): road side and tyre pressure.
        A source that says it is ``steady`` (a rim not venting) is read once per version."""
        f = self.mu_side[w[1]] / SEED_MU_SLIP.peak_mu
        if self.pressure_model is None:
            return f
        src = self.tyre_pressure[w]
        if not callable(src):
            return f * self.pressure_model.factor(src)
        key = getattr(src, "version", None)
        cached = self._factor_cache.get(w)
        if cached is not None and key is not None and cached[0] == key and getattr(src, "steady", False):
            return cached[1]
        val = f * self.pressure_model.factor(src(t))
        self._factor_cache[w] = (key, val)
        return val

    def wheel_curve(self, w: str, t: float) -> MuSlipCurve:
        return self.curve.scaled(self.friction_factor(w, t))

    def friction_limit_mps2(self, t_s: float, v_mps: float = 0.0) -> float:
        """The deceleration the road could give at the curve's peak on every wheel."""
        return sum(self.wheel_curve(w, t_s).peak_mu for w in WHEELS) / 4 * G_MPS2


@dataclass
class WheelTrace:
    slip: list = field(default_factory=list)
    mu: list = field(default_factory=list)          # F_x / N
    torque_nm: list = field(default_factory=list)
    load_n: list = field(default_factory=list)


class WheeledScene:
    """The four-wheel ego and the obstacle (plant.vehicle.Vehicle, kinematic) with the
    interface of plant.vehicle.Scene: advance_to, step, state_at, collision, ended."""

    def __init__(self, ego: WheeledVehicle, obstacle: Optional[Vehicle] = None, gap_m: Optional[float] = None,
                 t0_s: float = 0.0, stop_at_collision: bool = True, dt_s: float = DT_S):
        if (obstacle is None) != (gap_m is None):
            raise ValueError("an obstacle needs a gap and a gap needs an obstacle")
        self.ego, self.obstacle, self.stop_at_collision, self.dt = ego, obstacle, stop_at_collision, dt_s
        self.vehicles = [ego] + ([obstacle] if obstacle is not None else [])
        self.t0_s = float(t0_s)
        self._t_req = self.t0_s
        p = ego.params
        self.abs = {w: AbsController(ego.abs_params.algorithm, ego.abs_params.delta_nm, ego.abs_params.period_s,
                                     ego.abs_params.slip_target) for w in WHEELS}
        r = p.wheel_radius_m
        v0 = ego.speed0_mps
        self._w = {w: v0 / r for w in WHEELS}
        self._s = {w: 0.0 for w in WHEELS}
        self._fx = {w: 0.0 for w in WHEELS}
        self._mb = {w: 0.0 for w in WHEELS}
        self._beta = self._r = self._psi = self._y = 0.0
        self._a_dec = 0.0
        self._curve_f: dict = {}
        self._curves: dict = {}
        self._abs_next = None
        self._stopped = [v0 == 0.0, obstacle is not None and obstacle.speed0_mps == 0.0]
        # history, one entry per step end (the first at t0)
        self.t = [self.t0_s]
        self.x = [0.0]
        self.v = [v0]
        self.a = [0.0]
        self.xo = [gap_m if gap_m is not None else math.nan]
        self.vo = [obstacle.speed0_mps if obstacle is not None else math.nan]
        self.ao = [0.0]
        self.yaw_rate = [0.0]
        self.lateral_m = [0.0]
        self.wheels = {w: WheelTrace([0.0], [0.0], [0.0], [0.0]) for w in WHEELS}
        self.collision: Optional[Collision] = None
        self.standstill_s: list = [self.t0_s if v0 == 0.0 else None,
                                   self.t0_s if self._stopped[1] else None]
        self.steps = 0

    # -- the interface of plant.vehicle.Scene
    @property
    def t_s(self) -> float:
        return self._t_req

    @property
    def ended(self) -> bool:
        return self.collision is not None and self.stop_at_collision

    def step(self, dt_s: float):
        return self.advance_to(self._t_req + dt_s)

    def advance_to(self, t_s: float) -> Optional[Collision]:
        if t_s < self._t_req - 1e-12:
            raise ValueError(f"cannot go back in time ({t_s} < {self._t_req})")
        had = self.collision
        while self.t[-1] < t_s - 1e-12 and not self.ended:
            self._one_step(t_s)
        self._t_req = min(t_s, self.t[-1]) if self.ended else t_s
        return self.collision if self.collision is not had else None

    # -- stepping
    def _cruising(self, t: float) -> bool:
        """No wheel dynamics to integrate: before the first brake command, or standing."""
        return self._stopped[0] or t < self.ego.brake_demand.first_command_s

    def _obstacle_step(self, t0: float, h: float) -> tuple[float, float, float]:
        xo, vo = self.xo[-1], self.vo[-1]
        if self.obstacle is None:
            return math.nan, math.nan, 0.0
        if self._stopped[1]:
            return xo, 0.0, 0.0
        a = self.obstacle.accel_mps2(t0 + h / 2, vo)      # piecewise constant: exact per step
        v1 = vo + a * h
        if v1 <= 0.0 and a < 0:
            self._stopped[1] = True
            self.standstill_s[1] = t0 - vo / a
            return xo - vo * vo / (2 * a), 0.0, 0.0
        return xo + vo * h + a * h * h / 2, v1, a

    def _one_step(self, t_goal: float) -> None:
        ego, p = self.ego, self.ego.params
        t0 = self.t[-1]
        if self._cruising(t0):
            # constant speed (or standing) up to the first brake command, the obstacle's
            # next kink or the goal: closed form
            t1 = max(t_goal, t0 + self.dt)
            if not self._stopped[0]:
                t1 = min(t1, ego.brake_demand.first_command_s)
            if self.obstacle is not None and not self._stopped[1]:
                t1 = min([t1] + [b for b in self.obstacle.breakpoints() if b > t0 + 1e-12])
                if self.obstacle.accel_mps2(t0 + 1e-9, self.vo[-1]) < 0:
                    t1 = min(t1, t0 + self.dt)          # braking: its standstill inside a step
            h = t1 - t0
            x1, v1, a1 = self.x[-1] + self.v[-1] * h, self.v[-1], 0.0
            if not self._stopped[0]:
                self._abs_next = ego.brake_demand.first_command_s
        else:
            h = self.dt
            t1 = t0 + h
            x1, v1, a1 = self._ego_step(t0, h)
        xo, vo, ao = self._obstacle_step(t0, h)
        self._record(t1, x1, v1, a1, xo, vo, ao)
        self.steps += 1
        if self.obstacle is not None and self.collision is None and xo - x1 <= 0.0:
            self._locate_collision()

    def _ego_step(self, t0: float, h: float) -> tuple[float, float, float]:
        ego, p = self.ego, self.ego.params
        v = self.v[-1]
        if self._stopped[0]:
            return self.x[-1], 0.0, 0.0
        m, g, r = p.body.mass_kg, G_MPS2, p.wheel_radius_m
        t_mid = t0 + h
        a_dem = ego.brake_demand.value(t_mid)
        if self._abs_next is None:
            self._abs_next = ego.brake_demand.first_command_s
        abs_now = t0 >= self._abs_next - 1e-12
        if abs_now:
            self._abs_next += ego.abs_params.period_s
        transfer = m * self._a_dec * p.cg_height_m / p.wheelbase_m
        n_axle = {"F": m * g * p.front_load_share + transfer, "R": m * g * (1 - p.front_load_share) - transfer}
        share = {"F": p.brake_balance_front / 2, "R": (1 - p.brake_balance_front) / 2}
        f_total, f_side = 0.0, {"L": 0.0, "R": 0.0}
        for w in WHEELS:
            n = max(0.0, n_axle[w[0]] / 2)
            request = a_dem * m * r * share[w[0]]
            if abs_now:
                self._mb[w] = self.abs[w].update(t0, self._s[w], self._fx[w], request)
            mb = min(self._mb[w], request)
            f = ego.friction_factor(w, t_mid)
            if f != self._curve_f.get(w):
                self._curve_f[w], self._curves[w] = f, ego.curve.scaled(f)
            om, s, fx = wheel_step(self._w[w], v, n, mb, h, self._curves[w], p.wheel_inertia_kgm2, r)
            self._w[w], self._s[w], self._fx[w] = om, s, fx
            tr = self.wheels[w]
            tr.slip.append(s)
            tr.mu.append(fx / n if n > 0 else 0.0)
            tr.torque_nm.append(mb)
            tr.load_n.append(n)
            f_total += fx
            f_side[w[1]] += fx
        body = p.body
        f_res = 0.0
        if body.resistances:
            f_res = 0.5 * body.air_density_kgpm3 * body.drag_area_m2 * v * v + body.rolling_resistance * m * g
        a = -(f_total + f_res) / m
        v1 = v + a * h
        if v1 <= 0.0:
            self._stopped[0] = True
            tau = v / -a if a < 0 else h
            self.standstill_s[0] = t0 + tau
            x1 = self.x[-1] + v * tau / 2
            v1, a = 0.0, 0.0
            self._beta = self._r = 0.0
        else:
            x1 = self.x[-1] + (v + v1) / 2 * h
        self._a_dec = -a
        self._lateral(v1, h, p.track_m / 2 * (f_side["L"] - f_side["R"]))
        return x1, v1, a

    def _lateral(self, v: float, h: float, m_z: float) -> None:
        p = self.ego.params
        if v < LATERAL_SPEED_MIN_MPS:
            self._beta = self._r = 0.0
            return
        m, cf, cr, lf, lr, iz = p.body.mass_kg, p.cornering_front_n_per_rad, p.cornering_rear_n_per_rad, \
            p.l_f, p.l_r, p.i_z
        a11 = -(cf + cr) / (m * v)
        a12 = (cr * lr - cf * lf) / (m * v * v) - 1.0
        a21 = (cr * lr - cf * lf) / iz
        a22 = -(cf * lf * lf + cr * lr * lr) / (iz * v)
        # implicit Euler: (1 - h A) x1 = x0 + h b, b = (0, M_z / I_z)
        b1, b2 = self._beta, self._r + h * m_z / iz
        m11, m12, m21, m22 = 1 - h * a11, -h * a12, -h * a21, 1 - h * a22
        det = m11 * m22 - m12 * m21
        self._beta = (b1 * m22 - m12 * b2) / det
        self._r = (m11 * b2 - m21 * b1) / det
        self._psi += self._r * h
        self._y += v * (self._psi + self._beta) * h

    def _record(self, t1, x1, v1, a1, xo, vo, ao) -> None:
        self.t.append(t1)
        self.x.append(x1)
        self.v.append(v1)
        self.a.append(a1)
        self.xo.append(xo)
        self.vo.append(vo)
        self.ao.append(ao)
        self.yaw_rate.append(self._r)
        self.lateral_m.append(self._y)
        if len(self.wheels["FL"].slip) < len(self.t):
            for tr in self.wheels.values():        # a cruising stretch: free rolling
                tr.slip.append(0.0)
                tr.mu.append(0.0)
                tr.torque_nm.append(0.0)
                tr.load_n.append(tr.load_n[-1])

    # -- queries
    def _hermite(self, k: int, t: float, xs, vs) -> float:
        t0, t1 = self.t[k], self.t[k + 1]
        h = t1 - t0
        if h <= 0:
            return xs[k]
        u = (t - t0) / h
        h00, h10, h01, h11 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u, -2 * u ** 3 + 3 * u ** 2, u ** 3 - u ** 2
        return h00 * xs[k] + h10 * h * vs[k] + h01 * xs[k + 1] + h11 * h * vs[k + 1]

    def _locate_collision(self) -> None:
        k = len(self.t) - 2

        def gap(t):
            return self._hermite(k, t, self.xo, self.vo) - self._hermite(k, t, self.x, self.v)
        lo, hi = self.t[k], self.t[k + 1]
        if gap(lo) <= 0:
            return
        for _ in range(60):
            mid = (lo + hi) / 2
            if gap(mid) > 0:
                lo = mid
            else:
                hi = mid
        tc = hi
        u = (tc - self.t[k]) / (self.t[k + 1] - self.t[k])
        ve = self.v[k] + u * (self.v[k + 1] - self.v[k])
        vo = self.vo[k] + u * (self.vo[k + 1] - self.vo[k])
        self.collision = Collision(t_s=tc, closing_speed_mps=ve - vo, ego_speed_mps=ve, obstacle_speed_mps=vo)
        if self.stop_at_collision:
            xe = self._hermite(k, tc, self.x, self.v)
            self.t[-1], self.x[-1], self.v[-1] = tc, xe, ve
            self.xo[-1], self.vo[-1] = xe, vo

    def index_at(self, t_s: float) -> int:
        return max(0, min(len(self.t) - 2, bisect.bisect_right(self.t, t_s) - 1))

    def state_at(self, t_s: Optional[float] = None) -> SceneState:
        t_s = self._t_req if t_s is None else t_s
        if t_s > self.t[-1] + 1e-9 or t_s < self.t0_s - 1e-12:
            raise ValueError(f"t_s = {t_s} outside the simulated interval [{self.t0_s}, {self.t[-1]}]")
        t_s = min(t_s, self.t[-1])      # the step grid's rounding (sums of dt) may end a hair early
        if len(self.t) == 1:
            k, u = 0, 0.0
            xe, xo = self.x[0], self.xo[0]
        else:
            k = self.index_at(t_s)
            xe, xo = self._hermite(k, t_s, self.x, self.v), self._hermite(k, t_s, self.xo, self.vo)
            u = (t_s - self.t[k]) / (self.t[k + 1] - self.t[k]) if self.t[k + 1] > self.t[k] else 1.0
        j = min(k + 1, len(self.t) - 1)
        ve = self.v[k] + u * (self.v[j] - self.v[k])
        vo = self.vo[k] + u * (self.vo[j] - self.vo[k])
        ego = VehicleState(t_s, xe, max(ve, 0.0), self.a[j], ve <= 0.0)
        obs = None if self.obstacle is None else VehicleState(t_s, xo, max(vo, 0.0), self.ao[j], vo <= 0.0)
        return SceneState(t_s, ego, obs)

    # -- what the report needs
    def abs_active(self, t_s: float) -> bool:
        return any(c.active for c in self.abs.values()) and self.ego.brake_demand.value(t_s) > 0

    def summary(self) -> dict:
        """Peak yaw rate, lateral offset at the end, ABS cycles per wheel."""
        k = len(self.t) - 1
        peak = max(self.yaw_rate, key=abs)
        return {"peak_yaw_rate_deg_s": round(math.degrees(peak), 5),
                "lateral_offset_m": round(self.lateral_m[k], 5),
                "abs_cycles": {w: self.abs[w].cycles for w in WHEELS},
                "abs_algorithm": self.ego.abs_params.algorithm}
