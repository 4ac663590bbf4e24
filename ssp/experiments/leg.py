"""The HyQ leg experiments of paper 001 (position control)."""
from __future__ import annotations

import contextlib
import math
from pathlib import Path

import numpy as np

from ..metrics import sine_fit, step_response
from .common import PAPER_COLOR, Outcome, RunContext, color, plot, save_figure, write_columns_csv

STEP_TIME = 0.1      # s: both references step here (ssp/systems/leg-position/ref_*.ssv)
DEG = math.pi / 180.0
# Table I read as volts per degree of error, in SI (the PID FMU's defaults)
TABLE_I = {"hip": (0.2 / DEG, 0.1 / DEG, 0.001 / DEG), "knee": (0.16 / DEG, 0.08 / DEG, 0.0016 / DEG)}


def step_specs(t, q, t0, q_start, q_end) -> dict:
    """Paper 001's step specs: rise time to 80 % (from the step), settling into +/-5 %, overshoot
    [%] (of the step); ssp/metrics.py step_response."""
    m = step_response(t, q, t0, q_end, start=q_start, band=0.05, rise=(None, 0.8))
    rise = m["rise_time_s"] if math.isfinite(m["rise_time_s"]) else math.inf
    return {"rise_time_s": rise, "settling_time_s": m["settling_time_s"], "overshoot_pct": m["overshoot_pct"]}


def leg_step(ctx: RunContext, master: str = "gauss-seidel", step: float = 2.5e-4) -> Outcome:
    """PID (and LQR, FL) step response of hip (+20 deg) and knee (-20 deg) (specs: rise 0.3 s, settling 0.5 s, overshoot <= 10 %)."""
    out = ctx.out_dir
    stop = 1.5
    run = ctx.simulate("leg-position", {}, stop, step, master)
    r = run.result
    t = r.time
    metrics, paper, tol = {}, {}, {}
    for j in ("hip", "knee"):
        ref = r[f"ref_{j}.y"]
        for k, v in step_specs(t, r[f"leg.q_{j}"], STEP_TIME, ref[0], ref[-1]).items():
            metrics[f"pid_{j}_{k}"] = v
        paper.update({f"pid_{j}_rise_time_s": 0.3, f"pid_{j}_settling_time_s": 0.5, f"pid_{j}_overshoot_pct": 10.0})
        tol.update({f"pid_{j}_rise_time_s": (0.0, 0.3), f"pid_{j}_settling_time_s": (0.0, 0.5),
                    f"pid_{j}_overshoot_pct": (0.0, 10.0)})
    # the LQR and FL loops on the same steps, held to the same specs
    others = {}
    for ctrl in ("lqr", "fl"):
        others[ctrl] = ctx.simulate(CONTROLLERS[ctrl], {}, stop, step, master)
        ro = others[ctrl].result
        for j in ("hip", "knee"):
            ref = ro[f"ref_{j}.y"]
            for k, v in step_specs(ro.time, ro[f"leg.q_{j}"], STEP_TIME, ref[0], ref[-1]).items():
                metrics[f"{ctrl}_{j}_{k}"] = v
            paper.update({f"{ctrl}_{j}_rise_time_s": 0.3, f"{ctrl}_{j}_settling_time_s": 0.5,
                          f"{ctrl}_{j}_overshoot_pct": 10.0})
            tol.update({f"{ctrl}_{j}_rise_time_s": (0.0, 0.3), f"{ctrl}_{j}_settling_time_s": (0.0, 0.5),
                        f"{ctrl}_{j}_overshoot_pct": (0.0, 10.0)})
    rl = others["lqr"].result
    # the same run with Table I's gains read per degree (the PID FMU's defaults): reported, not checked
    ov = {f"pid_{j}.{n}": g for j, gains in TABLE_I.items() for n, g in zip(("Kp", "Ki", "Kd"), gains)}
    with ctx.studied():   # off the design on purpose: its pressure peaks are a result, not a warning
        run_t1 = ctx.simulate("leg-position", ov, stop, step, master)
    r1 = run_t1.result
    for j in ("hip", "knee"):
        ref = r1[f"ref_{j}.y"]
        for k, v in step_specs(r1.time, r1[f"leg.q_{j}"], STEP_TIME, ref[0], ref[-1]).items():
            metrics[f"table1_gains_{j}_{k}"] = v
            paper[f"table1_gains_{j}_{k}"] = None
    out.mkdir(parents=True, exist_ok=True)
    write_columns_csv(out / "results.csv", t, {
        **{f"{j}.{k}": r[f"{c}"] for j in ("hip", "knee") for k, c in
           (("q_ref", f"ref_{j}.y"), ("q", f"leg.q_{j}"), ("u", f"pid_{j}.u"), ("pA", f"cyl_{j}.pA"),
            ("pB", f"cyl_{j}.pB"), ("F", f"cyl_{j}.F_piston"))},
        **{f"table1_gains.{j}.q": r1[f"leg.q_{j}"] for j in ("hip", "knee")},
        **{f"{c}.{j}.q": others[c].result[f"leg.q_{j}"] for c in others for j in ("hip", "knee")}})
    plot(out / "leg_step.png", t, [
        (f"{j} [deg]", {"reference [deg]": r[f"ref_{j}.y"] / DEG, "PID (tuned) [deg]": r[f"leg.q_{j}"] / DEG,
                         "LQR [deg]": rl[f"leg.q_{j}"] / DEG, "FL [deg]": others["fl"].result[f"leg.q_{j}"] / DEG,
                         "PID, Table I gains (per degree) [deg]": r1[f"leg.q_{j}"] / DEG}, "") for j in ("hip", "knee")] + [
        ("valve command [V]", {f"{j} (PID) [V]": r[f"pid_{j}.u"] for j in ("hip", "knee")}, "")],
        "leg-step: PID, LQR, FL; 20 deg steps at 0.1 s; paper 001's specifications in red",
        decorate=lambda axes: [_draw_step_specs(a, r[f"ref_{j}.y"] / DEG) for a, j in zip(axes, ("hip", "knee"))],
        drawn={k: v for k, v in paper.items() if tol.get(k) is not None})
    return Outcome("leg-step", metrics, paper, tol, master, step,
                   run.wall_time_s + run_t1.wall_time_s + sum(o.wall_time_s for o in others.values()), 4 * stop,
                   notes={"gains": "tuned set in ssp/systems/leg-position/pid_*.ssv (components/joint_pid/README.md); "
                                   "table1_gains_*: Table I read as V/deg (the PID FMU's defaults)",
                          "coupling": "valve-cylinder transmission lines sized for the 0.25 ms Jacobi step (0.5 ms chatters)"})


