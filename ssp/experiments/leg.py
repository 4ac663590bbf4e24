"""The HyQ leg experiments of paper 001 (position control)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .common import Outcome, plot, simulate, write_columns_csv

STEP_TIME = 0.1      # s: both references step here (ssp/systems/leg-position/ref_*.ssv)
DEG = math.pi / 180.0
# Table I read as volts per degree of error, in SI (the PID FMU's defaults)
TABLE_I = {"hip": (0.2 / DEG, 0.1 / DEG, 0.001 / DEG), "knee": (0.16 / DEG, 0.08 / DEG, 0.0016 / DEG)}


def step_specs(t, q, t0, q_start, q_end) -> dict:
    """Paper 001's step specs: rise time to 80 %, settling into +/-5 %, overshoot [%] (of the step)."""
    y = (q - q_start) / (q_end - q_start)
    i0 = int(np.searchsorted(t, t0 - 1e-12))
    yy, tt = y[i0:], t[i0:]
    rise = float(tt[np.argmax(yy >= 0.8)] - t0) if yy.max() >= 0.8 else math.inf
    outside = np.nonzero(np.abs(yy - 1.0) > 0.05)[0]
    if len(outside) == 0:
        settle = 0.0
    elif outside[-1] + 1 < len(tt):
        settle = float(tt[outside[-1] + 1] - t0)
    else:
        settle = math.inf          # still outside the band at the end of the run
    return {"rise_time_s": rise, "settling_time_s": settle, "overshoot_pct": max(0.0, float(yy.max() - 1.0) * 100)}


def leg_step(out: Path, master: str = "jacobi", step: float = 5e-4) -> Outcome:
    """PID step response of hip (+20 deg) and knee (-20 deg) (paper: rise 0.3 s, settling 0.5 s, overshoot <= 10 %)."""
    stop = 1.5
    run = simulate("leg-position", {}, stop, step, master)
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
    # the same run with Table I's gains read per degree (the PID FMU's defaults): reported, not checked
    ov = {f"pid_{j}.{n}": g for j, gains in TABLE_I.items() for n, g in zip(("Kp", "Ki", "Kd"), gains)}
    run_t1 = simulate("leg-position", ov, stop, step, master)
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
        **{f"table1_gains.{j}.q": r1[f"leg.q_{j}"] for j in ("hip", "knee")}})
    plot(out / "leg_step.png", t, [
        (f"{j} [deg]", {"reference": r[f"ref_{j}.y"] / DEG, "tuned PID": r[f"leg.q_{j}"] / DEG,
                         "Table I gains (per degree)": r1[f"leg.q_{j}"] / DEG}, "") for j in ("hip", "knee")] + [
        ("valve command [V]", {f"{j}": r[f"pid_{j}.u"] for j in ("hip", "knee")}, "")],
        "leg-step: PID, 20 deg steps at 0.1 s")
    return Outcome("leg-step", metrics, paper, tol, master, step, run.wall_time_s + run_t1.wall_time_s, 2 * stop,
                   notes={"gains": "tuned set in ssp/systems/leg-position/pid_*.ssv (components/joint_pid/README.md); "
                                   "table1_gains_*: Table I read as V/deg (the PID FMU's defaults)",
                          "coupling": "valve-cylinder transmission lines sized for the 0.5 ms Jacobi step"})


EXPERIMENTS = {"leg-step": leg_step}
DEFAULT_MASTER = {"leg-step": "jacobi"}
DEFAULT_STEP = {"leg-step": 5e-4}
