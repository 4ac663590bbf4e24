"""Studies run as sweeps on dask (hydroleg.ssp.sweeps): Monte Carlo over model errors.

Their metrics come from the rows in case order (the Latin hypercube is seeded): they do not
depend on the number of workers or on the order the cases finish in."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..master import CosimError
from .common import Outcome, RunContext, save_figure
from .leg import AMPLITUDE, DEG, ROBUSTNESS, STEP_TIME, _fl_model_defaults, _triple_pole_gains

FL_SAMPLES = 20       # Latin hypercube points per law (the same points for both laws: paired)
FL_SAMPLES_FULL = 1000   # hydroleg run --full (a cluster)
FL_SEED = 15
FL_WINDOW = 1.0       # s of the 1 Hz sine the RMS error is taken over (the last second)
FL_STOP = STEP_TIME + 0.5 + FL_WINDOW
# the laws compared: the modified one (the FMU's defaults) and eq. 13, the theoretical one, with
# the gains that make it track our plant (a triple pole at -130 / -180 rad/s; leg-fl-robustness)
FL_LAWS = {"modified": {},
           "theoretical": {"fl.modified": False, **_triple_pole_gains(130.0, 180.0), "fl.k_jerk_ref": 0.0}}


def _fl_samples(ctx: RunContext) -> int:
    return FL_SAMPLES_FULL if ctx.sweeps.full else FL_SAMPLES


def _sine_reference() -> dict:
    ov = {}
    for j in ("hip", "knee"):
        ov.update({f"ref_{j}.step_height": 0.0, f"ref_{j}.sine_amplitude": AMPLITUDE,
                   f"ref_{j}.sine_freq": 1.0, f"ref_{j}.sine_start": STEP_TIME})
    return ov


def _fl_errors(ctx: RunContext, master: str, step: float, client) -> tuple[dict, dict, list]:
    """Per law: the worse-joint RMS error [deg] of every Monte Carlo case, in case order."""
    out = ctx.out_dir
    from ..sweeps import sweep
    defaults = _fl_model_defaults()
    sample = {f"fl.{n}": (0.8 * defaults[n], 1.2 * defaults[n]) for n in ROBUSTNESS}
    outputs = [f"leg.q_{j}-ref_{j}.y" for j in ("hip", "knee")]
    stop = round(FL_STOP / step) * step
    errors, summaries, params = {}, {}, []
    for law, fixed in FL_LAWS.items():
        r = sweep(ctx.ssp_path("leg-position-fl"), stop, step, master, sample=sample, samples=_fl_samples(ctx),
                  seed=FL_SEED, outputs=outputs, fixed={**_sine_reference(), **fixed}, client=client,
                  out=out / law, progress=False, window=FL_WINDOW, **ctx.options_for(master))
        bad = [row for row in r.rows if row["status"] == "failed"]   # diverged / warning: recorded
        if bad:
            raise CosimError(f"sweep-fl-robustness: {law} case {bad[0]['case']}: {bad[0]['error']}")
        errors[law] = np.array([max(row[f"{o}.rms"] for o in outputs) / DEG for row in r.rows])
        summaries[law] = r.summary
        params = [{k: row[k] for k in sample} for row in r.rows]
    return errors, summaries, params


def sweep_fl_robustness(ctx: RunContext, master: str = "gauss-seidel", step: float = 2.5e-4) -> Outcome:
    """Monte Carlo (dask sweep) of the FL model's beta_eff, Kd and masses within +-20 %: RMS error of the modified and theoretical laws."""
    out = ctx.out_dir
    from ..sweeps import open_client
    out.mkdir(parents=True, exist_ok=True)
    client, cleanup, cluster = open_client(scheduler=ctx.sweeps.scheduler)
    try:
        errors, summaries, params = _fl_errors(ctx, master, step, client)
    finally:
        cleanup()
    metrics = {}
    for law, e in errors.items():
        metrics[f"{law}_median_rms_error_deg"] = float(np.median(e))
        metrics[f"{law}_p95_rms_error_deg"] = float(np.percentile(e, 95))
    metrics["p_theoretical_worse"] = float(np.mean(errors["theoretical"] > errors["modified"]))
    with open(out / "results.csv", "w") as fh:
        names = list(params[0])
        fh.write("case," + ",".join(names) + "," + ",".join(f"{law}_rms_error_deg" for law in errors) + "\n")
        for i, p in enumerate(params):
            fh.write(",".join([str(i), *(repr(p[n]) for n in names), *(repr(float(errors[law][i])) for law in errors)])
                     + "\n")
    _plot(out / "fl_robustness_ecdf.png", errors)
    wall = sum(s["wall_time_s"] for s in summaries.values())
    costs = {law: {k: s[k] for k in ("first_case_s", "per_case_after_first_s", "worker_processes")}
             for law, s in summaries.items()}
    (out / "cluster.json").write_text(json.dumps({"cluster": cluster, "costs": costs}, indent=2) + "\n")
    tol = {"p_theoretical_worse": (0.5, 1.0), "modified_median_rms_error_deg": (0.0, 2.0)}
    return Outcome("sweep-fl-robustness", metrics, {k: None for k in metrics}, tol, master, step, wall,
                   FL_STOP * _fl_samples(ctx) * len(FL_LAWS),
                   notes={"cases": f"{_fl_samples(ctx)} Latin hypercube points (seed {FL_SEED}) of the FL model's "
                                   f"{', '.join(ROBUSTNESS)} in [0.8, 1.2] x nominal, the same for both laws; "
                                   "plant unchanged; worse of hip and knee; RMS over the last "
                                   f"{FL_WINDOW:g} s of a 1 Hz sine",
                          "theoretical": "eq. 13 with a triple pole at -130 / -180 rad/s (as theoretical_tuned "
                                         "of leg-fl-robustness; Table II's gains fail already nominally)",
                          "p_theoretical_worse": "fraction of the paired cases where the theoretical law's "
                                                 "error exceeds the modified one's"})


def _plot(path: Path, errors: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 3.8))
    for law, e in errors.items():
        y = np.sort(e)
        ax.step(y, np.arange(1, len(y) + 1) / len(y), where="post", label=law)
    ax.set_xscale("log")
    ax.set_xlabel("1 Hz sine RMS error [deg] (worse joint)")
    ax.set_ylabel("ECDF over the model errors")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


EXPERIMENTS = {"sweep-fl-robustness": sweep_fl_robustness}
# Gauss-Seidel: its power bonds close (energy residuals ~1e-5 of the energy transferred, and
# 0.05 % NRMSE against the monolithic reference); Jacobi at 0.25 ms creates 1-3 % of the energy
# at the cylinder rods, above the 1 % energy tolerance (docs/energy.md)
DEFAULTS_FROM = {n: "leg-position-fl" for n in EXPERIMENTS}
