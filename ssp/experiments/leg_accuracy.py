"""Co-simulation accuracy of leg-position against its monolithic reference.

The leg-step scenario (the SSP's own references: +20 deg hip, -20 deg knee at
0.1 s), 1.0 s, run in the co-simulation with the Jacobi, Gauss-Seidel and iterative
masters at the communication steps STEPS, and once in the monolithic
reference ssp/references/leg_system.py (one stiff ODE of the plant with
lumped hoses, sampled parts at Ts = 1 ms without communication delay).  For
each step h the TLM impedances of valve_* and cyl_* are set to
Zc = beta_eff h / V_hose = 8e8 h / 2e-6, so that the line of delay h carries
the hose volume 2e-6 m^3 the reference lumps into the chambers.

Metric: joint-angle NRMSE = RMS(q_cosim - q_ref) / peak-to-peak(q_ref) x 100
at the reference's samples, the worse of hip and knee.
"""
from __future__ import annotations

import time

import numpy as np

from hydroleg.ssp.references.leg_system import JOINTS, simulate_monolithic

from .common import Outcome, RunContext, nrmse_pct, plot, write_columns_csv

STOP = 1.0
STEPS = (2.5e-4, 1.25e-4)
MASTERS = ("jacobi", "gauss-seidel", "iterative")
BETA_EFF = 8.0e8     # Pa: the cylinder's beta_eff (TOML default, not overridden by the .ssv)
V_HOSE = 2.0e-6      # m^3: the cylinder's default hose volume, carried by the line in the SSP
DEG = np.pi / 180.0


def tlm_overrides(h: float) -> dict:
    zc = BETA_EFF * h / V_HOSE
    return {f"{c}_{j}.{z}": zc for c in ("valve", "cyl") for j in JOINTS for z in ("Zc_A", "Zc_B")}


def plain_overrides() -> dict:
    """The lumped counterpart of the transmission lines: plain valve-cylinder exchange with the
    hose volume V_HOSE in the chambers (what the monolithic references model)."""
    ov = {f"{c}_{j}.tlm": False for c in ("cyl", "valve") for j in JOINTS}
    ov.update({f"cyl_{j}.V_hose{side}": V_HOSE for j in JOINTS for side in "AB"})
    return ov


def _key(master: str, step: float) -> str:
    return f"{master.replace('-', '_')}_{step:g}".replace(".", "p").replace("-", "m")


def joint_nrmse(result, ref: dict) -> dict:
    """NRMSE [%] of each joint angle at the reference's sample times."""
    t = np.asarray(result.time)
    idx = np.searchsorted(t, ref["time"] - 1e-9)
    if idx[-1] >= len(t) or np.max(np.abs(t[idx] - ref["time"])) > 1e-9:
        raise ValueError("the co-simulation grid does not contain the reference's sample times")
    return {j: nrmse_pct(np.asarray(result[f"leg.q_{j}"])[idx], ref[f"leg.q_{j}"]) for j in JOINTS}


def leg_cosim_accuracy(ctx: RunContext, master: str = "jacobi", step: float = 2.5e-4) -> Outcome:
    """NRMSE of the co-simulated joint angles against the monolithic reference (leg-step, 1 s)."""
    out = ctx.out_dir
    t0 = time.perf_counter()
    ref = simulate_monolithic(STOP)
    wall_ref = time.perf_counter() - t0
    steps = tuple(dict.fromkeys((step,) + STEPS))
    masters = tuple(dict.fromkeys((master,) + MASTERS))
    metrics, runs, wall, sim_s = {}, {}, wall_ref, STOP
    for m in masters:
        for h in steps:
            with ctx.studied():   # the steps and masters that break the coupling are the study
                run = ctx.simulate("leg-position", tlm_overrides(h), STOP, h, m)
            wall += run.wall_time_s
            sim_s += STOP
            e = joint_nrmse(run.result, ref)
            runs[(m, h)] = (run.result, e)
            metrics[f"nrmse_pct_{_key(m, h)}"] = max(e.values())
            for j in JOINTS:
                metrics[f"nrmse_pct_{_key(m, h)}_{j}"] = e[j]
    for m in MASTERS:
        metrics[f"nrmse_pct_{m.replace('-', '_')}"] = max(runs[(m, step)][1].values())
    tol = {"nrmse_pct_jacobi": (0.0, 1.0)}
    paper = {k: None for k in metrics}

    out.mkdir(parents=True, exist_ok=True)
    t = ref["time"]
    cols = {}
    for j in JOINTS:
        cols[f"ref.{j}.q_ref"] = ref[f"ref_{j}.y"]
        cols[f"monolithic.{j}.q"] = ref[f"leg.q_{j}"]
        for (m, h), (r, _) in runs.items():
            idx = np.searchsorted(np.asarray(r.time), t - 1e-9)
            cols[f"{_key(m, h)}.{j}.q"] = np.asarray(r[f"leg.q_{j}"])[idx]
    write_columns_csv(out / "results.csv", t, cols)
    series = []
    for j in JOINTS:
        series.append((f"{j} [deg]", {"reference": ref[f"ref_{j}.y"] / DEG,
                                      "monolithic": ref[f"leg.q_{j}"] / DEG,
                                      **{f"{m} {h * 1e3:g} ms": cols[f"{_key(m, h)}.{j}.q"] / DEG
                                         for (m, h) in runs}}, ""))
        series.append((f"{j}: cosim - mono [deg]",
                       {f"{m} {h * 1e3:g} ms": (cols[f"{_key(m, h)}.{j}.q"] - ref[f"leg.q_{j}"]) / DEG
                        for (m, h) in runs}, ""))
    plot(out / "leg_cosim_accuracy.png", t, series,
         "leg-cosim-accuracy: co-simulation vs monolithic reference (leg-step)")
    return Outcome("leg-cosim-accuracy", metrics, paper, tol, master, step, wall, sim_s, notes={
        "reference": "ssp/references/leg_system.py: one Radau ODE of the plant (valves, cylinders, leg) with "
                     "lumped hoses V_hose = 2e-6 m^3 instead of the TLM lines; SignalSource, ButterworthFilter "
                     "and PID C cores sampled at Ts = 1 ms, no delay between them, commands held (ZOH)",
        "tlm": "Zc_A = Zc_B = beta_eff h / V_hose for each communication step h (line volume = hose volume)",
        "metric": "RMS(q_cosim - q_ref) / ptp(q_ref) x 100 at the 1 ms samples, the worse of hip and knee; "
                  "nrmse_pct_jacobi / nrmse_pct_gauss_seidel / nrmse_pct_iterative at the default step",
        "jacobi_floor": "Jacobi puts one communication step between filter and PID, so the PID at t_k sees the "
                        "filter sample of t_(k-1): a 1 ms measurement delay that does not shrink with h",
        "reference_wall_time_s": wall_ref})


EXPERIMENTS = {"leg-cosim-accuracy": leg_cosim_accuracy}
DEFAULT_MASTER = {n: "jacobi" for n in EXPERIMENTS}
DEFAULT_STEP = {n: 2.5e-4 for n in EXPERIMENTS}