SPEC_RISE_S, SPEC_SETTLING_S, SPEC_OVERSHOOT_PCT, SPEC_BAND = 0.3, 0.5, 10.0, 0.05


def _draw_step_specs(ax, ref_deg) -> None:
    """Paper 001's step specifications on a joint's axis (a step from ref_deg[0] to ref_deg[-1] at
    STEP_TIME): 80 % of the step by 0.3 s (a marker), inside +-5 % from 0.5 s on (a band), at most
    10 % overshoot (a line)."""
    q0, q1 = float(ref_deg[0]), float(ref_deg[-1])
    d = q1 - q0
    ax.plot([STEP_TIME + SPEC_RISE_S], [q0 + 0.8 * d], marker="|", ms=14, mew=2, color=PAPER_COLOR, ls="none",
            label=f"spec: 80 % of the step by {SPEC_RISE_S:g} s (rise)")
    ax.plot([STEP_TIME, STEP_TIME + SPEC_RISE_S], [q0 + 0.8 * d] * 2, color=PAPER_COLOR, lw=0.8, ls=":")
    lo, hi = ax.get_xlim()
    x0 = (STEP_TIME + SPEC_SETTLING_S - lo) / (hi - lo)
    ax.axhspan(q1 - SPEC_BAND * abs(d), q1 + SPEC_BAND * abs(d), xmin=x0, xmax=1, color=PAPER_COLOR, alpha=0.15,
               label=f"spec: inside +-{SPEC_BAND * 100:g} % from {SPEC_SETTLING_S:g} s after the step (settling)")
    ax.axhline(q1 + SPEC_OVERSHOOT_PCT / 100 * d, color=PAPER_COLOR, ls="--", lw=0.9,
               label=f"spec: overshoot <= {SPEC_OVERSHOOT_PCT:g} % ({q1 + SPEC_OVERSHOOT_PCT / 100 * d:.1f} deg)")
    ax.set_xlim(lo, hi)


