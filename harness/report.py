"""The report folder of a scenario run: summary JSON, plots, a VCD, the CAN log.

* ``summary.json`` - what ``python -m harness run --json`` writes;
* ``plant.png`` - speeds (and the baseline's), gap with the sensor's frames (a ghost frame
  marked), TTC, decelerations, per-wheel tyre pressures, with the wheel model each wheel's
  slip and the yaw rate; the collision marked, nothing drawn after it (no impact model);
* ``timeline.png`` - a waterfall from the deciding sensor frame's EOF through each stage to
  each valve ("no trigger" when there is none);
* ``wheels.csv`` - with the wheel model: per wheel slip, friction F_x/N, brake torque and
  load, the yaw rate and lateral offset, every 5 ms;
* ``trace.vcd`` - pins, SPI bytes, CAN frames and radio frames of all chips (GTKWave);
* ``can.log`` - the bus in candump format (written during the run).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from .bench import F_CPU_HZ

VCD_TIMESCALE_NS = 1      # 62.5 ns cycles, rounded to whole nanoseconds


def write(sim, summary: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    _plots(sim, summary, out)
    _wheels_csv(sim, out)
    _vcd(sim, out / "trace.vcd")


#: stage names of the trigger's waterfall (summary keys -> what a person reads)
STAGE_NAMES = {
    "can_rx_to_decision": "sensor frame EOF -> decision (gateway)",
    "decision_to_radio_tx": "decision -> radio TX start (SPI, transmitter)",
    "radio_air_time": "radio frame on the air",
}


def _baseline_curves(sim, t_grid):
    """The baseline plant (no system) sampled like the closed loop's timeline."""
    base = getattr(sim, "baseline", None)
    if base is None:
        return None
    sc = base.scene
    t_end = sc.t_s
    ego_kmh, gap = [], []
    for t in t_grid:
        if t > t_end + 1e-9:
            ego_kmh.append(math.nan)
            gap.append(math.nan)
            continue
        st = sc.state_at(min(t, t_end))
        ego_kmh.append(st.ego.speed_kmh)
        gap.append(st.gap_m)
    return ego_kmh, gap


