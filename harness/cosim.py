"""Closed-loop scenario runs: the plant and the six chips in one virtual time.

``run(scenario)`` advances the bench and the plant together, in steps that end
at every instant where one of them must hear from the other:

* the forward sensor's and the ESC's CAN frames are built by cantools from the
  DBC (E2E profile 2) and queued on the bus at their exact sample times;
* a rim's valve output (PB5 rising) opens that wheel's link at the edge's cycle
  (the wheel model integrates from there; the edge is in the step just run);
* each rim's ADC inputs follow its tyre and chamber pressures, updated every
  ``ADC_UPDATE_S`` while they change (the rim samples them later than that
  only by its own ADC scan);
* the tyre pressure scales the ego's friction (plant.vehicle's fitted model)
  from the moment it falls: the point-mass ego's through the four rims' mean,
  the wheel model's ([vehicle] model = "wheels", plant.chassis) per wheel from
  its own rim; a rim in ``rim.failed`` never opens its link (the bench's valve
  edge still happens: the firmware does not know).

Then the same scenario runs without the system (the baseline: the plant alone,
the tyres never vent), and the two are compared. docs/scenarios.md lists the
scenario keys; the summary's keys are documented in docs/cosim.md.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from plant import pneumatics
from plant.chassis import AbsParams, ChassisParams, WheeledScene, WheeledVehicle
from plant.sensor import ForwardSensor
from plant.vehicle import COMPACT_CAR, Scene, Vehicle, fitted_pressure_model

from . import dbc, paths
from .bench import Bench, Event, F_CPU_HZ, can_tx_line
from .scenario import Scenario

KMH = 1 / 3.6
ESC_CYCLE_S = dbc.message("ESC_VehicleDynamics").cycle_time / 1000
ADC_UPDATE_S = 0.001          # while a wheel vents; otherwise the pressures are constant
RECORD_S = 0.005              # plot resolution
STOP_CHECK_S = 0.05           # how often a run's stop_bench is asked, once every valve has opened
WHEELS = ("FL", "FR", "RL", "RR")
RIM_CHIP = {w: f"rim_{w.lower()}" for w in WHEELS}
RIM_WHEEL = {chip: w for w, chip in RIM_CHIP.items()}
VALVE_PIN = "B5"
# the rim's pressure sensors (firmware/common/adc.h): 0.5-4.5 V ratiometric for
# 0-10 bar absolute, through a 1/3 divider to the ADC pin
SENSOR_V_ZERO_MV = 500.0
SENSOR_MV_PER_BAR = 400.0
ADC_DIVIDER = 3.0
ADC_CH_TYRE, ADC_CH_CHAMBER = 0, 1
SPI_FRAME_START, SPI_CMD_TRIGGER = 0x7E, ord("T")
SPI_FRAME_START_TEXT = f" mosi=0x{SPI_FRAME_START:02x} "     # as simbench's spi.c writes it
CAN_IFS_BITS = 3
SENSOR_NODE, ESC_NODE = "sensor", "esc"
DC_LITRE_TO_M3 = 1e-3
BAR_TO_PA = 1e5
MM2_TO_M2 = 1e-6


def adc_pin_mv(p_bar_gauge: float) -> int:
    p_abs = p_bar_gauge + pneumatics.P_ATM_PA / BAR_TO_PA
    return max(0, round((SENSOR_V_ZERO_MV + SENSOR_MV_PER_BAR * p_abs) / ADC_DIVIDER))


class _Obstacle(Vehicle):
    """The scenario's obstacle: brakes with a step and may accelerate away."""

    def __init__(self, speed_kmh: float, accel_start_s: float | None, accel_mps2: float):
        super().__init__(speed_kmh, params=Vehicle.obstacle(0.0).params, mu=1.2, name="obstacle")
        self._acc_t, self._acc = accel_start_s, accel_mps2

    def breakpoints(self) -> list[float]:
        return super().breakpoints() + ([self._acc_t] if self._acc_t is not None else [])

    def accel_mps2(self, t_s, v_mps):
        a = super().accel_mps2(t_s, v_mps)
        if self._acc_t is not None and t_s >= self._acc_t:
            a += self._acc
        return a


