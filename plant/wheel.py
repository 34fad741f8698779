"""One braked wheel: the mu-slip curve, the wheel's rotation (seed Eq. 8.3 / 8.4) and the
seed's two ABS control algorithms (seed Chapter 8, Eq. 8.1 / 8.2). docs/plant.md, section
"Wheels and ABS".

* mu-slip: Burckhardt's form mu(s) = c1 (1 - exp(-c2 s)) - c3 s (odd in s), fitted to the
  seed's Fig. 8.1: peak mu_max = 1.1 at s* = 0.07, and the locked-wheel value at the ratio
  of Burckhardt's dry-asphalt set (0.76 / 1.17 of the peak). A road's peak friction and the
  tyre pressure (plant.vehicle.PressureFrictionModel) scale the whole curve.
* Rotation: I dw/dt = R F_x - M_B with F_x = mu(s) N and the slip s = (v - R w)/v (braking
  positive); a rigid tyre (the seed: "tyre inertia effects" neglected) and a rolling radius R.
  The slip is stiff (time constant R^2 N mu'(0)/(I v) ~ 0.4 ms at 27 m/s, less at lower
  speed): one step is implicit Euler in w, solved by Newton's method, stable at any step.
* ABS (seed Chapter 8): the brake torque changes by +-dM at t_n = n dt only.
  (a) ``threshold``: increase while s(t_n) < s*, else decrease;
  (b) ``gradient``: F_x rose while s fell, or F_x fell while s rose (Eq. 8.1 / 8.2) means the
  wheel is beyond the peak: decrease; otherwise increase.
  The torque never exceeds what the driver asks for (ABS only takes torque away).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from plant.vehicle import G_MPS2

#: the seed's Chapter 8 set-up: wheel load (mass) and wheel inertia without the tyre
SEED_WHEEL_MASS_KG = 360.0
SEED_WHEEL_INERTIA_KGM2 = 0.4
#: ABS parameters of the seed's Fig. 8.2: torque step, control period, slip threshold
SEED_ABS_DELTA_NM = 200.0
SEED_ABS_PERIOD_S = 0.03
SEED_ABS_SLIP_TARGET = 0.05
#: rolling radius, m: not given by the seed; 205/55 R16 (the Golf VII's size) has an
#: unloaded radius of 0.316 m, the dynamic rolling radius is a few per cent less
WHEEL_RADIUS_M = 0.30
#: the slip's denominator never falls below this speed, m/s (the usual regularisation:
#: s = (v - R w)/v is undefined at standstill)
SLIP_SPEED_MIN_MPS = 0.5
#: Newton iterations per implicit step (the residual is below 1e-9 N m after 3 at dt 0.5 ms)
NEWTON_ITERATIONS = 4
#: a wheel counts as close to locking while its slip exceeds this (its speed below half
#: the car's): the seed's "the wheel tends to lock about 3 or 4 times per second"
NEAR_LOCK_SLIP = 0.5


@dataclass(frozen=True)
class MuSlipCurve:
    """Burckhardt: mu(s) = c1 (1 - exp(-c2 |s|)) - c3 |s|, with the sign of s."""
    c1: float
    c2: float
    c3: float

    def mu(self, s: float) -> float:
        a = abs(s)
        m = self.c1 * (1.0 - math.exp(-self.c2 * a)) - self.c3 * a
        return m if s >= 0 else -m

    def dmu_ds(self, s: float) -> float:
        return self.c1 * self.c2 * math.exp(-self.c2 * abs(s)) - self.c3

    @property
    def peak_slip(self) -> float:
        return math.log(self.c1 * self.c2 / self.c3) / self.c2

    @property
    def peak_mu(self) -> float:
        return self.mu(self.peak_slip)

    def scaled(self, factor: float) -> "MuSlipCurve":
        return MuSlipCurve(self.c1 * factor, self.c2, self.c3 * factor)


#: peak 1.1 at s* = 0.07 (seed Fig. 8.1), mu(1) = 1.1 * 0.76/1.17 = 0.715 (Burckhardt's
#: dry asphalt c = 1.2801, 23.99, 0.52 has its peak 1.17 and mu(1) = 0.76); solved for
#: c1..c3 by scipy.optimize.fsolve, checked by tests/test_plant_wheel.py
SEED_MU_SLIP = MuSlipCurve(1.134957, 76.06706, 0.4204270)


def wheel_step(omega: float, v: float, n_load: float, m_brake: float, dt: float, curve: MuSlipCurve,
               inertia: float, radius: float) -> tuple[float, float, float]:
    """One implicit-Euler step of I dw/dt = R mu(s) N - M_B; returns (w, s, F_x) at its end.
    A wheel that the torque would turn backwards stands (the brake holds it at w = 0)."""
    vd = v if v > SLIP_SPEED_MIN_MPS else SLIP_SPEED_MIN_MPS
    c1, c2, c3 = curve.c1, curve.c2, curve.c3
    k = inertia / dt
    rn = radius * n_load
    w = omega
    for _ in range(NEWTON_ITERATIONS):
        s = (v - radius * w) / vd
        a = s if s >= 0 else -s
        e = math.exp(-c2 * a)
        mu = c1 * (1.0 - e) - c3 * a
        if s < 0:
            mu = -mu
        f = k * (w - omega) - rn * mu + m_brake
        df = k + rn * (c1 * c2 * e - c3) * radius / vd
        w -= f / df
    if w < 0.0:
        w = 0.0
    s = (v - radius * w) / vd
    return w, s, curve.mu(s) * n_load


class AbsController:
    """The seed's torque-step ABS for one wheel. ``algorithm``: 'threshold' (a) or
    'gradient' (b). :meth:`update` is called at t_n = n * period_s with the wheel's slip
    and longitudinal force and the torque the driver asks for; it returns the torque."""

    def __init__(self, algorithm: str = "threshold", delta_nm: float = SEED_ABS_DELTA_NM,
                 period_s: float = SEED_ABS_PERIOD_S, slip_target: float = SEED_ABS_SLIP_TARGET):
        if algorithm not in ("threshold", "gradient"):
            raise ValueError("ABS algorithm is 'threshold' or 'gradient'")
        self.algorithm, self.delta_nm, self.period_s, self.slip_target = algorithm, delta_nm, period_s, slip_target
        self.torque_nm = 0.0
        self._prev = None              # (F_x, s) at the previous instant
        self._last_dir = 0
        self.cycles = 0                # releases that follow a build-up: one ABS cycle each
        self.cycle_times_s: list[float] = []
        self.active = False            # modulating (ESC_AbsActive): see update()

    def update(self, t_s: float, slip: float, fx_n: float, request_nm: float) -> float:
        if self.algorithm == "threshold":
            beyond = slip >= self.slip_target
        else:
            if self._prev is None:
                beyond = False
            else:
                f0, s0 = self._prev
                beyond = (fx_n > f0 and slip < s0) or (fx_n < f0 and slip > s0)      # Eq. 8.1 / 8.2
                if fx_n == f0 or slip == s0:
                    # undetermined (a locked wheel: s = 1 and F_x unchanged): keep the last
                    # decision, else a wheel that locked would be held locked
                    beyond = self._last_dir < 0
            self._prev = (fx_n, slip)
        direction = -1 if beyond else 1
        if direction < 0 and self._last_dir > 0:
            self.cycles += 1
            self.cycle_times_s.append(t_s)
        self._last_dir = direction
        self.torque_nm = min(max(0.0, self.torque_nm + direction * self.delta_nm), request_nm)
        # modulating: it has released at least once and holds the torque below the request
        self.active = self.cycles > 0 and self.torque_nm < request_nm
        return self.torque_nm


@dataclass
class QuarterCarRun:
    t_s: list
    car_speed_mps: list
    wheel_speed_mps: list      # R w
    slip: list
    torque_nm: list
    mu_eff: list               # F_x / N
    abs_cycles: int
    near_locks: int            # entries into slip > NEAR_LOCK_SLIP

    def time_to_speed_s(self, v_mps: float) -> float:
        for k, v in enumerate(self.car_speed_mps):
            if v <= v_mps:
                v0, v1 = self.car_speed_mps[k - 1], v
                t0, t1 = self.t_s[k - 1], self.t_s[k]
                return t0 + (v0 - v_mps) / (v0 - v1) * (t1 - t0)
        return math.nan


def quarter_car(v0_mps: float = 27.0, v_end_mps: float = 1.0, algorithm: str = "threshold",
                delta_nm: float = SEED_ABS_DELTA_NM, period_s: float = SEED_ABS_PERIOD_S,
                slip_target: float = SEED_ABS_SLIP_TARGET, mass_kg: float = SEED_WHEEL_MASS_KG,
                inertia_kgm2: float = SEED_WHEEL_INERTIA_KGM2, radius_m: float = WHEEL_RADIUS_M,
                curve: MuSlipCurve = SEED_MU_SLIP, dt_s: float = 0.0005) -> QuarterCarRun:
    """The seed's Chapter 8 simulation: one wheel carrying M (Eq. 8.3: M dv/dt = -F_x, no
    load transfer, rigid suspension), full braking under ABS from v0 down to v_end."""
    abs_ = AbsController(algorithm, delta_nm, period_s, slip_target)
    n_load = mass_kg * G_MPS2
    v, w, t = v0_mps, v0_mps / radius_m, 0.0
    s, fx, m_b = 0.0, 0.0, 0.0
    per_step = max(1, round(period_s / dt_s))
    out = QuarterCarRun([], [], [], [], [], [], 0, 0)
    locked = False
    k = 0
    while v > v_end_mps:
        if k % per_step == 0:
            m_b = abs_.update(t, s, fx, math.inf)
        w, s, fx = wheel_step(w, v, n_load, m_b, dt_s, curve, inertia_kgm2, radius_m)
        v -= fx / mass_kg * dt_s
        t += dt_s
        k += 1
        if s > NEAR_LOCK_SLIP and not locked:
            out.near_locks += 1
        locked = s > NEAR_LOCK_SLIP
        out.t_s.append(t)
        out.car_speed_mps.append(v)
        out.wheel_speed_mps.append(radius_m * w)
        out.slip.append(s)
        out.torque_nm.append(m_b)
        out.mu_eff.append(fx / n_load)
    out.abs_cycles = abs_.cycles
    return out