# controller -> SSP system with that controller in the loop (same plant, same wiring of the plant)
CONTROLLERS = {"pid": "leg-position", "lqr": "leg-position-lqr", "fl": "leg-position-fl"}
AMPLITUDE = 20.0 * DEG
# paper 001, finding (1): "LQR and PID have comparable performance" at 1 Hz, read as the LQR's RMS
# tracking error within a factor COMPARABLE of the PID's on each joint
COMPARABLE = 1.5


def lqr_full_state() -> dict:
    """Overrides of the LQR's full-state design (components/lqr/lqr_full_state.ssv, design_lqr.py):
    state feedback on q, dq and F as in the paper; reported next to the default slow-subsystem design."""
    from ..reader import read_ssv
    path = Path(__file__).resolve().parents[2] / "components" / "lqr" / "lqr_full_state.ssv"
    return {f"lqr.{k}": v for k, v in read_ssv(path).items()}



def _sine_run(ctx: RunContext, system, f, master, step, periods=2, settle=1.0, amplitude=AMPLITUDE, extra=None):
    ov = dict(extra or {})
    for j in ("hip", "knee"):
        ov.update({f"ref_{j}.step_height": 0.0, f"ref_{j}.sine_amplitude": amplitude,
                   f"ref_{j}.sine_freq": f, f"ref_{j}.sine_start": STEP_TIME})
    stop = STEP_TIME + settle + periods / f
    stop = round(stop / step) * step
    run = ctx.simulate(system, ov, stop, step, master)
    r = run.result
    win = r.time >= stop - periods / f - 1e-12
    res = {}
    for j in ("hip", "knee"):
        t, q, ref = r.time[win], r[f"leg.q_{j}"][win], r[f"ref_{j}.y"][win]
        _, ph_q = sine_fit(t - STEP_TIME, q, f)
        _, ph_r = sine_fit(t - STEP_TIME, ref, f)
        lag = math.degrees((ph_r - ph_q + math.pi) % (2 * math.pi) - math.pi)
        res[j] = {"rms_error_deg": float(np.sqrt(np.mean((q - ref) ** 2))) / DEG, "phase_deg": lag}
    return res, run, r


def leg_sine(ctx: RunContext, master: str = "gauss-seidel", step: float = 2.5e-4) -> Outcome:
    """1 Hz, 20 deg sines on both joints: RMS tracking error and phase delay of each controller."""
    out = ctx.out_dir
    metrics, paper, tol, wall, sim_s = {}, {}, {}, 0.0, 0.0
    cols, t_plot = {}, None
    for ctrl, system in CONTROLLERS.items():
        res, run, r = _sine_run(ctx, system, 1.0, master, step)
        wall += run.wall_time_s
        sim_s += r.time[-1]
        t_plot = r.time
        for j, m in res.items():
            for k, v in m.items():
                metrics[f"{ctrl}_{j}_{k}"] = v
                paper[f"{ctrl}_{j}_{k}"] = None
            cols[f"{ctrl}.{j}.q"] = r[f"leg.q_{j}"]
            cols.setdefault(f"ref.{j}", r[f"ref_{j}.y"])
    # the LQR's full-state design (the paper's state-feedback structure), reported, not checked
    res, run, r = _sine_run(ctx, CONTROLLERS["lqr"], 1.0, master, step, extra=lqr_full_state())
    wall += run.wall_time_s
    sim_s += r.time[-1]
    for j, m in res.items():
        for k, v in m.items():
            metrics[f"lqr_full_state_{j}_{k}"] = v
            paper[f"lqr_full_state_{j}_{k}"] = None
    # paper 001's finding (1), checked: PID and LQR comparable at 1 Hz
    for c in ("lqr", "lqr_full_state"):
        for j in ("hip", "knee"):
            metrics[f"{c}_over_pid_{j}_rms_error"] = metrics[f"{c}_{j}_rms_error_deg"] / metrics[f"pid_{j}_rms_error_deg"]
            paper[f"{c}_over_pid_{j}_rms_error"] = None
    metrics["pid_lqr_comparable_at_1hz"] = float(all(
        1.0 / COMPARABLE <= metrics[f"lqr_over_pid_{j}_rms_error"] <= COMPARABLE for j in ("hip", "knee")))
    paper["pid_lqr_comparable_at_1hz"], tol["pid_lqr_comparable_at_1hz"] = 1.0, (1.0, 1.0)
    out.mkdir(parents=True, exist_ok=True)
    write_columns_csv(out / "results.csv", t_plot, cols)
    plot(out / "leg_sine.png", t_plot, [
        (f"{j} [deg]", {"reference [deg]": cols[f"ref.{j}"] / DEG,
                        **{f"{c} [deg]": cols[f"{c}.{j}.q"] / DEG for c in CONTROLLERS}}, "") for j in ("hip", "knee")],
        "leg-sine: 1 Hz, 20 deg")
    return Outcome("leg-sine", metrics, paper, tol, master, step, wall, sim_s,
                   notes={"phase_deg": "phase delay of the joint angle behind the reference at the reference "
                                       "frequency, from a least-squares sine fit over the last 2 periods",
                          "controllers": list(CONTROLLERS),
                          "lqr": "default gains: LQR on the slow subsystem (components/lqr/README.md)",
                          "lqr_full_state": "the LQR's full-state design, lqr_full_state.ssv (reported)",
                          "pid_lqr_comparable_at_1hz": f"LQR / PID RMS error within 1/{COMPARABLE} .. {COMPARABLE} "
                                                       "on both joints (paper 001, finding 1)"})