class MeanTyrePressure:
    """The four rims' mean tyre pressure as the ego's friction input, bar gauge.

    A rim that has not been triggered, or has equalised, keeps its pressure; a venting
    rim's flow is solved ahead (plant.pneumatics Wheel.pressure_known_until_s), so the
    scene may integrate ahead as far as every rim's pressure is known (to the
    equalisation: then for ever), in one solver call. ``version`` changes with every
    trigger, so the scene drops a look-ahead that assumed the old pressures."""

    def __init__(self, wheels: dict):
        self.wheels = wheels
        self._steady: float | None = None

    def __call__(self, t: float) -> float:
        wheels = self.wheels.values()
        if not any(wh.actuator.commanded for wh in wheels):
            # no rim triggered: every tyre at its initial pressure for ever (cost only:
            # the ego's friction asks this at every solver evaluation)
            if self._steady is None:
                self._steady = sum(wh.tyre_pressure_bar_gauge() for wh in wheels) / len(self.wheels)
            return self._steady
        return sum(wh.tyre_pressure_ahead_bar_gauge(t) for wh in wheels) / len(self.wheels)

    @property
    def version(self) -> int:
        return sum(len(wh.actuator.switch_times()) for wh in self.wheels.values())

    def known_until_s(self, t: float) -> float:
        return min(wh.pressure_known_until_s() for wh in self.wheels.values())


class RimTyrePressure:
    """One rim's tyre pressure as its wheel's friction input (the wheel model), bar gauge;
    ``steady`` while the rim does not vent (its value then changes only with ``version``)."""

    def __init__(self, wheel):
        self.wheel = wheel

    def __call__(self, t: float) -> float:
        return self.wheel.tyre_pressure_bar_gauge(min(t, self.wheel.t_s))

    @property
    def version(self) -> int:
        return len(self.wheel.actuator.switch_times())

    @property
    def steady(self) -> bool:
        return not self.wheel.actuator.switch_times() or self.wheel.t_equalised_s is not None


@dataclass
class Plant:
    scene: Scene
    sensor: ForwardSensor
    wheels: dict
    reverse: bool
    speed0_mps: float
    leaves_lane_s: float | None = None


