"""Paper 000's support-phase hip force control: imc-identify, imc-force, imc-epsilon.

The rig (ssp/systems/leg-support-*): the HyQ leg on a vertical body slider, foot on
the ground (support_rigid by default, the elastic pad by overrides), the knee held by
its PID, the hip actuator (servo valve) force controlled on the cylinder's hydraulic
force F = Ap pA - alpha Ap pB by

  pid           ForceController (the PID baseline, no compensators)
  imc           IMC -> VelocityCompensator -> FlowCompensator
  improved_imc  ImprovedIMC -> VelocityCompensator -> FlowCompensator

Force reference: F0 + A sin(2 pi f (t - t_s)), F0 = 300 N, A = 200 N, from t_s = 0.5 s;
lag and amplitude error from the fundamental over the last whole periods (ssp/metrics.py sine_response).
Default master: Gauss-Seidel at 0.25 ms (the controller chain is computed in one
controller task: the sampled controller first, then the compensators and the valve in
the same step; the lines' delay stays the step, as in leg-position).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..metrics import sine_response, tracking
from .common import PAPER_COLOR, Outcome, RunContext, color, plot, save_figure, write_columns_csv

ROOT = Path(__file__).resolve().parents[2]
SYSTEMS = {"pid": "leg-support-pid", "imc": "leg-support-imc", "improved_imc": "leg-support-improved-imc"}
TEST_FREQUENCY_HZ = 9.0     # where our PID lags about as much as the paper's (36 deg)
SWEEP_HZ = (3.0, 6.0, 9.0, 12.0, 15.0)
F0, AMPLITUDE, SETTLE = 300.0, 200.0, 0.5
STEP = 2.5e-4
EPSILONS = (0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
MODEL_ERRORS = {"nominal": 1.0, "model_gain_x0p67": 1.0 / 1.5, "model_gain_x1p5": 1.5}


def _leg_defaults() -> dict:
    from hydroleg.fmus import table
    return table.defaults("LegMechanics")


def _ssv(path: Path) -> dict:
    from ..reader import read_ssv
    return read_ssv(path)


def supports() -> dict:
    """Leg overrides per support: the system's own (rigid) and the elastic pad, each with the
    foot at its static penetration W / k_ground at the 30 / -60 deg pose."""
    leg = {**_leg_defaults(), **_ssv(ROOT / "ssp" / "systems" / "leg-support-pid" / "leg.ssv")}
    W = (leg["m_body"] + leg["m_femur"] + leg["m_tibia"]) * leg["g"]
    q1, q2 = leg["q_hip_start"], leg["q_knee_start"]
    foot_y = -leg["l_femur"] * math.cos(q1) - leg["l_tibia"] * math.cos(q1 + q2)
    pad = _ssv(ROOT / "components" / "leg_mechanics" / "support_elastic.ssv")
    return {"rigid": {},
            "elastic": {"leg.k_ground": pad["k_ground"], "leg.c_ground": pad["c_ground"],
                        "leg.y_ground": foot_y + W / pad["k_ground"]}}


def sine_run(ctx: RunContext, ctrl: str, f: float, master: str, step: float, overrides: dict | None = None,
             periods: int | None = None):
    """Lag [deg], amplitude error [%], RMS error [N] and the run of one sine test."""
    n = periods or max(3, int(round(f * 0.5)))
    stop = round((SETTLE + (n + 1) / f) / step) * step
    ov = {"ref_force.offset": F0, "ref_force.sine_amplitude": AMPLITUDE, "ref_force.sine_freq": f,
          "ref_force.sine_start": SETTLE, **(overrides or {})}
    run = ctx.simulate(SYSTEMS[ctrl], ov, stop, step, master)
    r = run.result
    w = r.time >= stop - n / f - 1e-12
    t = r.time[w] - SETTLE
    ref, F = r["ref_force.y"][w], r["cyl_hip.F_hydraulic"][w]
    sine = sine_response(t, F, ref, f)                       # ssp/metrics.py, the one implementation
    return (sine["phase_lag_deg"], (sine["amplitude_ratio"] - 1.0) * 100.0, tracking(F, ref)["rms_error"], run)


# ------------------------------------------------------------------ imc-identify
def imc_identify(ctx: RunContext, master: str = "gauss-seidel", step: float = STEP) -> Outcome:
    """Least-squares model of the flow- and velocity-compensated hip force loop (paper 000, sec. 3.2).

    Data: the leg-support-imc system closed by a deliberately slow IMC (model 5e5 N/V,
    0.5 s, lambda 20 ms), a 200 N step and a 150 N, 7 Hz sine on the reference; the
    controller's command u and the force F at its 1 ms samples.  Fits: the first-order
    ARX of identify.py, and its tau -> inf limit (an integrator, y_{k+1} - y_k = b u_{k-d}),
    d = 0..4 samples of delay, the best kept.  The stored IMC models
    (ssp/systems/leg-support-*imc/force_ctrl.ssv) must be this identification."""
    out = ctx.out_dir
    from hydroleg.ssp.tools.identify_imc import as_first_order, fit_first_order, fit_integrator, parameter_set
    stop = 1.5
    ov = {"force_ctrl.K_m": 5e5, "force_ctrl.tau_m": 0.5, "force_ctrl.lambda": 0.02,
          "ref_force.offset": F0, "ref_force.step_height": 200.0, "ref_force.step_time": 0.3,
          "ref_force.sine_amplitude": 150.0, "ref_force.sine_freq": 7.0, "ref_force.sine_start": 0.5}
    run = ctx.simulate(SYSTEMS["imc"], ov, stop, step, master)
    r = run.result
    idx = np.searchsorted(r.time, np.arange(0.2, stop, 1e-3) - 1e-12)
    u, y = r["force_ctrl.u"][idx], r["cyl_hip.F_hydraulic"][idx]
    fits = [fit_integrator(u, y, 1e-3, d) for d in range(5)]
    best = min(fits, key=lambda fi: fi["one_step_fit_pct"])
    try:
        fo = fit_first_order(u, y, 1e-3)
        pole = fo["a"]
    except ValueError as e:           # a >= 1: no stable lag, the integrator it is
        pole = float(str(e).split("=")[1].split()[0])
    model = as_first_order(best, tau=10.0)
    out.mkdir(parents=True, exist_ok=True)
    (out / "imc_identified.ssv").write_text(parameter_set(model))
    t_id = r.time[idx]
    ym = y[0] + np.concatenate([[0.0], np.cumsum(best["Ki"] * 1e-3 * np.r_[np.zeros(best["delay"]), u][:len(u) - 1]
                                                  + best["c"])])
    write_columns_csv(out / "results.csv", t_id, {"force_ctrl.u": u, "cyl_hip.F_hydraulic": y,
                                                  "model.F_open_loop": ym})
    plot(out / "identification.png", t_id, [
        ("flow command u [V]", {"u": u}, ""),
        ("hip force [N]", {"measured": y, "integrator model, open loop on u": ym}, "")],
        f"imc-identify: Ki = {best['Ki']:.4g} N/(V s), delay {best['delay']} samples")
    stored = _ssv(ROOT / "ssp" / "systems" / "leg-support-imc" / "force_ctrl.ssv")
    metrics = {"identified_Ki_N_per_V_s": best["Ki"], "identified_delay_samples": float(best["delay"]),
               "integrator_one_step_fit_pct": best["one_step_fit_pct"], "first_order_pole_a": pole,
               "stored_model_over_identified": stored["K_m"] / stored["tau_m"] / best["Ki"]}
    for fi in fits:
        metrics[f"integrator_fit_pct_delay{fi['delay']}"] = fi["one_step_fit_pct"]
    return Outcome("imc-identify", metrics, {k: None for k in metrics},
                   {"stored_model_over_identified": (0.95, 1.05)}, master, step, run.wall_time_s, stop,
                   notes={"model": "first-order ARX pole a >= 1 (no stable lag within the data): the compensated "
                                   "plant is an integrator, F' = Ki u; the IMC gets it as K_m = Ki tau_m, tau_m = 10 s",
                          "ssv": "imc_identified.ssv (K_m, tau_m)"})


# --------------------------------------------------------------------- imc-force
def imc_force(ctx: RunContext, master: str = "gauss-seidel", step: float = STEP) -> Outcome:
    """Sinusoidal hip force tracking on rigid and elastic support: PID vs IMC vs improved IMC."""
    out = ctx.out_dir
    metrics: dict[str, float] = {"test_frequency_hz": TEST_FREQUENCY_HZ}
    paper, tol = {"test_frequency_hz": None}, {}
    wall = sim = 0.0
    cols, t_plot = {}, None
    for ctrl in SYSTEMS:
        for sup, ov in supports().items():
            lag, amp, rms, run = sine_run(ctx, ctrl, TEST_FREQUENCY_HZ, master, step, ov)
            wall += run.wall_time_s
            sim += run.stop
            metrics[f"{ctrl}_{sup}_phase_lag_deg"] = lag
            metrics[f"{ctrl}_{sup}_amplitude_error_pct"] = amp
            metrics[f"{ctrl}_{sup}_rms_error_N"] = rms
            paper[f"{ctrl}_{sup}_phase_lag_deg"] = PAPER_LAG_DEG[ctrl]
            paper[f"{ctrl}_{sup}_amplitude_error_pct"] = None
            tol[f"{ctrl}_{sup}_amplitude_error_pct"] = (-5.0, 5.0)
            paper[f"{ctrl}_{sup}_rms_error_N"] = None
            r = run.result
            if t_plot is None:
                t_plot = r.time
                cols["F_ref"] = r["ref_force.y"]
            if len(r.time) == len(t_plot):
                cols[f"{ctrl}_{sup}.F_hip"] = r["cyl_hip.F_hydraulic"]
    for sup in supports():
        lags = [metrics[f"{c}_{sup}_phase_lag_deg"] for c in SYSTEMS]
        key = f"{sup}_lag_ordering_pid_imc_improved"
        metrics[key] = 1.0 if lags[0] > lags[1] > lags[2] else 0.0
        paper[key], tol[key] = 1.0, (1.0, 1.0)
        tol[f"improved_imc_{sup}_phase_lag_deg"] = (-10.0, 10.0)
    # lag vs frequency (rigid support)
    sweep = {}
    for ctrl in SYSTEMS:
        for f in SWEEP_HZ:
            lag, amp, _, run = sine_run(ctx, ctrl, f, master, step)
            wall += run.wall_time_s
            sim += run.stop
            k = f"{ctrl}_rigid_phase_lag_deg_{f:g}hz".replace(".", "p")
            metrics[k], paper[k] = lag, None
            ka = f"{ctrl}_rigid_amplitude_error_pct_{f:g}hz".replace(".", "p")
            metrics[ka], paper[ka] = amp, None
            sweep[(ctrl, f)] = lag
    out.mkdir(parents=True, exist_ok=True)
    write_columns_csv(out / "results.csv", t_plot, cols)
    plot(out / "force_tracking.png", t_plot, [
        (f"{sup}: hip force [N]", {"F_ref [N]": cols["F_ref"], **{f"{LABELS[c]} [N]": cols[f"{c}_{sup}.F_hip"]
                                                                  for c in SYSTEMS if f"{c}_{sup}.F_hip" in cols}}, "")
        for sup in supports()], f"imc-force: {F0:g} + {AMPLITUDE:g} sin(2 pi {TEST_FREQUENCY_HZ:g} Hz t) N")
    _lag_plot(out / "phase_lag_vs_frequency.png", sweep, metrics,
              {k: v for k, v in paper.items() if k.endswith("_phase_lag_deg") and v is not None})
    return Outcome("imc-force", metrics, paper, tol, master, step, wall, sim,
                   notes={"reference": f"{F0:g} N + {AMPLITUDE:g} N sine from {SETTLE:g} s",
                          "force": "cyl_hip.F_hydraulic (Ap pA - alpha Ap pB)",
                          "test_frequency": "where the PID baseline lags about 36 deg (the paper gives no frequency)",
                          "supports": {k: v for k, v in supports().items()}})


LABELS = {"pid": "PID", "imc": "IMC", "improved_imc": "improved IMC"}
PAPER_LAG_DEG = {"pid": 36.0, "imc": 18.0, "improved_imc": 7.0}   # paper 000, Fig. 9-11


def _lag_plot(path: Path, sweep: dict, metrics: dict, drawn: dict) -> None:
    """Phase lag vs frequency (rigid support) per controller, the paper's lags (36 / 18 / 7 deg)
    as labelled stars at the test frequency beside ours there (rigid: on the curve; elastic: x)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.axvline(TEST_FREQUENCY_HZ, color="k", lw=0.8, ls=":", label=f"test frequency {TEST_FREQUENCY_HZ:g} Hz")
    for ctrl in SYSTEMS:
        c = color(ctrl)
        ax.plot(SWEEP_HZ, [sweep[(ctrl, f)] for f in SWEEP_HZ], "o-", color=c, label=f"{LABELS[ctrl]}, rigid [deg]")
        ax.plot([TEST_FREQUENCY_HZ + 0.25], [metrics[f"{ctrl}_elastic_phase_lag_deg"]], "x", color=c, ms=7,
                label=f"{LABELS[ctrl]}, elastic at {TEST_FREQUENCY_HZ:g} Hz [deg]")
        ax.plot([TEST_FREQUENCY_HZ - 0.25], [PAPER_LAG_DEG[ctrl]], "*", ms=13, color=c, mec=PAPER_COLOR,
                label=f"paper {LABELS[ctrl]}: {PAPER_LAG_DEG[ctrl]:g} deg")
        ax.annotate(f"paper {PAPER_LAG_DEG[ctrl]:g} deg", (TEST_FREQUENCY_HZ - 0.25, PAPER_LAG_DEG[ctrl]),
                    xytext=(-8, 0), textcoords="offset points", ha="right", va="center", fontsize=7, color=c)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("phase lag [deg]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    save_figure(fig, path, drawn)


# ------------------------------------------------------------------- imc-epsilon
def imc_epsilon(ctx: RunContext, master: str = "gauss-seidel", step: float = STEP) -> Outcome:
    """Improved IMC's coefficient epsilon: tracking error at the test frequency, with the
    exact (identified) model and with its gain off by x1.5 and x0.67 (robustness)."""
    out = ctx.out_dir
    stored = _ssv(ROOT / "ssp" / "systems" / "leg-support-improved-imc" / "force_ctrl.ssv")
    metrics, wall, sim = {}, 0.0, 0.0
    rows = []
    for eps in EPSILONS:
        row = [eps]
        for name, g in MODEL_ERRORS.items():
            ov = {"force_ctrl.epsilon": eps, "force_ctrl.K_m": stored["K_m"] * g}
            lag, amp, rms, run = sine_run(ctx, "improved_imc", TEST_FREQUENCY_HZ, master, step, ov)
            wall += run.wall_time_s
            sim += run.stop
            key = f"eps{eps:g}_{name}".replace(".", "p")
            metrics[f"{key}_rms_error_N"] = rms
            metrics[f"{key}_phase_lag_deg"] = lag
            metrics[f"{key}_amplitude_error_pct"] = amp
            row += [rms, lag, amp]
        rows.append(row)
    out.mkdir(parents=True, exist_ok=True)
    header = ["epsilon"] + [f"{n}_{q}" for n in MODEL_ERRORS for q in ("rms_error_N", "phase_lag_deg",
                                                                         "amplitude_error_pct")]
    np.savetxt(out / "results.csv", np.array(rows), delimiter=",", header=",".join(header), comments="",
               fmt="%.17g")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for j, name in enumerate(MODEL_ERRORS):
        label = f"improved IMC, model gain {name.replace('model_gain_', '').replace('p', '.')}"
        ax[0].plot(EPSILONS, [r[1 + 3 * j] for r in rows], "o-", label=f"{label} [N]")
        ax[1].plot(EPSILONS, [r[3 + 3 * j] for r in rows], "o-", label=f"{label} [%]")
    ax[0].set_ylabel("RMS tracking error [N]")
    ax[1].set_ylabel("amplitude error [%]")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    ax[1].set_xlabel("epsilon [-]")
    fig.suptitle(f"imc-epsilon: improved IMC at {TEST_FREQUENCY_HZ:g} Hz, rigid support")
    fig.tight_layout()
    save_figure(fig, out / "epsilon.png")
    return Outcome("imc-epsilon", metrics, {k: None for k in metrics}, {}, master, step, wall, sim,
                   notes={"test_frequency_hz": TEST_FREQUENCY_HZ,
                          "model_errors": "the IMC model's gain K_m x 1/1.5 and x 1.5, plant unchanged"})


# ---------------------------------------------------------------- support-phases
def contact_law_peak(m: float, v0: float, leg: dict, f_net: float = 0.0, dt: float = 1e-7) -> float:
    """Peak normal force of the contact law alone: a rigid mass m landing at v0 on the ground
    of `leg` (linear or Hunt-Crossley law, as leg_mechanics.c), with a net downward force f_net."""
    d, v, peak = 0.0, v0, 0.0
    k, c = leg["k_ground"], leg["c_ground"]
    for _ in range(int(0.1 / dt)):
        if leg["hunt_crossley"]:
            dr = leg["d_ref_ground"]
            F = k * dr * (max(d, 0.0) / dr) ** leg["n_ground"] * (1.0 + 1.5 * leg["alpha_ground"] * v) if d > 0 else 0.0
        else:
            F = k * d + c * v if d > 0 else 0.0
        F = max(F, 0.0)
        peak = max(peak, F)
        v += (f_net - F) / m * dt
        d += v * dt
        if d < 0 and v < 0:
            break
    return peak


# support-phases resolves the touch-down impact at half the step of the other experiments: with the
# transmission lines fed their start-of-step value under Gauss-Seidel (their full hose volume), the
# first peak changes by -6.2 % from 0.25 to 0.125 ms and by -3.5 % from 0.125 to 0.0625 ms
PHASES_STEP = STEP / 2
DROPS_MM = (10.0, 20.0, 40.0)        # drop heights of the landing checks (the system's own: 20 mm)
HOIST_LIFT_S = 1.5                   # hoist.step_time: the pull that ends the support phase
RINGING_DELAY_S, RINGING_WINDOW_S, RINGING_MEAN_S = 0.05, 0.3, 0.025
LAW_TOL_PCT = 3.0                    # recorded peak vs the law on the recorded penetration / rate


def phases_leg() -> dict:
    return {**_leg_defaults(), **_ssv(ROOT / "ssp" / "systems" / "leg-support-phases" / "leg.ssv")}


def drop_ground(leg: dict, drop_mm: float) -> float:
    """y_ground that puts the ground drop_mm below the foot at the start pose."""
    q1, q2 = leg["q_hip_start"], leg["q_knee_start"]
    foot_y = -leg["l_femur"] * math.cos(q1) - leg["l_tibia"] * math.cos(q1 + q2)
    return foot_y - drop_mm * 1e-3


def hunt_crossley(leg: dict, d, d_dot):
    """The normal law of leg_mechanics.c on a penetration d [m] and its rate d_dot [m/s] (>= 0)."""
    d, d_dot = np.asarray(d, float), np.asarray(d_dot, float)
    dr = leg["d_ref_ground"]
    if leg["hunt_crossley"]:
        F = leg["k_ground"] * dr * (np.maximum(d, 0.0) / dr) ** leg["n_ground"] * (1.0 + 1.5 * leg["alpha_ground"] * d_dot)
    else:
        F = leg["k_ground"] * d + leg["c_ground"] * d_dot
    return np.where(d > 0.0, np.maximum(F, 0.0), 0.0)


def landing_metrics(r, leg: dict) -> dict:
    """Contact changes after the first touch-down until the hoist pulls, whether the foot is still
    down then, the first touch-down's peak ground force and the contact law on the recorded
    penetration and its rate (central differences) at that sample."""
    t, c = r.time, np.asarray(r["leg.contact"])
    changes = t[1:][np.diff(c) != 0]
    land = changes[changes < HOIST_LIFT_S]
    k0 = int(np.argmax(c > 0.5))
    w = (t >= t[k0]) & (t < t[k0] + 0.05)
    F = np.asarray(r["leg.F_ground"])
    kp = int(np.flatnonzero(w)[np.argmax(F[w])])
    pen = np.asarray(r["leg.penetration"])
    law = float(hunt_crossley(leg, pen[kp], np.gradient(pen, t)[kp]))
    kl = int(np.searchsorted(t, HOIST_LIFT_S - 1e-9)) - 1
    return {"touchdown_time_s": float(land[0]) if len(land) else math.nan,
            "contact_changes_after_touchdown": float(max(len(land) - 1, 0)),
            "in_contact_at_hoist_pull": float(c[kl] > 0.5),
            "impact_velocity_m_s": float(-r["leg.v_body"][k0 - 1]),
            "peak_ground_force_N": float(F[kp]), "peak_contact_law_N": law,
            "peak_vs_contact_law_pct": (float(F[kp]) / law - 1.0) * 100.0 if law > 0 else math.nan,
            "peak_penetration_um": float(pen[kp] * 1e6)}


def ringing_after_stop(r, leg: dict) -> dict:
    """Hip force ringing after the hoist brings the body to its upper stop: the largest deviation of
    cyl_hip.F_hydraulic from its 25 ms moving mean in [t_stop + 50 ms, t_stop + 350 ms]."""
    t, y = r.time, np.asarray(r["leg.y_body"])
    hit = np.flatnonzero(y >= leg["y_body_max"] - 5e-4)
    if not len(hit):
        return {"hoist_stop_time_s": math.nan, "hip_ringing_after_stop_N": math.nan}
    ts = float(t[hit[0]])
    F = np.asarray(r["cyl_hip.F_hydraulic"])
    n = max(1, int(round(RINGING_MEAN_S / (t[1] - t[0]))))
    mean = np.convolve(F, np.ones(n) / n, mode="same")
    w = (t >= ts + RINGING_DELAY_S) & (t <= ts + RINGING_DELAY_S + RINGING_WINDOW_S) & (t <= t[-1] - RINGING_MEAN_S)
    shock = (t >= ts) & (t < ts + RINGING_DELAY_S)
    K = np.asarray(r["cyl_knee.F_hydraulic"])
    k_mean = np.convolve(K, np.ones(n) / n, mode="same")
    return {"hoist_stop_time_s": ts, "hip_force_swing_at_stop_N": float(np.ptp(F[shock])) / 2.0,
            "hip_ringing_after_stop_N": float(np.max(np.abs(F[w] - mean[w]))),
            "knee_force_swing_at_stop_N": float(np.ptp(K[shock])) / 2.0,
            "knee_ringing_frequency_hz": _dominant_hz(t[shock], K[shock]),
            "knee_ringing_after_stop_N": float(np.max(np.abs(K[w] - k_mean[w])))}


def _dominant_hz(t, y) -> float:
    """The frequency of the largest component of y (mean removed; zero-padded FFT, about 1 Hz)."""
    if len(y) < 4:
        return math.nan
    dt = float(t[1] - t[0])
    n = max(len(y), int(round(1.0 / dt)))
    spec = np.abs(np.fft.rfft(y - np.mean(y), n))
    return float(np.fft.rfftfreq(n, dt)[1 + int(np.argmax(spec[1:]))])


def _first_peak(res) -> float:
    ci = np.asarray(res["leg.contact"])
    k = int(np.argmax(ci > 0.5))
    w = (res.time >= res.time[k]) & (res.time < res.time[k] + 0.03)
    return float(np.max(np.asarray(res["leg.F_ground"])[w]))


def _drop_checks(runs: dict, leg: dict, W: float) -> tuple[dict, dict]:
    metrics, tol = {}, {}
    for h, r in runs.items():
        pre = f"drop{h:g}mm_"
        m = {**landing_metrics(r, leg), **ringing_after_stop(r, leg)}
        metrics.update({pre + k: v for k, v in m.items()})
        tol[pre + "contact_changes_after_touchdown"] = (0.0, 2.0)
        tol[pre + "in_contact_at_hoist_pull"] = (1.0, 1.0)
        tol[pre + "peak_vs_contact_law_pct"] = (-LAW_TOL_PCT, LAW_TOL_PCT)
        tol[pre + "hip_ringing_after_stop_N"] = (0.0, 0.1 * W)
    return metrics, tol


def support_phases(ctx: RunContext, master: str = "gauss-seidel", step: float = PHASES_STEP) -> Outcome:
    """Swing -> touch-down -> support -> lift-off -> swing (ssp/systems/leg-support-phases).

    The body hangs on a hoist with 0.9 W and falls 10, 20 (the system's own) and 40 mm onto rigid
    (Hunt-Crossley) ground and stands; at 1.5 s the hoist pulls 1.3 W, the foot lifts off and
    the body runs into the slider's upper stop.  The hip is position controlled in swing and force
    controlled (F_ref = 0: IMC + compensators) in support, ModeSwitch blending on the contact; both
    joints have dynamic pressure feedback (LoadCompensator knee_pf / hip_pf) on critically lapped
    servo valves.  Checked per drop: at most two contact changes after the first touch-down and
    the foot down when the hoist pulls; the peak ground force equals the contact law on the
    recorded penetration and its rate within 3 %; the hip force rings less than 10 % of the
    weight 50 ms after the body reaches the stop.  Also: the contact never pulls, the first
    peak converges with the step (0.125 vs 0.0625 ms within 5 %), lift-off, the swing pose held."""
    out = ctx.out_dir
    stop = 2.5
    leg = phases_leg()
    W = (leg["m_body"] + leg["m_femur"] + leg["m_tibia"]) * leg["g"]
    runs, wall = {}, 0.0
    for h in DROPS_MM:
        ov = {} if h == 20.0 else {"leg.y_ground": drop_ground(leg, h)}
        run = ctx.simulate("leg-support-phases", ov, stop, step, master)
        runs[h], wall = run.result, wall + run.wall_time_s
    fine = ctx.simulate("leg-support-phases", {}, stop, step / 2, master)
    wall += fine.wall_time_s
    r = runs[20.0]
    t, F, c = r.time, r["leg.F_ground"], r["leg.contact"]
    changes = t[1:][np.diff(c) != 0]
    lifts = [x for x in changes if x > HOIST_LIFT_S]
    v0 = float(-r["leg.v_body"][int(np.argmax(c > 0.5)) - 1])
    peak, peak_fine = _first_peak(r), _first_peak(fine.result)
    f_net = W - _ssv(ROOT / "ssp" / "systems" / "leg-support-phases" / "hoist.ssv")["offset"]
    w_sw = np.asarray(r["switch.w"]) < 1e-3
    swing_err = float(np.degrees(np.max(np.abs(np.asarray(r["leg.q_hip"])[w_sw] - leg["q_hip_start"]))))
    stance = (t > 1.2) & (t < HOIST_LIFT_S) & (np.asarray(r["switch.w"]) > 0.999)
    metrics = {"touchdown_time_s": float(changes[0]) if len(changes) else math.nan,
               "liftoff_time_s": float(lifts[0]) if lifts else math.nan, "contact_changes": float(len(changes)),
               "impact_velocity_m_s": v0, "touchdown_peak_force_N": peak,
               "touchdown_peak_force_half_step_N": peak_fine,
               "touchdown_peak_step_change_pct": (peak / peak_fine - 1.0) * 100.0,
               "contact_law_peak_rigid_leg_N": contact_law_peak(W / leg["g"], v0, leg, f_net),
               "contact_law_peak_tibia_alone_N": contact_law_peak(leg["m_tibia"], v0, leg),
               "min_ground_force_N": float(min(np.min(np.asarray(x["leg.F_ground"])) for x in runs.values())),
               "swing_hip_angle_error_max_deg": swing_err,
               "support_hip_force_rms_N": float(np.sqrt(np.mean((np.asarray(r["cyl_hip.F_hydraulic"])[stance]
                                                                 - np.asarray(r["ref_force.y"])[stance]) ** 2)))
               if stance.any() else math.nan,
               "body_height_after_liftoff_mm": float(r["leg.y_body"][-1] * 1e3), "body_weight_N": W}
    tol = {"min_ground_force_N": (0.0, 1e9), "touchdown_peak_step_change_pct": (-5.0, 5.0),
           "swing_hip_angle_error_max_deg": (0.0, 2.0), "touchdown_time_s": (0.1, 0.4),
           "liftoff_time_s": (1.5, 1.7)}
    dm, dt_ = _drop_checks(runs, leg, W)
    metrics.update(dm)
    tol.update(dt_)
    _phases_output(out, runs)
    return Outcome("support-phases", metrics, {k: None for k in metrics}, tol, master, step, wall,
                   (len(DROPS_MM) + 1) * stop, notes=PHASES_NOTES)


PHASES_NOTES = {
    "peak": "first touch-down, from the recorded F_ground (communication points); contact_law_*: the "
            "ground law alone on a rigid mass (the whole rig, or the tibia alone), landing at the "
            "measured impact velocity; dropNmm_peak_contact_law_N: the Hunt-Crossley law of leg_mechanics.c "
            "evaluated here on the recorded penetration and its rate (central differences) at the peak sample",
    "landing": "dropNmm_contact_changes_after_touchdown: contact changes after the first touch-down "
               "before the hoist pulls (1.5 s); 0 = lands and stays down",
    "ringing": "dropNmm_hip_ringing_after_stop_N: max |F_hip - its 25 ms moving mean| from 50 to 350 ms "
               "after the body reaches the slider's upper stop; checked below 10 % of body_weight_N",
    "knee_at_stop": "the knee force's swing of about +-1500 N at t = 1.8 s is the body hitting the slider's "
                    "upper stop (the hoist pulls it there after lift-off): the shock excites the knee's oil "
                    "column against the shank (dropNmm_knee_ringing_frequency_hz, about 130 Hz, the same at half "
                    "the step), which its pressure feedback damps within 50 ms (dropNmm_knee_force_swing_at_stop_N "
                    "in the first 50 ms, dropNmm_knee_ringing_after_stop_N after them, reported, not checked). A "
                    "rig whose body hits a stop at that speed rings the same way; the shock absorber "
                    "(d_slider_stop) sets its size",
    "bouncing_cause": "before this change the foot bounced 7 times (contact_changes 16): the knee, held by "
                      "paper 001's proportional valve (0.1 mm overlap, 37 Hz, 1.6 ms solenoid lag) whose "
                      "spool stays inside the overlap during the 25 ms contact, is a locked hydraulic "
                      "spring (about 4.5e5 N/m at the body) that returns 79 % of the impact velocity; "
                      "docs: ssp/systems/leg-support-phases/README.md"}


def _phases_output(out: Path, runs: dict) -> None:
    r = runs[20.0]
    t = r.time
    out.mkdir(parents=True, exist_ok=True)
    write_columns_csv(out / "results.csv", t, {c_: np.asarray(r[c_]) for c_ in (
        "leg.y_body", "leg.F_ground", "leg.contact", "leg.penetration", "switch.w", "leg.q_hip", "leg.q_knee",
        "cyl_hip.F_hydraulic", "cyl_knee.F_hydraulic", "ref_force.y")})
    plot(out / "support_phases.png", t, [
        ("body height [mm]", {f"y_body, drop {h:g} mm": np.asarray(x["leg.y_body"]) * 1e3
                              for h, x in runs.items() if len(x.time) == len(t)}, ""),
        ("force [N]", {"F_ground": r["leg.F_ground"], "F_hip": r["cyl_hip.F_hydraulic"],
                       "F_knee": r["cyl_knee.F_hydraulic"]}, ""),
        ("hip angle [deg]", {"q_hip": np.degrees(r["leg.q_hip"])}, ""),
        ("mode", {"contact": r["leg.contact"], "w (1 = force control)": r["switch.w"]}, "")],
        "support-phases: swing -> touch-down -> support -> lift-off (20 mm drop unless named)")


EXPERIMENTS = {"imc-identify": imc_identify, "imc-force": imc_force, "imc-epsilon": imc_epsilon,
               "support-phases": support_phases}
DEFAULTS_FROM = {**{n: "leg-support-imc" for n in EXPERIMENTS}, "support-phases": "leg-support-phases"}