PHASE_FREQS = (0.5, 1.0, 2.0, 3.0, 4.0)
# The phase sweep is a small-signal (Bode-style) measurement: 10 deg keeps every controller's
# valve out of its limits up to 4 Hz (at 20 deg FL's hip command saturates at 4 Hz and its
# lag jumps from 14 to 85 deg, an amplitude effect, not a phase property); leg-sine keeps 20 deg.
PHASE_AMPLITUDE = 10.0 * DEG


def leg_phase(ctx: RunContext, master: str = "gauss-seidel", step: float = 2.5e-4) -> Outcome:
    """Phase delay of joint angle behind the reference, 0.5 to 4 Hz, for each controller (Bode-style plot)."""
    out = ctx.out_dir
    metrics, wall, sim_s = {}, 0.0, 0.0
    table = {}
    runs = {**{c: (s_, None) for c, s_ in CONTROLLERS.items()},
            "lqr_full_state": (CONTROLLERS["lqr"], lqr_full_state())}
    for ctrl, (system, extra) in runs.items():
        for f in PHASE_FREQS:
            res, run, r = _sine_run(ctx, system, f, master, step, periods=2, settle=0.6, amplitude=PHASE_AMPLITUDE,
                                    extra=extra)
            wall += run.wall_time_s
            sim_s += r.time[-1]
            for j in ("hip", "knee"):
                key = f"{ctrl}_{j}_phase_deg_{f:g}hz".replace(".", "p")
                metrics[key] = res[j]["phase_deg"]
                table[(ctrl, j, f)] = res[j]["phase_deg"]
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5), sharey=True)
    for a, j in zip(ax, ("hip", "knee")):
        for ctrl in runs:
            a.semilogx(PHASE_FREQS, [table[(ctrl, j, f)] for f in PHASE_FREQS], "o-", label=f"{ctrl} [deg]",
                       color=color(ctrl))
        a.set_xticks(PHASE_FREQS, [f"{f:g}" for f in PHASE_FREQS])   # plain labels, no 3x10^0
        a.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        a.set_title(j)
        a.set_xlabel("frequency [Hz]")
        a.grid(True, which="both", alpha=0.3)
    ax[0].set_ylabel("phase delay [deg]")
    ax[0].legend()
    fig.tight_layout()
    save_figure(fig, out / "leg_phase.png")
    rows = np.array([[f] + [table[(c, j, f)] for c in runs for j in ("hip", "knee")] for f in PHASE_FREQS])
    header = ",".join(["frequency_hz"] + [f"{c}.{j}.phase_deg" for c in runs for j in ("hip", "knee")])
    np.savetxt(out / "results.csv", rows, delimiter=",", header=header, comments="", fmt="%.17g")
    # paper 001's findings (2) and (3), checked.  (2) "at higher frequencies LQR has a larger phase
    # delay than the PID": at the highest frequency LQR lags PID, by more than at the lowest, on both
    # joints (the gap at every frequency is reported: lqr_minus_pid_*).  (3) FL has the smallest phase
    # delay (in magnitude) at every frequency.
    gaps = {j: [table[("lqr", j, f)] - table[("pid", j, f)] for f in PHASE_FREQS] for j in ("hip", "knee")}
    for c in ("lqr", "lqr_full_state"):
        for j in ("hip", "knee"):
            for f in PHASE_FREQS:
                metrics[f"{c}_minus_pid_{j}_phase_deg_{f:g}hz".replace(".", "p")] = table[(c, j, f)] - table[("pid", j, f)]
    metrics["lqr_lags_pid_more_at_higher_frequency"] = float(all(
        g[-1] > 0 and g[-1] > g[0] for g in gaps.values()))
    metrics["fl_smallest_phase_delay_every_frequency"] = float(all(
        abs(table[("fl", j, f)]) < min(abs(table[("pid", j, f)]), abs(table[("lqr", j, f)]))
        for j in ("hip", "knee") for f in PHASE_FREQS))
    paper = {k: None for k in metrics}
    tol = {}
    for k in ("lqr_lags_pid_more_at_higher_frequency", "fl_smallest_phase_delay_every_frequency"):
        paper[k], tol[k] = 1.0, (1.0, 1.0)
    return Outcome("leg-phase", metrics, paper, tol, master, step, wall, sim_s,
                   notes={"frequencies_hz": list(PHASE_FREQS), "amplitude_deg": PHASE_AMPLITUDE / DEG})