def build_plant(sc: Scenario, venting: bool) -> Plant:
    ego_s, obs_s, sen, rim, road = sc["ego"], sc["obstacle"], sc["sensor"], sc["rim"], sc["road"]
    wheels = {}
    for w in WHEELS:
        if rim["actuator"] == "valve":
            act = pneumatics.Valve(rim["valve_c_dm3_s_bar"] * DC_LITRE_TO_M3 / BAR_TO_PA, rim["valve_b"],
                                   rim["valve_delay_s"])
        else:
            act = pneumatics.BurstDisc(area_m2=rim["disc_area_mm2"] * MM2_TO_M2, delay_s=rim["disc_delay_s"])
        wheels[w] = pneumatics.Wheel(act, rim["thermodynamics"], rim["tyre_volume_l"], rim["chamber_volume_l"],
                                     rim["tyre_pressure_bar"], rim["chamber_pressure_bar"])
    veh = sc["vehicle"]
    params = dataclasses.replace(COMPACT_CAR, resistances=ego_s["road_resistance"], mass_kg=veh["mass_kg"])
    reverse = ego_s["reverse"]
    # The plant drives forwards only: an ego reversing away is modelled as the
    # obstacle moving away from a standing ego (same gap); the ESC frame still
    # reports the ego's speed and the reverse direction.
    v_ego = 0.0 if reverse else ego_s["speed_kmh"]
    v_obs = obs_s["speed_kmh"] + (ego_s["speed_kmh"] if reverse else 0.0)

    tyre_pressure = MeanTyrePressure(wheels)

    if veh["model"] == "wheels":
        chassis = ChassisParams(body=params, wheelbase_m=veh["wheelbase_m"], track_m=veh["track_m"],
                                front_load_share=veh["front_load_share"], cg_height_m=veh["cg_height_m"],
                                cornering_front_n_per_rad=veh["cornering_front_n_per_rad"],
                                cornering_rear_n_per_rad=veh["cornering_rear_n_per_rad"],
                                brake_balance_front=veh["brake_balance_front"],
                                wheel_inertia_kgm2=veh["wheel_inertia_kgm2"], wheel_radius_m=veh["wheel_radius_m"])
        ab = sc["abs"]
        pressures = {w: RimTyrePressure(wh) if venting else rim["tyre_pressure_bar"] for w, wh in wheels.items()}
        ego = WheeledVehicle(v_ego, chassis, mu=road["mu"], mu_left=road["mu_left"], mu_right=road["mu_right"],
                             pressure_model=fitted_pressure_model(), tyre_pressure=pressures,
                             abs_params=AbsParams(ab["algorithm"], ab["delta_torque_nm"], ab["period_s"],
                                                  ab["slip_target"]))
    else:
        ego = Vehicle(v_ego, params=params, mu=road["mu"], pressure_model=fitted_pressure_model(),
                      tyre_pressure_bar_gauge=tyre_pressure if venting else rim["tyre_pressure_bar"], name="ego")
    if ego_s["brake_start_s"] is not None:
        ego.brake(ego_s["brake_start_s"], ego_s["brake_decel_mps2"], ego_s["brake_ramp_s"])
    obstacle = _Obstacle(v_obs, obs_s["accel_start_s"], obs_s["accel_mps2"])
    if obs_s["brake_start_s"] is not None:
        obstacle.brake(obs_s["brake_start_s"], obs_s["brake_decel_mps2"])
    # A target that leaves the lane is gone from then on: the plant has no lateral
    # motion, so the scene runs through and a contact after that time is no collision.
    leaves = obs_s["leave_lane_s"]
    scene_cls = WheeledScene if veh["model"] == "wheels" else Scene
    scene = scene_cls(ego, obstacle, max(obs_s["gap_m"], 1e-3), stop_at_collision=leaves is None)
    noisy = sen["distance_noise_m"] > 0
    sensor = ForwardSensor(scene, period_s=sen["period_s"], latency_s=sen["latency_s"],
                           distance_sd_m=sen["distance_noise_m"],
                           rel_speed_sd_mps=0.1 * KMH if noisy else 0.0,
                           rel_accel_sd_mps2=0.3 if noisy else 0.0,
                           dropout_prob=sen["dropout"], range_m=sen["range_m"], seed=sen["seed"],
                           t_first_s=0.0, ghost_at_s=sen["ghost_at_s"], ghost_gap_m=sen["ghost_gap_m"],
                           stop_at_s=sen["stop_at_s"], invalid_from_s=sen["invalid_from_s"],
                           lost_from_s=obs_s["leave_lane_s"], jitter_s=sen["jitter_s"],
                           jitter_dist=sen["jitter_dist"])
    return Plant(scene, sensor, wheels, reverse, ego_s["speed_kmh"] * KMH, leaves)


SNS_MSG, ESC_MSG = dbc.message("SNS_Object"), dbc.message("ESC_VehicleDynamics")


def sensor_signals(smp) -> dict:
    """SNS_Object's signals for one sensor sample (clamped to the DBC's ranges)."""
    if not smp.valid:
        return dict(SNS_ObjValid=0, SNS_ObjDistance=0.0, SNS_ObjRelSpeed=0.0, SNS_ObjRelAccel=0.0,
                    SNS_ObjQuality=0)
    return dict(SNS_ObjValid=1, SNS_ObjDistance=min(smp.distance_m, 250.0),
                SNS_ObjRelSpeed=max(-140.0, min(140.0, smp.rel_speed_mps)),
                SNS_ObjRelAccel=max(-20.0, min(20.0, smp.rel_accel_mps2)),
                SNS_ObjQuality=round(100 * smp.quality))


