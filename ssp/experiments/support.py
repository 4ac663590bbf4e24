"""Paper 000's support-phase hip force control: imc-identify, imc-force, imc-epsilon.

The rig (ssp/systems/leg-support-*): the HyQ leg on a vertical body slider, foot on
the ground (support_rigid by default, the elastic pad by overrides), the knee held by
its PID, the hip actuator (servo valve) force controlled on the cylinder's hydraulic
force F = Ap pA - alpha Ap pB by

  pid           ForceController (the PID baseline, no compensators)
  imc           IMC -> VelocityCompensator -> FlowCompensator
  improved_imc  ImprovedIMC -> VelocityCompensator -> FlowCompensator

Force reference: F0 + A sin(2 pi f (t - t_s)), F0 = 300 N, A = 200 N, from t_s = 0.5 s;
lag and amplitude error from the fundamental over the last whole periods.
Default master: Gauss-Seidel at 0.25 ms (the controller chain is computed in one
controller task: the sampled controller first, then the compensators and the valve in
the same step; the lines' delay stays the step, as in leg-position).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from .common import Outcome, plot, simulate, write_columns_csv

ROOT = Path(__file__).resolve().parents[2]
SYSTEMS = {"pid": "leg-support-pid", "imc": "leg-support-imc", "improved_imc": "leg-support-improved-imc"}
TEST_FREQUENCY_HZ = 9.0     # where our PID lags about as much as the paper's (36 deg)
SWEEP_HZ = (3.0, 6.0, 9.0, 12.0, 15.0)
F0, AMPLITUDE, SETTLE = 300.0, 200.0, 0.5
STEP = 2.5e-4
EPSILONS = (0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
MODEL_ERRORS = {"nominal": 1.0, "model_gain_x0p67": 1.0 / 1.5, "model_gain_x1p5": 1.5}


def _leg_defaults() -> dict:
    from fmus import table
    return {v.name: v.start for v in table.load(ROOT / "components" / "leg_mechanics" / "LegMechanics.toml").parameters}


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


def fundamental(t, x, f) -> complex:
    return complex(x @ np.sin(2 * math.pi * f * t), x @ np.cos(2 * math.pi * f * t))


def sine_run(ctrl: str, f: float, master: str, step: float, overrides: dict | None = None,
             periods: int | None = None):
    """Lag [deg], amplitude error [%], RMS error [N] and the run of one sine test."""
    n = periods or max(3, int(round(f * 0.5)))
    stop = round((SETTLE + (n + 1) / f) / step) * step
    ov = {"ref_force.offset": F0, "ref_force.sine_amplitude": AMPLITUDE, "ref_force.sine_freq": f,
          "ref_force.sine_start": SETTLE, **(overrides or {})}
    run = simulate(SYSTEMS[ctrl], ov, stop, step, master)
    r = run.result
    w = r.time >= stop - n / f - 1e-12
    t = r.time[w] - SETTLE
    ref, F = r["ref_force.y"][w], r["cyl_hip.F_hydraulic"][w]
    R, Y = fundamental(t, ref - ref.mean(), f), fundamental(t, F - F.mean(), f)
    lag = math.degrees(np.angle(R) - np.angle(Y))
    lag = (lag + 180.0) % 360.0 - 180.0
    return lag, (abs(Y) / abs(R) - 1.0) * 100.0, float(np.sqrt(np.mean((F - ref) ** 2))), run


# ------------------------------------------------------------------ imc-identify
def imc_identify(out: Path, master: str = "gauss-seidel", step: float = STEP) -> Outcome:
    """Least-squares model of the flow- and velocity-compensated hip force loop (paper 000, sec. 3.2).

    Data: the leg-support-imc system closed by a deliberately slow IMC (model 5e5 N/V,
    0.5 s, lambda 20 ms), a 200 N step and a 150 N, 7 Hz sine on the reference; the
    controller's command u and the force F at its 1 ms samples.  Fits: the first-order
    ARX of identify.py, and its tau -> inf limit (an integrator, y_{k+1} - y_k = b u_{k-d}),
    d = 0..4 samples of delay, the best kept.  The stored IMC models
    (ssp/systems/leg-support-*imc/force_ctrl.ssv) must be this identification."""
    sys.path.insert(0, str(ROOT / "components" / "imc"))
    from identify import as_first_order, fit_first_order, fit_integrator, parameter_set
    stop = 1.5
    ov = {"force_ctrl.K_m": 5e5, "force_ctrl.tau_m": 0.5, "force_ctrl.lambda": 0.02,
          "ref_force.offset": F0, "ref_force.step_height": 200.0, "ref_force.step_time": 0.3,
          "ref_force.sine_amplitude": 150.0, "ref_force.sine_freq": 7.0, "ref_force.sine_start": 0.5}
    run = simulate(SYSTEMS["imc"], ov, stop, step, master)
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
def imc_force(out: Path, master: str = "gauss-seidel", step: float = STEP) -> Outcome:
    """Sinusoidal hip force tracking on rigid and elastic support: PID vs IMC vs improved IMC."""
    metrics: dict[str, float] = {"test_frequency_hz": TEST_FREQUENCY_HZ}
    paper, tol = {"test_frequency_hz": None}, {}
    wall = sim = 0.0
    cols, t_plot = {}, None
    for ctrl in SYSTEMS:
        for sup, ov in supports().items():
            lag, amp, rms, run = sine_run(ctrl, TEST_FREQUENCY_HZ, master, step, ov)
            wall += run.wall_time_s
            sim += run.stop
            metrics[f"{ctrl}_{sup}_phase_lag_deg"] = lag
            metrics[f"{ctrl}_{sup}_amplitude_error_pct"] = amp
            metrics[f"{ctrl}_{sup}_rms_error_N"] = rms
            paper[f"{ctrl}_{sup}_phase_lag_deg"] = {"pid": 36.0, "imc": 18.0, "improved_imc": 7.0}[ctrl]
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
            lag, amp, _, run = sine_run(ctrl, f, master, step)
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
        (f"{sup}: hip force [N]", {"F_ref": cols["F_ref"], **{c: cols[f"{c}_{sup}.F_hip"] for c in SYSTEMS
                                                                 if f"{c}_{sup}.F_hip" in cols}}, "")
        for sup in supports()], f"imc-force: {F0:g} + {AMPLITUDE:g} sin(2 pi {TEST_FREQUENCY_HZ:g} Hz t) N")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for ctrl in SYSTEMS:
        ax.plot(SWEEP_HZ, [sweep[(ctrl, f)] for f in SWEEP_HZ], "o-", label=ctrl)
    ax.axvline(TEST_FREQUENCY_HZ, color="k", lw=0.8, ls=":")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("phase lag [deg]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "phase_lag_vs_frequency.png", dpi=110)
    plt.close(fig)
    return Outcome("imc-force", metrics, paper, tol, master, step, wall, sim,
                   notes={"reference": f"{F0:g} N + {AMPLITUDE:g} N sine from {SETTLE:g} s",
                          "force": "cyl_hip.F_hydraulic (Ap pA - alpha Ap pB)",
                          "test_frequency": "where the PID baseline lags about 36 deg (the paper gives no frequency)",
                          "supports": {k: v for k, v in supports().items()}})


# ------------------------------------------------------------------- imc-epsilon
def imc_epsilon(out: Path, master: str = "gauss-seidel", step: float = STEP) -> Outcome:
    """Improved IMC's coefficient epsilon: tracking error at the test frequency, with the
    exact (identified) model and with its gain off by x1.5 and x0.67 (robustness)."""
    stored = _ssv(ROOT / "ssp" / "systems" / "leg-support-improved-imc" / "force_ctrl.ssv")
    metrics, wall, sim = {}, 0.0, 0.0
    rows = []
    for eps in EPSILONS:
        row = [eps]
        for name, g in MODEL_ERRORS.items():
            ov = {"force_ctrl.epsilon": eps, "force_ctrl.K_m": stored["K_m"] * g}
            lag, amp, rms, run = sine_run("improved_imc", TEST_FREQUENCY_HZ, master, step, ov)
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
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
    for j, name in enumerate(MODEL_ERRORS):
        ax[0].plot(EPSILONS, [r[1 + 3 * j] for r in rows], "o-", label=name)
        ax[1].plot(EPSILONS, [r[3 + 3 * j] for r in rows], "o-", label=name)
    ax[0].set_ylabel("RMS tracking error [N]")
    ax[1].set_ylabel("amplitude error [%]")
    for a in ax:
        a.set_xlabel("epsilon")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "epsilon.png", dpi=110)
    plt.close(fig)
    return Outcome("imc-epsilon", metrics, {k: None for k in metrics}, {}, master, step, wall, sim,
                   notes={"test_frequency_hz": TEST_FREQUENCY_HZ,
                          "model_errors": "the IMC model's gain K_m x 1/1.5 and x 1.5, plant unchanged"})


EXPERIMENTS = {"imc-identify": imc_identify, "imc-force": imc_force, "imc-epsilon": imc_epsilon}
DEFAULT_MASTER = {n: "gauss-seidel" for n in EXPERIMENTS}
DEFAULT_STEP = {n: STEP for n in EXPERIMENTS}
