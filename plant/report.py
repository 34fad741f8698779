"""Figures and tables of docs/plant.md: ``python -m plant.report`` (writes docs/img/)."""
from __future__ import annotations

import math
from pathlib import Path

from plant.pneumatics import (BurstDisc, Valve, Wheel, equalisation_pressure, nozzle_sonic_conductance_m3_per_s_pa,
                              seed_valve_sonic_conductance_m3_per_s_pa, P_ATM_PA, BAR_PA)
from plant.vehicle import fit_braking_tests, write_pressure_fit

IMG = Path(__file__).resolve().parents[1] / "docs" / "img"


def braking_table(fit) -> str:
    lines = ["| table | car | tyre | p / bar gauge | measured mean ± SD (n−1) / m | model / m | u / m | (model − meas.)/u | μ at 2.2 bar |",
             "|---|---|---|---|---|---|---|---|---|"]
    for g in fit.groups:
        for p in sorted(g.measured_mean_m, reverse=True):
            z = (g.model_m[p] - g.measured_mean_m[p]) / g.model_u_m[p]
            lines.append(f"| {g.table} | {g.car} | {g.tyre} | {p:.1f} | {g.measured_mean_m[p]:.2f} ± "
                         f"{g.measured_sd_m[p]:.2f} | {g.model_m[p]:.2f} | {g.model_u_m[p]:.2f} | {z:+.2f} | "
                         f"{g.mu_ref:.3f} |")
    return "\n".join(lines)