def esc_signals(plant: "Plant", t: float) -> dict:
    """ESC_VehicleDynamics' signals at t (the plant advanced to t at least)."""
    st = plant.scene.state_at(min(t, plant.scene.t_s))
    if plant.reverse:
        v, a, direction = plant.speed0_mps, 0.0, 2
    else:
        v, a, direction = st.ego.speed_mps, st.ego.accel_mps2, 1 if st.ego.speed_mps > 0 else 0
    braking = plant.scene.ego.brake_demand.value(t) > 0
    if isinstance(plant.scene, WheeledScene):
        abs_active = plant.scene.abs_active(t)
    else:
        abs_active = braking and st.ego.accel_mps2 <= -0.95 * plant.scene.ego.friction_limit_mps2(t, v)
    return dict(ESC_BrakePedal=int(braking),
                ESC_AbsActive=int(abs_active),
                ESC_DriveDirection=direction, ESC_VehicleSpeed=min(v, 69.45),
                ESC_LongAccel=max(-20.0, min(20.0, a)))


def collision_summary(scene: Scene, leaves_lane_s: float | None = None) -> dict:
    c = scene.collision
    if c is None or (leaves_lane_s is not None and c.t_s >= leaves_lane_s):
        return {"occurred": False, "time_s": None, "speed_kmh": None}
    return {"occurred": True, "time_s": round(c.t_s, 6), "speed_kmh": round(c.closing_speed_kmh, 3)}


def run_baseline(sc: Scenario, keep: list | None = None) -> dict:
    p = build_plant(sc, venting=False)
    p.scene.advance_to(sc.duration_s)
    if keep is not None:
        keep.append(p)
    return collision_summary(p.scene, p.leaves_lane_s)


#: a wheel counts as braking (for its mean friction) above this speed, m/s
WHEEL_SUMMARY_SPEED_MIN_MPS = 1.0


def wheel_summary(scene: WheeledScene, failed=()) -> dict:
    """The wheel model's figures: per wheel its ABS cycles, peak slip and mean friction
    (F_x/N) while braking above WHEEL_SUMMARY_SPEED_MIN_MPS; the peak yaw rate and the
    lateral offset at the end (standstill, impact or the scenario's end)."""
    out = scene.summary()
    t0 = scene.ego.brake_demand.first_command_s
    idx = [k for k, (t, v) in enumerate(zip(scene.t, scene.v)) if t > t0 and v > WHEEL_SUMMARY_SPEED_MIN_MPS]
    out["wheels"] = {}
    for w, tr in scene.wheels.items():
        mus = [tr.mu[k] for k in idx]
        out["wheels"][w] = {"abs_cycles": scene.abs[w].cycles,
                            "peak_slip": round(max((tr.slip[k] for k in idx), default=0.0), 4),
                            "mean_mu_braking": round(sum(mus) / len(mus), 4) if mus else None}
    out.pop("abs_cycles")
    out["failed_rims"] = list(failed)
    out["end_time_s"] = round(scene.t[-1], 6)
    return out


@dataclass
class Timeline:
    t_s: list = field(default_factory=list)
    ego_kmh: list = field(default_factory=list)
    obstacle_kmh: list = field(default_factory=list)
    gap_m: list = field(default_factory=list)
    ego_decel_mps2: list = field(default_factory=list)
    obstacle_decel_mps2: list = field(default_factory=list)
    ttc_s: list = field(default_factory=list)
    pressure_bar: dict = field(default_factory=lambda: {w: [] for w in WHEELS})


