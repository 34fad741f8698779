"""The forward distance sensor as a sampling process (physics only; CAN encoding is
done elsewhere from the project's DBC).

A sample is taken every ``period_s``; sample k describes the scene at
``t_measured_s = t_first_s + k*period_s + j_k`` and is output ``latency_s`` later (``t_s``).
``j_k`` is the cycle's jitter (a radar's cycle varies with its load): 0 by default,
else drawn per sample from its own seeded generator, uniform in ``[-jitter_s, jitter_s]``
or normal with standard deviation ``jitter_s`` (cut at 3 sigma; the first sample's is
taken positive, never before the scene); the sample times stay in order (``jitter_s``
below half the period, resp. a sixth of it).
Distance, relative speed and relative acceleration get independent Gaussian noise from
a seeded generator; each sample is dropped (``valid=False``) with probability
``dropout_prob``; a target beyond ``range_m`` (or no target at all) is not valid.
Invalid samples carry NaN in their measured quantities and quality 0.

Defaults are of the order of a 77 GHz automotive long-range radar (e.g. the Continental
ARS 408-21 datasheet: cycle about 70 ms, range up to 250 m, distance accuracy +/-0.1 m near
and +/-0.4 m far, speed accuracy 0.1 km/h); they are parameters, not a specific product.

Sign convention: ``rel_speed_mps`` = d(gap)/dt = v_obstacle - v_ego, negative while
closing in; ``rel_accel_mps2`` likewise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from plant.vehicle import Scene

#: sample period, s (a 20 Hz radar cycle)
DEFAULT_PERIOD_S = 0.05
#: from the instant measured to the sample's output, s (one cycle of processing)
DEFAULT_LATENCY_S = 0.05
#: 1-sigma noise: distance m, relative speed m/s (0.1 km/h), relative acceleration m/s^2
DEFAULT_DISTANCE_SD_M = 0.1
DEFAULT_REL_SPEED_SD_MPS = 0.1 / 3.6
DEFAULT_REL_ACCEL_SD_MPS2 = 0.3
#: range limit, m
DEFAULT_RANGE_M = 200.0
#: the cycle jitter's distributions, and how far each reaches in units of jitter_s
JITTER_DISTS = ("uniform", "normal")
JITTER_SPAN = {"uniform": 1.0, "normal": 3.0}
JITTER_STREAM = 0x6A17      # the jitter generator's second seed word


@dataclass(frozen=True)
class SensorSample:
    t_s: float               # when the sample is available (output, e.g. for a CAN frame)
    t_measured_s: float      # the instant it describes, t_s - latency
    distance_m: float        # gap to the obstacle's rear; NaN if not valid
    rel_speed_mps: float     # d(gap)/dt; NaN if not valid
    rel_accel_mps2: float    # d^2(gap)/dt^2; NaN if not valid
    valid: bool
    quality: float           # 0..1: 1 - distance/range for a valid sample, 0 otherwise
    seq: int                 # sample counter k (wraps nowhere; the CAN side may take it mod 2^n)

    @property
    def rel_speed_kmh(self) -> float:
        return self.rel_speed_mps * 3.6


class ForwardSensor:
    """Samples a :class:`plant.vehicle.Scene`.

    ``poll(t_s)`` returns the samples output in (last poll, t_s]; the scene must have been
    advanced to at least ``t_s - latency_s`` (or have ended at a collision: then the
    state at the collision is reported).
    """

    def __init__(self, scene: Scene, period_s: float = DEFAULT_PERIOD_S, latency_s: float = DEFAULT_LATENCY_S,
                 distance_sd_m: float = DEFAULT_DISTANCE_SD_M, rel_speed_sd_mps: float = DEFAULT_REL_SPEED_SD_MPS,
                 rel_accel_sd_mps2: float = DEFAULT_REL_ACCEL_SD_MPS2, dropout_prob: float = 0.0,
                 range_m: float = DEFAULT_RANGE_M, seed: int = 0, t_first_s: Optional[float] = None,
                 ghost_at_s: Sequence[float] = (), ghost_gap_m: float = 2.0, stop_at_s: Optional[float] = None,
                 invalid_from_s: Optional[float] = None, lost_from_s: Optional[float] = None,
                 jitter_s: float = 0.0, jitter_dist: str = "uniform"):
        if period_s <= 0 or latency_s < 0:
            raise ValueError("period must be > 0 and latency >= 0")
        if jitter_dist not in JITTER_DISTS:
            raise ValueError(f"jitter_dist must be one of {', '.join(JITTER_DISTS)}, not {jitter_dist!r}")
        if not 0.0 <= jitter_s * JITTER_SPAN[jitter_dist] < period_s / 2:
            raise ValueError(f"jitter_s {jitter_s} ({jitter_dist}) would reorder samples of period {period_s} s")
        if not 0.0 <= dropout_prob <= 1.0:
            raise ValueError("dropout_prob is a probability")
        self.scene = scene
        self.period_s, self.latency_s = period_s, latency_s
        self.sd = (distance_sd_m, rel_speed_sd_mps, rel_accel_sd_mps2)
        self.dropout_prob, self.range_m = dropout_prob, range_m
        self._rng = np.random.default_rng(seed)
        # the jitter has its own generator: the noise of a scenario does not change with it
        self._jitter_rng = np.random.default_rng([seed, JITTER_STREAM])
        self.jitter_s, self.jitter_dist = jitter_s, jitter_dist
        self._jitter: list[float] = []
        self._t_first = scene.t0_s if t_first_s is None else t_first_s
        self._k = 0
        # faults a scenario can inject (harness/scenario.py): a ghost frame replaces the
        # sample measured nearest after each ghost time by one at ghost_gap_m, relative speed 0;
        # the sensor outputs nothing from stop_at_s on (stale data); it reports 'not valid'
        # from invalid_from_s on; it has no target from lost_from_s on (the target left the lane)
        self.ghost_at_s = sorted(ghost_at_s)
        self.ghost_gap_m = ghost_gap_m
        self.stop_at_s, self.invalid_from_s, self.lost_from_s = stop_at_s, invalid_from_s, lost_from_s
        self._ghost_k = {math.ceil((t - self._t_first) / period_s - 1e-9) for t in self.ghost_at_s}

    def jitter_of_sample_s(self, k: int) -> float:
        while len(self._jitter) <= k:
            if self.jitter_s == 0.0:
                j = 0.0
            elif self.jitter_dist == "uniform":
                j = float(self._jitter_rng.uniform(-self.jitter_s, self.jitter_s))
            else:
                lim = JITTER_SPAN["normal"] * self.jitter_s
                j = float(np.clip(self._jitter_rng.normal(0.0, self.jitter_s), -lim, lim))
            # the first sample is never before the scene starts
            self._jitter.append(abs(j) if not self._jitter else j)
        return self._jitter[k]

    def time_measured_s(self, k: int) -> float:
        return self._t_first + k * self.period_s + self.jitter_of_sample_s(k)

    def time_of_sample_s(self, k: int) -> float:
        """Output time of sample k (no accumulation of rounding errors)."""
        return self.time_measured_s(k) + self.latency_s

    @property
    def next_output_s(self) -> float:
        return self.time_of_sample_s(self._k)

    def poll(self, t_s: float) -> list[SensorSample]:
        out = []
        while self.time_of_sample_s(self._k) <= t_s + 1e-12:
            smp = self._sample(self._k)
            if self.stop_at_s is None or smp.t_s < self.stop_at_s:
                out.append(smp)
            self._k += 1
        return out

    def _sample(self, k: int) -> SensorSample:
        t_meas = self.time_measured_s(k)
        t_out = t_meas + self.latency_s
        # draw every random number for every sample, so that the noise of sample k does not
        # depend on which earlier samples dropped out or were out of range
        noise = self._rng.standard_normal(3) * np.array(self.sd)
        drop = self._rng.random() < self.dropout_prob
        scene = self.scene
        if t_meas > scene.t_s + 1e-12:
            if not scene.ended:
                raise ValueError(f"the scene is at {scene.t_s} s; sample {k} needs {t_meas} s")
            t_meas_eff = scene.t_s
        else:
            t_meas_eff = t_meas
        st = scene.state_at(t_meas_eff)
        gap = st.gap_m
        if k in self._ghost_k and not drop:
            return SensorSample(t_out, t_meas, self.ghost_gap_m, 0.0, 0.0, True,
                                max(0.0, 1.0 - self.ghost_gap_m / self.range_m), k)
        lost = self.lost_from_s is not None and t_meas >= self.lost_from_s
        flagged = self.invalid_from_s is not None and t_meas >= self.invalid_from_s
        valid = not (drop or lost or flagged) and st.obstacle is not None and gap <= self.range_m
        if not valid:
            return SensorSample(t_out, t_meas, math.nan, math.nan, math.nan, False, 0.0, k)
        gap = max(0.0, gap)
        d = max(0.0, gap + float(noise[0]))
        quality = max(0.0, min(1.0, 1.0 - gap / self.range_m))
        return SensorSample(t_out, t_meas, d, st.rel_speed_mps + float(noise[1]),
                            st.rel_accel_mps2 + float(noise[2]), True, quality, k)
