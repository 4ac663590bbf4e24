"""The HDU experiments of paper 002 (force control with variable load)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from .common import PAPER_COLOR, Outcome, RunContext, nrmse_pct, plot, step_metrics, write_columns_csv

STEP_TIME = 0.01          # s: the force step starts here (the plots show the rest state first)
DESIRED = (1.0e6, 5.0e4)  # K_D [N/m], B_pD [N s/m] (paper 002, section 7)
LOADS = {"soft": (5.0e5, 2.5e4), "stiff": (2.0e6, 1.0e5)}
INPUTS = {"step": None, "sine1hz": 1.0, "sine3hz": 3.0, "sine5hz": 5.0}


def _reference(kind_freq):
    """SignalSource overrides: 1000 N step, or 1000 +/- 500 N sine, both from STEP_TIME."""
    ref = {"reference.step_height": 1000.0, "reference.step_time": STEP_TIME}
    if kind_freq is not None:
        ref.update({"reference.sine_amplitude": 500.0, "reference.sine_freq": kind_freq,
                    "reference.sine_start": STEP_TIME})
    return ref


HDU_STEP_PAPER = {"rise_time_ms": 9.63, "overshoot_pct": 4.4, "steady_state_error_pct": None}
HDU_STEP_TOLERANCE = {"rise_time_ms": (9.63 * 0.85, 9.63 * 1.15), "overshoot_pct": (2.4, 6.4),
                      "steady_state_error_pct": (-1.0, 1.0)}
HDU_STEP_CONTROLLER = "Kp = 0.8 V/V, Ki = 1.2 1/s, T_out = 0.05 s (see components/force_controller/README.md)"


def _force_step(ctx: RunContext, system: str, names: dict, master: str, step: float):
    """The 1000 N step of hdu-step on ``system``; ``names``: F_out, xv, p1, p2 -> its connectors.
    Returns (run, step metrics) and writes results.csv and force_step.png."""
    stop, out = 0.3, ctx.out_dir
    run = ctx.simulate(system, {}, stop, step, master)
    r = run.result
    t, F, ref = r.time, r[names["F_out"]], r["reference.y"]
    out.mkdir(parents=True, exist_ok=True)
    r.to_csv(out / "results.csv", sidecar=False)   # the experiment writes summary.json
    plot(out / "force_step.png", t, [
        ("force [N]", {"F_ref [N]": ref, "F_out [N]": F}, ""),
        ("spool [mm]", {"xv [mm]": r[names["xv"]] * 1e3}, ""),
        ("pressure [MPa]", {"p1 [MPa]": r[names["p1"]] / 1e6, "p2 [MPa]": r[names["p2"]] / 1e6}, ""),
    ], f"{system}: 1000 N step, desired load K = 1e6 N/m, Bp = 5e4 N s/m",
        decorate=lambda axes: _draw_step_paper(axes[0], t, F), drawn=_STEP_DRAWN)
    return run, step_metrics(t, F, STEP_TIME, 1000.0)


_STEP_DRAWN = {k: v for k, v in HDU_STEP_PAPER.items() if v is not None}


def _draw_step_paper(ax, t, F, ref: float = 1000.0) -> None:
    """Paper 002's step figures on the force axis: its overshoot (a line at ref x 1.044) and its
    10-90 % rise time (a band of 9.63 ms from our 10 % crossing, between the 10 % and 90 % levels),
    in the main axes and in an inset zoomed on the first 40 ms after the step."""
    paper_peak = ref * (1 + HDU_STEP_PAPER["overshoot_pct"] / 100)
    rise_s = HDU_STEP_PAPER["rise_time_ms"] * 1e-3
    after = t >= STEP_TIME
    t10 = float(np.interp(0.1 * ref, np.maximum.accumulate(F[after]), t[after]))
    zoom = ax.inset_axes([0.62, 0.1, 0.36, 0.55])
    zoom.plot(t, F, lw=1.2, color=ax.get_lines()[1].get_color())
    zoom.set_xlim(STEP_TIME - 0.002, STEP_TIME + 0.04)
    zoom.set_ylim(-50, 1150)
    zoom.tick_params(labelsize=6)
    zoom.set_title("first 40 ms [s, N]", fontsize=6)
    for a, lab in ((ax, True), (zoom, False)):
        a.axhline(paper_peak, color=PAPER_COLOR, ls="--", lw=0.9,
                  label=f"paper overshoot {HDU_STEP_PAPER['overshoot_pct']:g} % ({paper_peak:g} N)" if lab else None)
        a.axvspan(t10, t10 + rise_s, color=PAPER_COLOR, alpha=0.15,
                  label=f"paper rise 10-90 % {HDU_STEP_PAPER['rise_time_ms']:g} ms (from our 10 % crossing)"
                  if lab else None)
        for lvl in (0.1, 0.9):
            a.axhline(lvl * ref, color=PAPER_COLOR, ls=":", lw=0.7)
    ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.08, 0.04))


def hdu_step(ctx: RunContext, master: str = "gauss-seidel", step: float = 1e-3) -> Outcome:
    """1000 N force step against the desired load (paper: rise 9.63 ms, overshoot 4.4 %)."""
    names = {k: f"hdu.{k}" for k in ("F_out", "xv", "p1", "p2")}
    run, m = _force_step(ctx, "hdu-step", names, master, step)
    return Outcome("hdu-step", m, paper=dict(HDU_STEP_PAPER), tolerance=dict(HDU_STEP_TOLERANCE),
                   master=master, step_s=step, wall_time_s=run.wall_time_s, simulated_time_s=run.stop,
                   notes={"controller": HDU_STEP_CONTROLLER})


def hdu_step_split(ctx: RunContext, master: str = "gauss-seidel", step: float = 2.5e-4) -> Outcome:
    """hdu-step with the HDU split at its power bonds (ServoValve, AsymmetricCylinder,
    VariableLoad; components/variable_load/README.md): the same paper figures, and the output
    force against the monolithic reference of the unsplit equations (within 1 %: the split
    adds the coupling's first-order error, 0.35 % at the default 0.25 ms, 1.35 % at 1 ms).
    Its three power bonds (port A, port B: p q; rod: F v) are judged as every system's."""
    from hydroleg.ssp.references.hdu_system import simulate_monolithic
    names = {"F_out": "load.F_out", "xv": "valve.xv", "p1": "cyl.pA", "p2": "cyl.pB"}
    run, m = _force_step(ctx, "hdu-step-split", names, master, step)
    ref = simulate_monolithic(run.stop, system="hdu-step-split")
    r = run.result
    m["nrmse_vs_monolithic_pct"] = nrmse_pct(np.interp(ref["time"], r.time, r["load.F_out"]), ref["load.F_out"])
    return Outcome("hdu-step-split", m, paper={**HDU_STEP_PAPER, "nrmse_vs_monolithic_pct": None},
                   tolerance={**HDU_STEP_TOLERANCE, "nrmse_vs_monolithic_pct": (0.0, 1.0)},
                   master=master, step_s=step, wall_time_s=run.wall_time_s, simulated_time_s=run.stop,
                   notes={"controller": HDU_STEP_CONTROLLER,
                          "split": "ServoValve -> AsymmetricCylinder (symmetric: d_rod = 0, Table 1's Ap) -> "
                                   "VariableLoad (m_t, seal friction, end stops, load); bonds port A, port B "
                                   "(p q) and rod (F v); reference: the monolithic hdu-step equations"})


def hdu_compensation(ctx: RunContext, master: str = "gauss-seidel", step: float = 1e-3) -> Outcome:
    """Soft / stiff loads, step and 1-5 Hz sines, with and without the load compensator.

    Default master: Gauss-Seidel.  controller -> compensator -> valve is a
    chain of direct feedthrough (u_out = u_in + u_c) that one real-time task
    computes in one sample; Jacobi would add a communication step of delay at
    each link and test the delay, not the compensator.
    """
    stop = 2.0
    wall = 0.0
    columns: dict[str, np.ndarray] = {}
    metrics, paper, tol = {}, {}, {}
    t = None

    def go(name, K, B, comp_on, kind, full_form=False):
        nonlocal wall, t
        ov = _reference(INPUTS[kind])
        ov.update({"hdu.K0": K, "hdu.Bp0": B, "hdu.variable_load": False,
                   "compensator.K": K, "compensator.Bp": B,
                   "compensator.K_D": DESIRED[0], "compensator.B_pD": DESIRED[1],
                   "compensator.enabled": comp_on, "compensator.full_form": full_form})
        run = ctx.simulate("hdu-compensation", ov, stop, step, master)
        wall += run.wall_time_s
        t = run.result.time
        columns[f"{name}.F_out"] = run.result["hdu.F_out"]
        columns.setdefault(f"{kind}.F_ref", run.result["reference.y"])
        return run.result["hdu.F_out"]

    for kind in INPUTS:
        desired = go(f"desired_{kind}", *DESIRED, False, kind)
        for load, (K, B) in LOADS.items():
            unc = go(f"{load}_{kind}_uncompensated", K, B, False, kind)
            com = go(f"{load}_{kind}_compensated", K, B, True, kind, full_form=True)
            sim = go(f"{load}_{kind}_compensated_simplified", K, B, True, kind, full_form=False)
            mu, mc = f"{load}_{kind}_uncompensated_nrmse_pct", f"{load}_{kind}_compensated_nrmse_pct"
            ms = f"{load}_{kind}_compensated_simplified_nrmse_pct"
            metrics[mu] = nrmse_pct(unc, desired)
            metrics[mc] = nrmse_pct(com, desired)
            metrics[ms] = nrmse_pct(sim, desired)
            metrics[f"{load}_{kind}_compensated_over_uncompensated"] = metrics[mc] / metrics[mu]
            metrics[f"{load}_{kind}_compensated_simplified_over_uncompensated"] = metrics[ms] / metrics[mu]
            paper[mu] = paper[mc] = paper[ms] = None
            tol[f"{load}_{kind}_compensated_over_uncompensated"] = (0.0, 0.30)
    out = ctx.out_dir
    out.mkdir(parents=True, exist_ok=True)
    write_columns_csv(out / "results.csv", t, columns)
    for kind in INPUTS:
        sel = t <= (0.15 if kind == "step" else stop)
        plot(out / f"compensation_{kind}.png", t[sel], [
            (f"{load} load: force [N]", {
                "desired load": columns[f"desired_{kind}.F_out"][sel],
                "uncompensated": columns[f"{load}_{kind}_uncompensated.F_out"][sel],
                "compensated (simplified, Fig. 6)": columns[f"{load}_{kind}_compensated_simplified.F_out"][sel],
                "compensated (full, eq. 2)": columns[f"{load}_{kind}_compensated.F_out"][sel]}, "")
            for load in LOADS], f"hdu-compensation: {kind}")
    return Outcome("hdu-compensation", metrics, paper, tol, master, step, wall, stop * 28,
                   notes={"nrmse": "RMS(F - F_desired_load) / peak-to-peak(F_desired_load) x 100 over 0..2 s",
                          "compensated": "full form of eq. 2 (valve-dynamics inverse, tau_f = 0.2 ms roll-off); "
                                         "compensated_simplified: Fig. 6 form (valve dynamics dropped)",
                          "loads": {"desired": DESIRED, **LOADS}})


def static_displacement(F: float, K0: float = 1e6, M: float = 1e15) -> float:
    """Root of K0 x + M x^4 = F (static displacement of the variable load) [m]."""
    return brentq(lambda x: K0 * x + M * x ** 4 - F, 0.0, F / K0)


_CHAR = {"variable": {"hdu.variable_load": True}, "constant": {"hdu.variable_load": False}}
_RIGS = {"": ({"hdu.emulated_load": False}, "hdu.x_piston"),
         "_emulated": ({"hdu.emulated_load": True}, "hdu.x_sim")}
_STOP_RAMP_STEP, _STOP_SINE = 4.0, 3.0
_PAPER_VARIABLE_LOAD = {
    "steady_displacement_variable_mm": 0.72, "steady_displacement_constant_mm": 0.95,
    "settling_time_variable_ms": 531.0, "settling_time_constant_ms": 1077.0,
    "sine1hz_mean_variable_mm": 0.64, "sine3hz_mean_variable_mm": 0.67, "sine5hz_mean_variable_mm": 0.704,
    "sine1hz_mean_constant_mm": 0.925, "sine3hz_mean_constant_mm": 0.934, "sine5hz_mean_constant_mm": 0.942,
    "sine1hz_peak_difference_mm": 0.083, "sine3hz_peak_difference_mm": 0.117, "sine5hz_peak_difference_mm": 0.152,
    "sine1hz_valley_difference_mm": 0.47, "sine3hz_valley_difference_mm": 0.37, "sine5hz_valley_difference_mm": 0.16}


def _ramp_step_case(ctx, c, ov, rig, rig_ov, x_col, step, master, metrics, cols):
    """Ramp + step load force (the SSP's own parameter set), then release: steady displacement,
    settling time (and on the rig the force ripple). Returns (time, wall seconds)."""
    run = ctx.simulate("hdu-variable-load", {**ov, **rig_ov}, _STOP_RAMP_STEP, step, master)
    r = run.result
    t_rs, x = r.time, r[x_col]
    xname = x_col.split(".", 1)[1]
    cols[f"ramp_step_{c}{rig}.{xname}"], cols[f"ramp_step_{c}{rig}.F_out"] = x, r["hdu.F_out"]
    cols.setdefault("ramp_step.F_ref", r["reference.y"])
    hold = (t_rs >= 2.8) & (t_rs < 3.0)
    x_ss = float(np.mean(x[hold]))
    metrics[f"steady_displacement_{c}{rig}_mm"] = x_ss * 1e3
    after = t_rs >= 1.5
    inside = np.abs(x[after] - x_ss) <= 0.02 * x_ss
    outside = np.nonzero(~inside & (t_rs[after] < 3.0))[0]
    settle = t_rs[after][outside[-1] + 1] - 1.5 if len(outside) else 0.0
    metrics[f"settling_time_{c}{rig}_ms"] = float(settle) * 1e3
    if rig:
        metrics[f"force_ripple_{c}{rig}_N"] = float(np.ptp(r["hdu.F_out"][hold]))
    return t_rs, run.wall_time_s


def _sine_cases(ctx, f, rig, rig_ov, x_col, step, master, metrics, sines):
    """1000 +/- 500 N sine at f Hz: mean, peak and valley displacement over the last 2 s (integer
    periods), and the constant - variable differences. Returns (time, wall seconds)."""
    wall = 0.0
    for c, ov in _CHAR.items():
        ovs = {**ov, **rig_ov, "reference.ramp_height": 0.0, "reference.step_height": 1000.0,
               "reference.step_time": 0.0, "reference.end_time": 0.0, "reference.sine_amplitude": 500.0,
               "reference.sine_freq": float(f), "reference.sine_start": 0.0}
        run = ctx.simulate("hdu-variable-load", ovs, _STOP_SINE, step, master)
        wall += run.wall_time_s
        t_s, x = run.result.time, run.result[x_col]
        sines[f"sine{f}hz_{c}{rig}.{x_col.split('.', 1)[1]}"] = x
        win = t_s >= _STOP_SINE - 2.0
        metrics[f"sine{f}hz_mean_{c}{rig}_mm"] = float(np.mean(x[win])) * 1e3
        metrics[f"sine{f}hz_peak_{c}{rig}_mm"] = float(np.max(x[win])) * 1e3
        metrics[f"sine{f}hz_valley_{c}{rig}_mm"] = float(np.min(x[win])) * 1e3
    for pv in ("peak", "valley"):
        metrics[f"sine{f}hz_{pv}_difference{rig}_mm"] = (metrics[f"sine{f}hz_{pv}_constant{rig}_mm"]
                                                         - metrics[f"sine{f}hz_{pv}_variable{rig}_mm"])
    # paper 002's Fig. 13 plotted with compression negative: its "peak" is our smallest
    # compression (our valley), its "valley" our largest (our peak); see SINE_CONVENTION_NOTE
    metrics[f"sine{f}hz_peak_difference_compression_negative{rig}_mm"] = metrics[f"sine{f}hz_valley_difference{rig}_mm"]
    metrics[f"sine{f}hz_valley_difference_compression_negative{rig}_mm"] = metrics[f"sine{f}hz_peak_difference{rig}_mm"]
    return t_s, wall


SINE_CONVENTION_NOTE = (
    "Paper 002 eq. 3-6: x_F is the displacement caused by the output force F (1000 +/- 500 N, "
    "pushing: compression), and the load stiffens with it (K = K0 + M x^3, B = Bp0 + N x^2). The "
    "variable and the constant curve therefore differ most at the largest compression (1 Hz, quasi "
    "static: 1.5 - 0.885 = 0.615 mm) and least at the smallest (0.5 - 0.457 = 0.043 mm). The paper "
    "calls the large difference (0.47 / 0.37 / 0.16 mm) 'valley' and the small one (0.083 / 0.117 / "
    "0.152 mm) 'peak': Fig. 13 plots compression negative. With that reading (*_compression_negative_*) "
    "the ordering at 1 and 3 Hz and both trends with frequency match (checked: "
    "sine_trends_matched_compression_negative = 4 of 4; as plotted by us, 0 of 4). The sizes match "
    "within +-30 % in 3 of 6 (peak 3 / 5 Hz, valley 1 Hz); the 5 Hz valley is 2.6x the paper's, "
    "and the paper's own 5 Hz figures are inconsistent with its means: (peak + valley) / 2 = "
    "0.156 mm against a mean difference of 0.942 - 0.704 = 0.238 mm (for near-symmetric curves the "
    "two agree: 1 Hz 0.277 vs 0.285, 3 Hz 0.244 vs 0.264; ours 0.323 vs 0.300). Not checked in size.")
SETTLING_NOTE = (
    "Settling to 2 %: the load law's own time constant is Bp0 / K0 = 50 ms (constant load: about 4 tau "
    "= 200 ms; ours 174 ms; variable, stiffer and with more damping: 95 ms). The paper's 531 / 1077 ms "
    "are 5.6x / 6.2x ours, but their ratio (2.03) matches the load law's (ours 1.83, checked within "
    "+-30 %), so the ratio does not point at the rig's loop. The emulated rig (Kp_sim 20, Ki_sim 3, "
    "velocity feedforward) follows eq. 6 within 1 %; without the feedforward it creeps (no 2 % "
    "settling within 1.5 s, ratio about 1); Bp0 x 6 gives 628-875 / 930 ms but makes the sine "
    "differences at both extremes nearly equal, against the paper's 1 Hz 0.47 / 0.083 mm. Not "
    "explained: an unmodelled slow element of the paper's rig or a different start of its time "
    "count (Fig. 12a, the load force, is lost).")


def _sine_trend_matches(metrics: dict, rig: str, key: str) -> float:
    """How many of the paper's four sine signatures our differences show under a convention:
    valley > peak at 1 and at 3 Hz, peak rising and valley falling from 1 to 5 Hz."""
    p = _PAPER_VARIABLE_LOAD
    pk = [metrics[f"sine{f}hz_peak_difference{key}{rig}_mm"] for f in (1, 3, 5)]
    vl = [metrics[f"sine{f}hz_valley_difference{key}{rig}_mm"] for f in (1, 3, 5)]
    ppk = [p[f"sine{f}hz_peak_difference_mm"] for f in (1, 3, 5)]
    pvl = [p[f"sine{f}hz_valley_difference_mm"] for f in (1, 3, 5)]
    signs = [(vl[0] > pk[0]) == (pvl[0] > ppk[0]), (vl[1] > pk[1]) == (pvl[1] > ppk[1]),
             (pk[2] > pk[0]) == (ppk[2] > ppk[0]), (vl[2] < vl[0]) == (pvl[2] < pvl[0])]
    return float(sum(signs))


def _variable_load_checks(metrics: dict) -> tuple[dict, dict]:
    """Paper values and tolerance bands; the emulated rig is judged by how well it reproduces the
    ideal impedance it emulates (the paper measured on the rig: the same paper values)."""
    paper = dict(_PAPER_VARIABLE_LOAD)
    for k, v in list(paper.items()):
        paper[k.replace("_mm", "_emulated_mm").replace("_ms", "_emulated_ms")] = v
    tol = {k: ((0.9 * v, 1.1 * v) if ("displacement" in k or "mean" in k) and "difference" not in k
               and "emulated" not in k else None)
           for k, v in paper.items()}
    for k in [k for k in metrics if k.endswith("_emulated_mm") and ("steady" in k or "mean" in k)]:
        ideal = metrics[k.replace("_emulated_mm", "_mm")]
        e = k.replace("_emulated_mm", "_emulation_error_pct")
        metrics[e] = (metrics[k] - ideal) / ideal * 100.0
        paper[e], tol[e] = None, (-2.0, 2.0)
    for c in _CHAR:   # the emulated rig must hold the force (no limit cycle)
        tol[f"force_ripple_{c}_emulated_N"] = (0.0, 20.0)
        paper[f"force_ripple_{c}_emulated_N"] = None
    for rig in _RIGS:
        for f in (1, 3, 5):
            for pv in ("peak", "valley"):
                k = f"sine{f}hz_{pv}_difference_compression_negative{rig}_mm"
                paper[k], tol[k] = _PAPER_VARIABLE_LOAD[f"sine{f}hz_{pv}_difference_mm"], None
        for conv, key in (("compression_negative", "_compression_negative"), ("as_plotted", "")):
            m = f"sine_trends_matched_{conv}{rig}"
            metrics[m] = _sine_trend_matches(metrics, rig, key)
            paper[m], tol[m] = 4.0, ((4.0, 4.0) if conv == "compression_negative" else None)
        r = f"settling_time_ratio_constant_over_variable{rig}"
        metrics[r] = metrics[f"settling_time_constant{rig}_ms"] / metrics[f"settling_time_variable{rig}_ms"]
        paper[r] = _PAPER_VARIABLE_LOAD["settling_time_constant_ms"] / _PAPER_VARIABLE_LOAD["settling_time_variable_ms"]
        tol[r] = (0.7 * paper[r], 1.3 * paper[r])
    return paper, tol


def _variable_load_plots(out: Path, t_rs, cols, t_s, sines) -> None:
    plot(out / "ramp_step.png", t_rs, [
        ("load force [N]", {"F_ref": cols["ramp_step.F_ref"], "F (variable)": cols["ramp_step_variable.F_out"],
                            "F (constant)": cols["ramp_step_constant.F_out"],
                            "F (variable, emulated rig)": cols["ramp_step_variable_emulated.F_out"]}, ""),
        ("displacement [mm]", {"variable": cols["ramp_step_variable.x_piston"] * 1e3,
                               "constant": cols["ramp_step_constant.x_piston"] * 1e3,
                               "variable, emulated rig (x_sim)": cols["ramp_step_variable_emulated.x_sim"] * 1e3,
                               "constant, emulated rig (x_sim)": cols["ramp_step_constant_emulated.x_sim"] * 1e3}, "")],
        "hdu-variable-load: ramp + step load force")
    plot(out / "sines.png", t_s, [
        (f"{f} Hz: x [mm]", {"variable": sines[f"sine{f}hz_variable.x_piston"] * 1e3,
                             "constant": sines[f"sine{f}hz_constant.x_piston"] * 1e3,
                             "variable, emulated rig": sines[f"sine{f}hz_variable_emulated.x_sim"] * 1e3,
                             "constant, emulated rig": sines[f"sine{f}hz_constant_emulated.x_sim"] * 1e3}, "")
         for f in (1, 3, 5)],
        "hdu-variable-load: 1000 +/- 500 N sines")


def hdu_variable_load(ctx: RunContext, master: str = "gauss-seidel", step: float = 1e-3) -> Outcome:
    """Variable vs constant load characteristics under ramp + step and sine load forces.

    Each case runs twice: with the ideal load impedance of eq. 3-6
    (metrics without suffix; displacement = the tested piston's x_piston)
    and on the emulated rig of Fig. 10/11 (``hdu.emulated_load = true``:
    the load simulation HDU with Table 2's L0, Ps, Kp, K1 position-controlled
    on x_F of eq. 6; metrics ``*_emulated_*``; displacement = the load
    simulation HDU's x_sim, what the paper measured).
    """
    wall = 0.0
    metrics: dict[str, float] = {}
    cols: dict[str, np.ndarray] = {}
    sines: dict[str, np.ndarray] = {}
    for rig, (rig_ov, x_col) in _RIGS.items():
        for c, ov in _CHAR.items():
            t_rs, w = _ramp_step_case(ctx, c, ov, rig, rig_ov, x_col, step, master, metrics, cols)
            wall += w
        for f in (1, 3, 5):
            t_s, w = _sine_cases(ctx, f, rig, rig_ov, x_col, step, master, metrics, sines)
            wall += w
    metrics["steady_displacement_variable_static_root_mm"] = static_displacement(1000.0) * 1e3
    paper, tol = _variable_load_checks(metrics)
    out = ctx.out_dir
    out.mkdir(parents=True, exist_ok=True)
    write_columns_csv(out / "results.csv", t_rs, cols)
    write_columns_csv(out / "results_sine.csv", t_s, sines)
    _variable_load_plots(out, t_rs, cols, t_s, sines)
    return Outcome("hdu-variable-load", metrics, paper, tol, master, step, wall,
                   2 * (2 * _STOP_RAMP_STEP + 6 * _STOP_SINE),
                   notes={"ramp_step": "ramp 0 -> 500 N over 0.1..1.0 s, +500 N step at 1.5 s, released at 3.0 s (assumed: Fig. 12a lost)",
                          "steady_window_s": [2.8, 3.0], "sine_window_s": [1.0, 3.0],
                          "emulated": "*_emulated_*: the rig of Fig. 10/11 (VariableLoadHDU emulated_load = true, "
                                      "Table 2's L0 = 20 mm, Ps = 7 MPa, Kp = 20, K1 = 3 as Ki); displacement x_sim "
                                      "of the load simulation HDU",
                          "sine_convention": SINE_CONVENTION_NOTE, "settling": SETTLING_NOTE})


DEFAULTS_FROM = {"hdu-step": "hdu-step", "hdu-compensation": "hdu-compensation", "hdu-variable-load": "hdu-variable-load",
          "hdu-step-split": "hdu-step-split"}   # each runs at its system's defaults

EXPERIMENTS = {"hdu-step": hdu_step, "hdu-compensation": hdu_compensation, "hdu-variable-load": hdu_variable_load,
               "hdu-step-split": hdu_step_split}