class CoSim:
    def __init__(self, sc: Scenario, bench: Bench | None = None, progress=None, gdb: dict | None = None,
                 secoc=None, timeline: bool = True, stop_bench=None):
        """secoc: a harness.secoc.SecOcSender when the gateway's SecOC calibration
        is on: every SNS_Object and ESC_VehicleDynamics is then followed by its
        authenticator from the same node.

        stop_bench: None (the bench runs to the scenario's end), or a function of
        this CoSim asked (every STOP_CHECK_S of virtual time) once all four rims'
        valve edges are in; when it says True the bench stops there and the plant
        runs on alone to the end. From the last valve edge on the plant no longer
        depends on the firmware (a link, once open, is never closed by it), so the
        plant's figures stay those of the full run; the bus and radio counts are
        then up to ``bench_stopped_s`` (a sweep's runs: harness/sweep/worker.py)."""
        self.sc = sc
        self.stop_bench = stop_bench
        self.bench_stopped_s: float | None = None
        self.secoc = secoc
        # the timeline is for the report's plots; without it the loop does not stop at
        # every RECORD_S (the summary stays the same: tests/test_sweep_fastpath.py)
        self.keep_timeline = timeline
        self.plant = build_plant(sc, venting=True)
        self._own_bench = bench is None
        self.bench = bench or Bench(gdb=gdb)
        self.progress = progress
        self.counter = {"SNS_Object": dbc.E2E_FIRST_COUNTER, "ESC_VehicleDynamics": dbc.E2E_FIRST_COUNTER}
        self.opened: dict[str, float] = {}
        self.failed_commands: dict[str, float] = {}   # valve edges of rim.failed wheels, not opened
        self.timeline = Timeline()
        self.sensor_samples = []      # (t_s, sample) as sent
        self._adc_mv: dict = {}
        self._batch = None            # the step's commands, written with its run (while run() runs)
        self.wall_s = {"bench": 0.0, "plant": 0.0}   # where the wall time goes

    # -- frames from the plant -------------------------------------------------

    def _can_send(self, frame_id: int, data: bytes, node: str) -> None:
        """A frame for the bench: with the step's run while run() runs, else at once."""
        if self._batch is not None:
            self._batch.append(can_tx_line(frame_id, data, node=node))
        else:
            self.bench.can_send(frame_id, data, node=node)

    def _send_sensor(self, smp) -> None:
        data = dbc.encode(SNS_MSG, self.counter["SNS_Object"], **sensor_signals(smp))
        self.counter["SNS_Object"] += 1
        self._can_send(SNS_MSG.frame_id, data, SENSOR_NODE)
        self._send_authenticator(SNS_MSG, data, SENSOR_NODE)
        self.sensor_samples.append((self.bench.t_s, smp))

    def _send_esc(self, t: float) -> None:
        data = dbc.encode(ESC_MSG, self.counter["ESC_VehicleDynamics"], **esc_signals(self.plant, t))
        self.counter["ESC_VehicleDynamics"] += 1
        self._can_send(ESC_MSG.frame_id, data, ESC_NODE)
        self._send_authenticator(ESC_MSG, data, ESC_NODE)

    def _send_authenticator(self, msg, data: bytes, node: str) -> None:
        if self.secoc is not None:
            mac_id, mac = self.secoc.seal(msg.name, data)
            self._can_send(mac_id, mac, node)     # the same node: right behind it

    def _update_adc(self, t: float) -> None:
        for w, wheel in self.plant.wheels.items():
            chip = RIM_CHIP[w]
            for ch, p in ((ADC_CH_TYRE, wheel.tyre_pressure_bar_gauge(t)),
                          (ADC_CH_CHAMBER, wheel.chamber_pressure_bar_gauge(t))):
                mv = adc_pin_mv(p)
                if self._adc_mv.get((chip, ch)) != mv:
                    if self._batch is not None:
                        self._batch.append(f"adc {chip} {ch} {int(mv)}")
                    else:
                        self.bench.set_adc(chip, ch, mv)
                    self._adc_mv[(chip, ch)] = mv

    # -- the loop -------------------------------------------------------------------

    def _valve_edges(self, events: list[Event]) -> list[tuple[float, str]]:
        out = []
        for e in events:
            # the chip and kind first: an event's fields are parsed on first use (cost only)
            w = RIM_WHEEL.get(e.chip)
            if (w is not None and e.kind == "pin" and w not in self.opened and e.fields.get("pin") == VALVE_PIN
                    and e.fields.get("level") == "1"):
                out.append((e.t_s, w))
        return sorted(out)

    def _record(self, t: float) -> None:
        st = self.plant.scene.state_at(min(t, self.plant.scene.t_s))
        tl = self.timeline
        tl.t_s.append(t)
        tl.ego_kmh.append(st.ego.speed_kmh)
        tl.obstacle_kmh.append(st.obstacle.speed_kmh)
        tl.gap_m.append(st.gap_m)
        tl.ego_decel_mps2.append(-st.ego.accel_mps2)
        tl.obstacle_decel_mps2.append(-st.obstacle.accel_mps2)
        closing = -st.rel_speed_mps
        tl.ttc_s.append(st.gap_m / closing if closing > 0 else math.inf)
        for w, wheel in self.plant.wheels.items():
            tl.pressure_bar[w].append(wheel.tyre_pressure_bar_gauge(t))

    def run(self) -> None:
        sc, plant, bench = self.sc, self.plant, self.bench
        cfg = sc["can"]
        bench.can_config(bitrate=cfg["bitrate"], load=cfg["background_load"])
        bench.air_config(loss=sc["radio"]["frame_loss"], seed=sc["radio"]["seed"])
        if bench.attached:
            bench.own_clock()
        # the frames and ADC values of a step go out with its run command in one write,
        # their replies read together (Bench.commands: the bench executes them in
        # arrival order, so the trace is that of the same commands one by one; an ERR
        # is raised once the step's replies are read). Cost only: 1 300 round trips a
        # ccrs_50 run were 350
        batch = self._batch = []
        self._update_adc(0.0)
        # without a timeline the loop stops only where the bench or the plant needs it
        # (frames, ADC updates, valve edges): the plant integrates across the record
        # instants either way, to its own tolerance (tests/test_sweep_fastpath.py)
        next_esc, next_adc, next_rec = 0.0, math.inf, 0.0 if self.keep_timeline else math.inf
        end = sc.duration_s
        end_cyc = round(end * F_CPU_HZ)
        next_stop_check = 0.0
        while bench.t_cyc < end_cyc:
            t_next = min(plant.sensor.next_output_s, next_esc, next_adc, next_rec, end)
            # whole cycles, always forward: a time between two cycles goes to the next
            target = min(end_cyc, max(bench.t_cyc + 1, math.ceil(t_next * F_CPU_HZ - 1e-6)))
            w0 = time.perf_counter()
            events: list[Event] = []
            batch.append(f"run {target - bench.t_cyc}")
            bench.commands(batch, on_event=events.append)
            batch.clear()
            w1 = time.perf_counter()
            self.wall_s["bench"] += w1 - w0
            t_next = bench.t_s
            for t_edge, w in self._valve_edges(events):
                self.opened[w] = t_edge
                if w in sc["rim"]["failed"]:
                    self.failed_commands[w] = t_edge      # the scenario's failed rim: never opens
                    continue
                wheel = plant.wheels[w]
                wheel.advance_to(t_edge)
                wheel.trigger(t_edge)
                next_adc = min(next_adc, t_next)
            for wheel in plant.wheels.values():
                wheel.advance_to(t_next)
            plant.scene.advance_to(t_next)
            samples = plant.sensor.poll(t_next)
            self.wall_s["plant"] += time.perf_counter() - w1
            for smp in samples:
                self._send_sensor(smp)
            if t_next >= next_esc - 1e-12:
                self._send_esc(t_next)
                next_esc += ESC_CYCLE_S
            if t_next >= next_adc - 1e-12:
                self._update_adc(t_next)
                venting = any(w.t_equalised_s is None for k, w in plant.wheels.items()
                              if k in self.opened and k not in self.failed_commands)
                next_adc = t_next + ADC_UPDATE_S if venting else math.inf
            if t_next >= next_rec - 1e-12:
                if self.keep_timeline:
                    self._record(t_next)
                next_rec += RECORD_S
            if self.progress:
                self.progress(t_next, end)
            if (self.stop_bench is not None and len(self.opened) == len(WHEELS)
                    and t_next >= next_stop_check and bench.t_cyc < end_cyc):
                next_stop_check = t_next + STOP_CHECK_S
                if self.stop_bench(self):
                    self.bench_stopped_s = bench.t_s
                    break
        if batch:
            bench.commands(batch)       # what the last step queued (the bench stopped: no run follows)
        self._batch = None
        if self.bench_stopped_s is not None:
            # the plant alone from here: every link is open (or a failed rim's never
            # will be), nothing the firmware does reaches the plant any more
            for wheel in plant.wheels.values():
                wheel.advance_to(end)
            plant.scene.advance_to(end)
        if bench.attached:
            bench.release_clock()

    def close(self) -> None:
        if self._own_bench:
            self.bench.close()