def _plots(sim, summary: dict, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tl = sim.timeline
    wheel_scene = hasattr(sim.plant.scene, "wheels")
    c = summary["collision"]
    t_col = c["time_s"] if c["occurred"] else None

    def cut(ys):
        """The curve up to the collision; NaN after it (no impact model: nothing to show)."""
        return [y if t_col is None or t <= t_col + 1e-9 else math.nan for t, y in zip(tl.t_s, ys)]

    n = 7 if wheel_scene else 5
    fig, ax = plt.subplots(n, 1, figsize=(9, 2.3 * n + 1), sharex=True)
    base = _baseline_curves(sim, tl.t_s)
    bc = summary["baseline_collision"]
    ax[0].plot(tl.t_s, cut(tl.ego_kmh), label="ego, with system")
    if base is not None:
        ax[0].plot(tl.t_s, base[0], color="k", ls="--", lw=1.1, zorder=3,
                   label="ego, baseline (no system)" + (f": collision at {bc['speed_kmh']:.1f} km/h"
                                                       if bc["occurred"] else ": no collision"))
    ax[0].plot(tl.t_s, cut(tl.obstacle_kmh), label="obstacle")
    ax[0].set_ylabel("speed [km/h]")
    ax[1].plot(tl.t_s, cut(tl.gap_m), label="gap (plant)")
    if base is not None:
        ax[1].plot(tl.t_s, base[1], color="k", ls="--", lw=1.1, zorder=3, label="gap, baseline")
    smp = [(t, x) for t, x in ((t, sm.distance_m) for t, sm in sim.sensor_samples)
           if math.isfinite(x) and (t_col is None or t <= t_col)]
    if smp:
        ax[1].plot([t for t, _ in smp], [x for _, x in smp], ".", ms=2, color="tab:green", label="sensor frames")
    ghosts = sim.sc["sensor"]["ghost_at_s"]
    if ghosts:
        g = [(t, sm.distance_m) for t, sm in sim.sensor_samples
             if sm.valid and abs(sm.distance_m - sim.sc["sensor"]["ghost_gap_m"]) < 1e-9
             and any(0 <= sm.t_measured_s - tg < sim.sc["sensor"]["period_s"] + 1e-9 for tg in ghosts)]
        if g:
            ax[1].plot([t for t, _ in g], [x for _, x in g], "X", ms=10, color="red",
                       label=f"ghost frame ({sim.sc['sensor']['ghost_gap_m']:g} m)")
            for t, x in g:
                ax[1].annotate(f"ghost {x:g} m at {t:.2f} s", (t, x), textcoords="offset points", xytext=(8, 8),
                               fontsize=8, color="red")
    ax[1].set_ylabel("gap [m]")
    ttc = [v if math.isfinite(v) and v < 10 else math.nan for v in tl.ttc_s]
    ax[2].plot(tl.t_s, cut(ttc))
    ax[2].set_ylabel("TTC [s]")
    ax[3].plot(tl.t_s, cut(tl.ego_decel_mps2), label="ego")
    ax[3].plot(tl.t_s, cut(tl.obstacle_decel_mps2), label="obstacle")
    ax[3].set_ylabel("deceleration [m/s²]")
    # tyre pressures: one panel row per axle would double the figure; left solid, right
    # dashed with markers, front blue, rear orange, so no curve hides another
    style = {"FL": ("tab:blue", "-", "o"), "FR": ("tab:blue", "--", "s"),
             "RL": ("tab:orange", "-", "^"), "RR": ("tab:orange", "--", "v")}
    failed = sim.sc["rim"]["failed"]
    for i, (w, p) in enumerate(tl.pressure_bar.items()):
        col, ls, mk = style[w]
        every = max(4, len(p) // 12)
        ax[4].plot(tl.t_s, cut(p), color=col, ls=ls, marker=mk, markevery=(i * every // 4, every), ms=5,
                   label=w + (" (failed)" if w in failed else ""))
    ax[4].set_ylabel("tyre [bar gauge]")
    legends = [ax[0], ax[1], ax[3], ax[4]]
    if wheel_scene:
        sc = sim.plant.scene
        step = max(1, len(sc.t) // 3000)
        ts = sc.t[::step]
        for w, tr in sc.wheels.items():
            col, ls, _mk = style[w]
            ax[5].plot(ts, tr.slip[::step], color=col, ls=ls, lw=0.8, label=w)
        ax[5].set_ylabel("slip")
        ax[5].set_ylim(-0.02, 1.02)
        ax[6].plot(ts, [math.degrees(r) for r in sc.yaw_rate[::step]], color="k")
        ax[6].set_ylabel("yaw rate [°/s]")
        legends.append(ax[5])
    ax[-1].set_xlabel("virtual time [s]")
    for a in legends:
        a.legend(loc="best", fontsize=7)
    if summary.get("trigger_time_s") is not None:
        for a in ax:
            a.axvline(summary["trigger_time_s"], color="r", lw=0.8, ls="--")
        ax[0].annotate("trigger", (summary["trigger_time_s"], ax[0].get_ylim()[1]), color="r", fontsize=8,
                       textcoords="offset points", xytext=(3, -10))
    if t_col is not None:
        for a in ax:
            a.axvspan(t_col, tl.t_s[-1] if tl.t_s else t_col, color="0.85", zorder=0)
            a.axvline(t_col, color="k", lw=1.2)
        ax[0].plot([t_col], [c["speed_kmh"]], "k*", ms=12)
        ax[0].annotate(f"collision {c['speed_kmh']:.1f} km/h\n(after it: no impact model)", (t_col, c["speed_kmh"]),
                       textcoords="offset points", xytext=(6, 4), fontsize=8)
    trig = f"trigger at {summary['trigger_time_s']:.3f} s" if summary["triggered"] else "no trigger"
    col = f"collision at {c['speed_kmh']:.1f} km/h" if c["occurred"] else "no collision"
    basel = f"baseline {bc['speed_kmh']:.1f} km/h" if bc["occurred"] else "baseline: no collision"
    fig.suptitle(f"{summary['scenario']}: {trig}, {col} ({basel})")
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    fig.savefig(out / "plant.png", dpi=90)
    plt.close(fig)
    _timeline(summary, out / "timeline.png")


def _timeline(summary: dict, path: Path) -> None:
    """A waterfall from the deciding sensor frame's end of frame (0 ms) through each stage
    to each valve; "no trigger" when there is none."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    st = summary.get("stages_ms", {})
    lat = summary.get("latency_ms", {})
    fig, ax = plt.subplots(figsize=(9, 3.6))
    if not summary.get("triggered"):
        ax.text(0.5, 0.5, "no trigger", ha="center", va="center", fontsize=20, transform=ax.transAxes)
        ax.set_axis_off()
        ax.set_title(f"{summary['scenario']}: trigger chain")
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return
    rows = []                     # (label, start_ms, length_ms, colour)
    t = 0.0
    for key in ("can_rx_to_decision", "decision_to_radio_tx", "radio_air_time"):
        if key in st:
            rows.append((STAGE_NAMES[key], t, st[key], "tab:blue"))
            t += st[key]
    for w, total in lat.items():
        v = st.get(f"rx_end_to_valve_{w}")
        if v is not None:
            rows.append((f"radio RX end -> valve {w} (rim)", total - v, v, "tab:orange"))
    y = list(range(len(rows)))[::-1]
    for (label, t0, length, colour), yy in zip(rows, y):
        ax.barh(yy, length, left=t0, color=colour, height=0.6)
        ax.text(t0 + length, yy, f" {length:.3f} ms", va="center", fontsize=8)
    for w, total in lat.items():
        ax.axvline(total, color="tab:red", lw=0.6, ls=":")
    if lat:
        worst = max(lat.values())
        ax.text(worst, len(rows) - 0.45, f"sensor EOF -> last valve {worst:.3f} ms ", color="tab:red", fontsize=8,
                ha="right")
    ax.set_yticks(y, [r[0] for r in rows], fontsize=8)
    ax.set_xlabel("time after the deciding sensor frame's end of frame [ms]")
    ax.set_title(f"{summary['scenario']}: trigger at {summary['trigger_time_s']:.4f} s")
    ax.set_xlim(0, (max(lat.values()) if lat else t) * 1.25)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


#: the wheel model's CSV resolution, s
WHEELS_CSV_S = 0.005


def _wheels_csv(sim, out: Path) -> None:
    sc = sim.plant.scene
    if not hasattr(sc, "wheels"):
        return
    import csv
    with open(out / "wheels.csv", "w", newline="") as f:
        wr = csv.writer(f)
        head = ["t_s", "speed_mps", "yaw_rate_deg_s", "lateral_offset_m"]
        for w in sc.wheels:
            head += [f"{w}_slip", f"{w}_mu", f"{w}_torque_nm", f"{w}_load_n"]
        wr.writerow(head)
        next_t = -1.0
        for k, t in enumerate(sc.t):
            if t < next_t and k != len(sc.t) - 1:
                continue
            next_t = t + WHEELS_CSV_S
            row = [f"{t:.6f}", f"{sc.v[k]:.5f}", f"{math.degrees(sc.yaw_rate[k]):.6f}", f"{sc.lateral_m[k]:.6f}"]
            for tr in sc.wheels.values():
                row += [f"{tr.slip[k]:.5f}", f"{tr.mu[k]:.5f}", f"{tr.torque_nm[k]:.1f}", f"{tr.load_n[k]:.1f}"]
            wr.writerow(row)


def _vcd(sim, path: Path) -> None:
    from vcd import VCDWriter

    def ns(cyc) -> int:
        return round(int(cyc) * 1e9 / F_CPU_HZ)

    changes = []          # (t_ns, order, var key, value): VCD wants time order
    for k, e in enumerate(sim.bench.events):
        if e.kind == "pin":
            lv = e.fields["level"]
            changes.append((ns(e.t_cyc), k, (e.chip, "P" + e.fields["pin"], 1), "z" if lv == "z" else int(lv)))
        elif e.kind == "spi" and e.chip == "gateway":
            changes.append((ns(e.fields["t0"]), k, ("gateway", "spi_mosi", 8), int(e.fields["mosi"], 16)))
        elif e.chip == "can" and e.kind == "frame":
            changes.append((ns(e.fields["t0"]), k, ("can", "frame_id", 29), int(str(e.fields["id"]), 16)))
        elif e.chip == "air" and e.kind == "frame":
            changes.append((ns(e.fields["t0"]), k, ("air", "frame_src", 0), str(e.fields.get("src"))))
    changes.sort()
    with open(path, "w") as f, VCDWriter(f, timescale=f"{VCD_TIMESCALE_NS} ns", date="virtual time") as w:
        reg = {}
        for _, _, key, _ in changes:
            if key not in reg:
                scope, name, size = key
                reg[key] = (w.register_var(scope, name, "string") if size == 0
                            else w.register_var(scope, name, "wire", size=size))
        for t, _, key, value in changes:
            w.change(reg[key], t, value)