ROBUSTNESS = ("beta_eff", "Kd", "m_femur", "m_tibia")   # controller-model parameters put off by +-20 %


def _triple_pole_gains(w_hip: float, w_knee: float) -> dict:
    """Gains of eq. 13 placing the error dynamics (e3 + k_a e2 + k_d e1 + k_p e = 0, ei the i-th
    derivative) at a triple pole -w: k_a = 3 w, k_d = 3 w^2, k_p = w^3."""
    return {f"fl.k{i}{k}": v for i, w in (("1", w_hip), ("2", w_knee))
            for k, v in (("a", 3.0 * w), ("d", 3.0 * w * w), ("p", w ** 3))}


def _fl_model_defaults() -> dict:
    from hydroleg.fmus import table
    return table.defaults("FeedbackLinearisation")


def leg_fl_robustness(ctx: RunContext, master: str = "gauss-seidel", step: float = 2.5e-4) -> Outcome:
    """FL with its model's bulk modulus, flow gain and masses off by +-20 %: 1 Hz sine RMS error, modified vs theoretical."""
    out = ctx.out_dir
    defaults = _fl_model_defaults()
    forms = {"modified": {},
             # eq. 13 with Table II's theoretical gains (components/feedback_linearisation/fl_theoretical.ssv)
             "theoretical": {"fl.modified": False, "fl.k1a": 10.0, "fl.k1d": 2e4, "fl.k1p": 7e5,
                             "fl.k2a": 10.0, "fl.k2d": 1e3, "fl.k2p": 1e7, "fl.k_jerk_ref": 1.0},
             # eq. 13 with a triple pole at -w (w = 130 / 180 rad/s hip / knee), the gains that make the
             # theoretical law track our plant (fl_theoretical_tuned.ssv)
             "theoretical_tuned": {"fl.modified": False, **_triple_pole_gains(130.0, 180.0), "fl.k_jerk_ref": 0.0}}
    cases = {"nominal": {}}
    for name in ROBUSTNESS:
        for f in (0.8, 1.2):
            cases[f"{name}_{'minus' if f < 1 else 'plus'}20"] = {f"fl.{name}": defaults[name] * f}
    metrics, wall, sim_s = {}, 0.0, 0.0
    for form, fov in forms.items():
        for case, cov in cases.items():
            ov = {**fov, **cov}
            for j in ("hip", "knee"):
                ov.update({f"ref_{j}.step_height": 0.0, f"ref_{j}.sine_amplitude": AMPLITUDE,
                           f"ref_{j}.sine_freq": 1.0, f"ref_{j}.sine_start": STEP_TIME})
            stop = round((STEP_TIME + 1.0 + 2.0) / step) * step
            # the model errors and the theoretical laws are off the design on purpose (studied)
            with ctx.studied() if (form, case) != ("modified", "nominal") else contextlib.nullcontext():
                run = ctx.simulate("leg-position-fl", ov, stop, step, master)
            wall += run.wall_time_s
            sim_s += stop
            r = run.result
            win = r.time >= stop - 2.0 - 1e-12
            err = max(float(np.sqrt(np.mean((r[f"leg.q_{j}"][win] - r[f"ref_{j}.y"][win]) ** 2))) / DEG
                      for j in ("hip", "knee"))
            metrics[f"{form}_{case}_rms_error_deg"] = err
        worst = max(metrics[f"{form}_{case}_rms_error_deg"] for case in cases if case != "nominal")
        metrics[f"{form}_worst_rms_error_deg"] = worst
        metrics[f"{form}_degradation_ratio"] = worst / metrics[f"{form}_nominal_rms_error_deg"]
    # paper 001: the theoretical FL degrades under parameter error more than the modified one.
    # Judged on the tuned theoretical gains: with Table II's (not Hurwitz) it fails already nominally.
    metrics["theoretical_over_modified_degradation"] = (metrics["theoretical_tuned_degradation_ratio"]
                                                        / metrics["modified_degradation_ratio"])
    out.mkdir(parents=True, exist_ok=True)
    rows = sorted(cases)
    with open(out / "results.csv", "w") as fh:
        fh.write("case," + ",".join(f"{f}_rms_error_deg" for f in forms) + "\n")
        for c in rows:
            fh.write(c + "," + ",".join(repr(metrics[f"{f}_{c}_rms_error_deg"]) for f in forms) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 3.5))
    x = np.arange(len(rows))
    for i, f in enumerate(forms):
        ax.bar(x + (i - 0.5) * 0.4, [metrics[f"{f}_{c}_rms_error_deg"] for c in rows], 0.4, label=f)
    ax.set_xticks(x, rows, rotation=45, ha="right", fontsize=7)
    ax.set_ylabel("1 Hz sine RMS error [deg]")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, out / "fl_robustness.png")
    # the finding is checked, not a nominal accuracy of eq. 13: it tracks only at gains where it
    # chatters between the +-10 V limits (components/feedback_linearisation/README.md)
    tol = {"theoretical_over_modified_degradation": (1.0, 1e9), "modified_nominal_rms_error_deg": (0.0, 2.0)}
    return Outcome("leg-fl-robustness", metrics, {k: None for k in metrics}, tol, master, step, wall, sim_s,
                   notes={"cases": "controller-model parameter x 0.8 / x 1.2, plant unchanged; worse of hip and knee",
                          "theoretical": "eq. 13 with Table II's theoretical gains, which are unstable as printed "
                                         "(ka kd < kp on both joints): it fails already at the nominal model",
                          "theoretical_tuned": "eq. 13 with a triple pole at -130 / -180 rad/s (hip / knee): "
                                               "k_a = 3w, k_d = 3w^2, k_p = w^3 (fl_theoretical_tuned.ssv)",
                          "degradation_ratio": "worst / nominal RMS error over the 8 off-model cases"})


EXPERIMENTS = {"leg-step": leg_step, "leg-sine": leg_sine, "leg-phase": leg_phase,
               "leg-fl-robustness": leg_fl_robustness}
# Gauss-Seidel: its power bonds close (energy residuals ~1e-5 of the energy transferred, and
# 0.05 % NRMSE against the monolithic reference); Jacobi at 0.25 ms creates 1-3 % of the energy
# at the cylinder rods, above the 1 % energy tolerance (docs/energy.md)
DEFAULTS_FROM = {n: "leg-position" for n in EXPERIMENTS}   # run at leg-position's defaults (its -lqr, -fl twins: the same)