# -- the summary ------------------------------------------------------------------


def _first(events, pred):
    return next((e for e in events if pred(e)), None)


def analyse(sim: CoSim) -> dict:
    """The trigger and its stages, from the bench's trace (virtual time)."""
    ev = sim.bench.events
    by_chip: dict[str, list] = {}       # one pass over the trace, each search over its chip's events
    for e in ev:
        by_chip.setdefault(e.chip, []).append(e)
    spi = [e for e in by_chip.get("gateway", ()) if e.kind == "spi"]
    trig = None
    for i in range(len(spi) - 2):
        # spi.c writes mosi=0x%02x: a line without the frame start's text is not one (cost
        # only: 5 500 SPI bytes a run, their fields parsed only for the candidates)
        if SPI_FRAME_START_TEXT not in spi[i].line:
            continue
        if int(spi[i].fields["mosi"], 16) == SPI_FRAME_START and int(spi[i + 2].fields["mosi"], 16) == SPI_CMD_TRIGGER:
            trig = spi[i]
            break
    out: dict = {"triggered": trig is not None, "trigger_time_s": None, "latency_ms": {},
                 "stages_ms": {}, "valve_open_s": {}}
    if trig is None:
        return out
    t_spi = int(trig.fields["t0"])
    out["trigger_time_s"] = round(t_spi / F_CPU_HZ, 6)
    sensor_frames = [e for e in by_chip.get("can", ()) if e.kind == "frame" and e.t_cyc <= t_spi
                     and e.fields.get("src") == SENSOR_NODE]
    deciding = sensor_frames[-1] if sensor_frames else None
    air = by_chip.get("air", [])
    air_tx = _first(air, lambda e: e.kind == "frame" and e.fields.get("src") == "transmitter"
                    and int(e.fields["t0"]) >= t_spi)
    ms = 1000.0 / F_CPU_HZ
    if deciding is not None:
        out["stages_ms"]["can_rx_to_decision"] = round((t_spi - deciding.t_cyc) * ms, 4)
    if air_tx is not None:
        out["stages_ms"]["decision_to_radio_tx"] = round((int(air_tx.fields["t0"]) - t_spi) * ms, 4)
        out["stages_ms"]["radio_air_time"] = round((air_tx.t_cyc - int(air_tx.fields["t0"])) * ms, 4)
    for w, chip in RIM_CHIP.items():
        edge = _first(by_chip.get(chip, ()), lambda e: e.kind == "pin" and e.t_cyc >= t_spi
                      and e.fields.get("pin") == VALVE_PIN and e.fields.get("level") == "1")
        if edge is None:
            continue
        out["valve_open_s"][w] = round(edge.t_s, 6)
        if deciding is not None:
            out["latency_ms"][w] = round((edge.t_cyc - deciding.t_cyc) * ms, 4)
        rx = [e for e in air if e.kind == "rx" and t_spi <= e.t_cyc <= edge.t_cyc and e.fields.get("dst") == chip
              and e.fields.get("ok") == "1"]
        if rx:
            out["stages_ms"][f"rx_end_to_valve_{w}"] = round((edge.t_cyc - rx[-1].t_cyc) * ms, 4)
    return out