def main() -> None:
    fit = fit_braking_tests()
    print("stored fit:", write_pressure_fit())
    print(braking_table(fit))
    print(f"k pooled = {fit.k_fixed_per_bar:.4f} ± {fit.k_fixed_se_per_bar:.4f} /bar")
    print(f"k random effect = {fit.k_re_per_bar:.4f} ± {fit.k_re_se_per_bar:.4f} /bar, 95 % CI "
          f"{fit.k_re_ci95_per_bar[0]:.4f} .. {fit.k_re_ci95_per_bar[1]:.4f}; tau = {fit.k_between_sd_per_bar:.4f}")
    print(f"Cochran Q = {fit.heterogeneity_q:.2f}, p = {fit.heterogeneity_p:.3f}")
    for g in fit.groups:
        print(f"  {g.table} {g.tyre}: k_g = {g.k_per_bar:.4f} ± {g.k_se_per_bar:.4f}")
    print(f"Table 5.1: slope {fit.no_abs_slope_m_per_bar:.2f} ± {fit.no_abs_slope_se_m_per_bar:.2f} m/bar, "
          f"p = {fit.no_abs_slope_p:.2f}; ANOVA p = {fit.no_abs_anova_p:.4f}")
    for r in (0.1, 0.15, 0.3):
        f2 = fit_braking_tests(ramp_s=r)
        print(f"ramp {r}: k = {f2.k_re_per_bar:.4f}, mu_ref = " + ", ".join(f"{g.mu_ref:.3f}" for g in f2.groups))

    c = seed_valve_sonic_conductance_m3_per_s_pa()
    print(f"valve C = {c * 1e8:.4f} dm3/(s bar)")
    for thermo in ("isothermal", "adiabatic"):
        for b in (0.3, 0.4, 0.5):
            w = Wheel(Valve(b=b, delay_s=0.0), thermo=thermo, chamber_bar_gauge=0.6)
            w.trigger(0.0)
            w.advance_to(30.0)
            s = w.state_at()
            print(f"valve {thermo} b={b}: " + ", ".join(f"{int(f*100)} % {t:.2f} s" for f, t in w.equalisation_times_s.items())
                  + f"; end {s.tyre_bar_gauge:.3f} bar g, T {s.tyre_temperature_k:.1f}/{s.chamber_temperature_k:.1f} K")
        for a in (24, 34, 55, 97, 135, 220):
            w = Wheel(BurstDisc(area_m2=a * 1e-6, delay_s=0.0), thermo=thermo, chamber_bar_gauge=0.6)
            w.trigger(0.0)
            w.advance_to(2.0)
            print(f"disc {thermo} A_eff={a} mm2: " + ", ".join(f"{int(f*100)} % {t*1e3:.1f} ms"
                                                             for f, t in w.equalisation_times_s.items()))
    for name, p2 in (("A", 0.6), ("B", 0.6 - P_ATM_PA / BAR_PA), ("C", 0.0)):
        print(f"Eq 4.4 case {name}: {equalisation_pressure(2.2, 11, p2, 3):.3f} bar gauge")

    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no figures")
        return
    IMG.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, g in enumerate(fit.groups):
        ps = sorted(g.measured_mean_m)
        x = [i + (0.15 if p > 2 else -0.15) for p in ps]
        ax.errorbar(x, [g.measured_mean_m[p] for p in ps],
                    yerr=[g.measured_sd_m[p] / math.sqrt(g.n_runs[p]) * 2 for p in ps], fmt="o", color="k",
                    capsize=3, label="measured mean ± 2 SE" if i == 0 else None)
        ax.errorbar([xx + 0.05 for xx in x], [g.model_m[p] for p in ps], yerr=[2 * g.model_u_m[p] for p in ps],
                    fmt="s", color="tab:red", mfc="none", capsize=3, label="model ± 2u" if i == 0 else None)
        for xx, p in zip(x, ps):
            ax.annotate(f"{p:.1f}", (xx, g.measured_mean_m[p]), textcoords="offset points", xytext=(-8, -14), fontsize=7)
    ax.set_xticks(range(len(fit.groups)), [f"{g.car.split()[0]}\n{g.tyre}" for g in fit.groups])
    ax.set_ylabel("braking distance from 100 km/h / m")
    ax.set_title(f"Seed Tables 5.2–5.4 (ABS) vs plant model, μ(p) = μ_g·exp(−k(p−2.2)), "
                 f"k = {fit.k_re_per_bar:.3f} ± {fit.k_re_se_per_bar:.3f} /bar", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(IMG / "plant_braking_fit.png", dpi=120)

    fig, ax = plt.subplots(figsize=(8, 4))
    for thermo, ls in (("isothermal", "-"), ("adiabatic", "--")):
        w = Wheel(Valve(b=0.4, delay_s=0.0), thermo=thermo, chamber_bar_gauge=0.6)
        w.trigger(0.0)
        w.advance_to(15.0)
        ts = [i * 0.02 for i in range(751)]
        ax.plot(ts, [w.tyre_pressure_bar_gauge(t) for t in ts], ls, color="tab:blue", label=f"tyre, {thermo}")
        ax.plot(ts, [w.chamber_pressure_bar_gauge(t) for t in ts], ls, color="tab:orange", label=f"chamber, {thermo}")
    ax.axhline(equalisation_pressure(2.2, 11, 0.6, 3), color="grey", lw=0.8)
    ax.set_xlabel("time after the valve opened / s")
    ax.set_ylabel("pressure / bar gauge")
    ax.set_title("Case A (11 l at 2.2 bar, 3 l at 0.6 bar gauge), seed valve C = 0.166 dm³/(s·bar), b = 0.4",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(IMG / "plant_valve_case_a.png", dpi=120)
    print("seed Chapter 8:", abs_figures())
    print("figures in", IMG)




def ccr_wheel_table(out=None) -> str:
    """docs/plant.md's table: the library's CCR cases with the wheel model (closed loop on
    the bench), with all rims and with the FL rim failed; ``python -m plant.report --library``."""
    import json
    import tomllib
    from harness import cosim, scenario

    rows = ["| scenario | baseline / km/h | with system / km/h | FL failed / km/h | peak yaw rate, FL failed / °/s "
            "| lateral offset, FL failed / m |", "|---|---|---|---|---|---|"]
    data = {}
    for path in scenario.library():
        if not path.name.startswith("ccr"):
            continue
        raw = tomllib.loads(path.read_text())
        res = {}
        for label, failed in (("all", []), ("fl_failed", ["FL"])):
            text = path.read_text() + f'\n[vehicle]\nmodel = "wheels"\n'
            if failed:
                text += "" if "[rim]" in text else "\n[rim]\n"
                text = text.replace("[rim]\n", f"[rim]\nfailed = {json.dumps(failed)}\n", 1)
            res[label] = cosim.run(scenario.parse(text, str(path)))
        data[raw["name"]] = res

        def kmh(c):
            return f"{c['speed_kmh']:.1f}" if c["occurred"] else "none"
        a, f = res["all"], res["fl_failed"]
        rows.append(f"| {raw['name']} | {kmh(a['baseline_collision'])} | {kmh(a['collision'])} | {kmh(f['collision'])} "
                    f"| {f['wheel_model']['peak_yaw_rate_deg_s']:+.2f} | {f['wheel_model']['lateral_offset_m']:+.3f} |")
        print(rows[-1], flush=True)
    if out is not None:
        Path(out).write_text(json.dumps(data, indent=1, default=float) + "\n")
    return "\n".join(rows)


if __name__ == "__main__":
    import sys
    if "--library" in sys.argv[1:]:
        print(ccr_wheel_table(IMG.parent / "plant_ccr_wheels.json" if "--json" in sys.argv else None))
    else:
        main()


def abs_figures(img: Path = IMG) -> dict:
    """docs/img/plant_abs_ch8.png: the seed's Fig. 8.2 / 8.3 set-up with both algorithms."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from plant.wheel import SEED_MU_SLIP, quarter_car
    from plant.vehicle import G_MPS2

    figures = {}
    fig, ax = plt.subplots(4, 2, figsize=(11, 10), sharex="row")
    for col, alg in enumerate(("threshold", "gradient")):
        r = quarter_car(27.0, 1.0, alg)
        t10 = r.time_to_speed_s(10.0)
        t, v = np.array(r.t_s), np.array(r.car_speed_mps)
        sel = (t > 0.2) & (v > 10)
        slope = -np.polyfit(t[sel], v[sel], 1)[0] / G_MPS2
        figures[alg] = {"t_27_to_10_s": round(t10, 3), "mu_eff": round(17 / (G_MPS2 * t10), 3),
                        "slope_after_0_2_s_g": round(float(slope), 3), "abs_cycles": r.abs_cycles,
                        "near_locks_per_s": round(r.near_locks / r.t_s[-1], 2)}
        name = "(a) slip threshold s* = 0.05" if alg == "threshold" else "(b) Eq. 8.1/8.2 gradient"
        ax[0, col].plot(r.t_s, r.car_speed_mps, label="car v_c")
        ax[0, col].plot(r.t_s, r.wheel_speed_mps, lw=0.7, label="wheel v_R = R ω")
        ax[0, col].axhline(10, color="grey", lw=0.6)
        ax[0, col].axvline(t10, color="grey", lw=0.6)
        ax[0, col].set_title(f"{name}: 27→10 m/s in {t10:.2f} s (seed ≈ 2 s), μ_eff {17 / (G_MPS2 * t10):.2f} "
                             f"(seed 0.87)", fontsize=8)
        ax[0, col].set_ylabel("speed [m/s]")
        ax[0, col].legend(fontsize=8)
        ax[1, col].plot(r.t_s, r.slip, lw=0.7)
        ax[1, col].set_ylabel("slip s")
        ax[2, col].plot(r.t_s, r.torque_nm)
        ax[2, col].set_ylabel("brake torque [N m]")
        ax[2, col].set_xlabel("t [s]")
        ss = np.linspace(0, 1, 400)
        ax[3, col].plot(ss, [SEED_MU_SLIP.mu(x) for x in ss], color="tab:green", label="stationary μ(s)")
        ax[3, col].plot(r.slip, r.mu_eff, color="tab:red", lw=0.4, label="F_x/F_N during braking")
        ax[3, col].set_xlabel("slip s")
        ax[3, col].set_ylabel("μ")
        ax[3, col].legend(fontsize=8)
    fig.suptitle("Seed Chapter 8 set-up: M = 360 kg, I = 0.4 kg m², R = 0.30 m, ΔM = 200 N m, Δt = 0.03 s")
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(img / "plant_abs_ch8.png", dpi=90)
    plt.close(fig)
    return figures