def bus_summary(sim: CoSim) -> dict:
    ev = sim.bench.events
    frames = [e for e in ev if e.chip == "can" and e.kind == "frame"]
    bits = sum(int(e.fields.get("bits", 0)) + CAN_IFS_BITS for e in frames)
    bitrate = sim.sc["can"]["bitrate"]
    rejected = None
    counters = dbc.message("GW_RejectCounters")
    last = [e for e in frames if int(str(e.fields["id"]), 16) == counters.frame_id]
    if last:
        sig = counters.decode(bytes.fromhex(str(last[-1].fields["data"])))
        rejected = int(sum(int(v) for k, v in sig.items() if k not in ("GWC_Timeout", "GWC_BusOff")))
    air = [e for e in ev if e.chip == "air" and e.kind == "frame"]
    rx = [e for e in ev if e.chip == "air" and e.kind == "rx"]
    # each frame is heard (or not) by every other radio: one reception each, by its
    # outcome (docs/protocol.md, the air's rx reasons; 'state' = that radio was not listening)
    missed: dict[str, int] = {}
    for e in rx:
        if e.fields.get("ok") == "0":
            reason = RX_REASON_NAMES.get(str(e.fields.get("reason")), str(e.fields.get("reason")))
            missed[reason] = missed.get(reason, 0) + 1
    span_s = sim.sc.duration_s if sim.bench_stopped_s is None else sim.bench_stopped_s
    return {"can": {"frames": len(frames), "rejected": rejected,
                    "bus_load": round(bits / (span_s * bitrate), 4)},
            "radio": {"frames": len(air), "receptions": len(rx),
                      "received": sum(1 for e in rx if e.fields.get("ok") == "1"), "missed": dict(sorted(missed.items()))}}


RX_REASON_NAMES = {"state": "not_listening", "channel": "other_channel", "weak": "too_weak",
                   "loss": "lost", "crc": "bit_errors", "collision": "collision", "jam": "jammed"}


def run(sc: Scenario, *, report_dir: Path | None = None, progress=None, keep: list | None = None,
        gdb: dict | None = None, on_bench=None, timeline: bool = True, stop_bench=None) -> dict:
    """Run the scenario and its baseline; the summary. ``keep``: a list that gets
    the finished CoSim (its plant and the bench's events) for further analysis.
    ``gdb``: {chip: port} of chips that wait for avr-gdb (Bench(gdb=)); ``on_bench``
    is called with the bench before it runs. ``timeline=False`` (a sweep's runs)
    records no timeline: the summary is the same, the report's plots need it.
    ``stop_bench``: see CoSim; the summary's ``bench_stopped_s`` says where the
    bench stopped (None: at the scenario's end)."""
    if report_dir is not None and not timeline:
        raise ValueError("a report needs the timeline")
    t_wall = time.perf_counter()
    sim = CoSim(sc, progress=progress, gdb=gdb, timeline=timeline, stop_bench=stop_bench)
    if on_bench:
        on_bench(sim.bench)
    log = air = None
    try:
        if report_dir is not None:
            from . import pcap
            from .buslog import BusLog
            report_dir.mkdir(parents=True, exist_ok=True)
            log = BusLog(sim.bench, report_dir / "can.log")
            air = pcap.AirPcap(sim.bench, report_dir / "air.pcap")
            pcap.write_wireshark_config(report_dir / "wireshark", pcap.vehicle_from_image(sim.bench.images["transmitter"]))
        sim.run()
        summary = {"scenario": sc.name}
        summary.update(analyse(sim))
        summary["pressure_bar"] = {
            w: {"initial": round(sc["rim"]["tyre_pressure_bar"], 4),
                "final": round(wheel.tyre_pressure_bar_gauge(min(wheel.t_s, sim.plant.scene.t_s)), 4)}
            for w, wheel in sim.plant.wheels.items()}
        summary["collision"] = collision_summary(sim.plant.scene, sim.plant.leaves_lane_s)
        base = []
        summary["baseline_collision"] = run_baseline(sc, keep=base)
        if isinstance(sim.plant.scene, WheeledScene):
            summary["wheel_model"] = wheel_summary(sim.plant.scene, sc["rim"]["failed"])
            summary["baseline_wheel_model"] = wheel_summary(base[0].scene)
        sim.baseline = base[0]
        summary.update(bus_summary(sim))
        summary["virtual_time_s"] = round(sim.bench.t_s, 6)
        if stop_bench is not None:
            summary["bench_stopped_s"] = None if sim.bench_stopped_s is None else round(sim.bench_stopped_s, 6)
        summary["wall_time_s"] = round(time.perf_counter() - t_wall, 3)
        summary["complete"] = True
        from .runs import verdict
        summary["verdict"] = verdict(sc, summary)
        if report_dir is not None:
            from . import report
            report.write(sim, summary, report_dir)
        if keep is not None:
            keep.append(sim)
        return summary
    finally:
        if log is not None:
            log.close()
        if air is not None:
            air.close()
        sim.close()
