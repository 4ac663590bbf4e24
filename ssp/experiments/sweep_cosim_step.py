"""sweep-cosim-step: NRMSE against the monolithic reference over communication step x master,
for the HDU and the leg, as sweeps on dask (hydroleg.ssp.sweeps).

The systems, steps, outputs and references are cosim-accuracy's (STUDIES: hdu-step 0.3 s,
hdu.F_out; leg-position 1.0 s, leg.q_hip and leg.q_knee, the worse of the two), the masters
ssp.master.MASTERS read at run time.  One sweep per system and step varies the master (the
leg's transmission-line impedances depend on the step: Zc = beta_eff h / V_hose, so each step
has its own fixed parameters); the reference rides with the sweep (``reference=``, sent to each
worker once) and each case's row has its <output>.nrmse_pct.

Result: each master's largest step within 1 %: the largest swept h such that the runs at h and
at every smaller swept step finish and stay within TARGET_NRMSE_PCT (1 %) of the reference.
Cross-check: the default master and step of each system, run once more through cosim-accuracy's
own path (run_one), must give the same NRMSE (relative 1e-6: the same binary, the same inputs;
the two interpolate the output at the reference's samples in the same way)."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from . import cosim_accuracy as ca
from .common import Outcome, RunContext, color, save_figure

SYSTEMS = ("hdu", "leg")
TARGET_NRMSE_PCT = ca.TARGET_NRMSE_PCT
CROSSCHECK_REL = 1e-6


def _reference(name: str) -> dict:
    ref = ca.reference(name)
    return {"time": np.asarray(ref["time"], float), **{o: np.asarray(ref[o], float) for o in ca.study(name).outputs}}


def _system_rows(ctx: RunContext, client, name: str, masters: tuple) -> list[dict]:
    """One row per (master, step): status, error, worst NRMSE over the outputs, per output
    (the context's master options: each master those it takes)."""
    from ..sweeps import sweep
    st, ref = ca.study(name), _reference(name)
    path, out = ctx.ssp_path(st.system), ctx.out_dir
    rows = []
    for h in st.steps:
        r = sweep(path, st.stop, h, vary={"master": list(masters)}, fixed=st.overrides(h),
                  outputs=list(st.outputs), reference=ref, client=client, out=out / name / ca.step_key(h),
                  progress=False, plots=False, **ctx.master_options)
        for row in r.rows:
            per = {o: row.get(f"{o}.nrmse_pct", math.nan) for o in st.outputs}
            worst = max(per.values()) if row["status"] in ("ok", "warning") else math.nan
            rows.append({"system": name, "master": row["master"], "step_s": h, "status": row["status"],
                         "nrmse_pct": worst if math.isfinite(worst) else math.nan, "per_output": per,
                         "error": row["error"]})
    return rows


def max_step_within(rows: list[dict], target: float = TARGET_NRMSE_PCT):
    """The largest step such that it and every smaller step are within ``target`` (None if the smallest is not)."""
    best = None
    for r in sorted(rows, key=lambda r: r["step_s"]):
        if not (r["status"] in ("ok", "warning") and math.isfinite(r["nrmse_pct"]) and r["nrmse_pct"] <= target):
            break
        best = r["step_s"]
    return best


def _crosscheck(ctx: RunContext, name: str, rows: list[dict]) -> tuple[str, float, float]:
    """(master, step, |sweep - run_one| / run_one) at the system's default master and step."""
    master, h = ca.system_defaults(name)
    mine = [r for r in rows if r["master"] == master and r["step_s"] == h]
    if not mine:
        return master, h, math.nan
    own = ca.run_one(ctx, name, master, h, ca.reference(name))
    return master, h, abs(mine[0]["nrmse_pct"] - own.nrmse) / own.nrmse


def sweep_cosim_step(ctx: RunContext, master: str | None = None, step: float | None = None) -> Outcome:
    """NRMSE over step x master on dask for the HDU and the leg; each master's largest step within 1 %."""
    out = ctx.out_dir
    from ..sweeps import open_client
    wall0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    masters = ca.masters()
    client, cleanup, cluster = open_client(scheduler=ctx.sweeps.scheduler)
    try:
        rows = {name: _system_rows(ctx, client, name, masters) for name in SYSTEMS}
    finally:
        cleanup()
    metrics, notes, tol = {}, {}, {}
    for name in SYSTEMS:
        for m in masters:
            best = max_step_within([r for r in rows[name] if r["master"] == m])
            metrics[f"{name}_{ca.mkey(m)}_max_step_within_1pct_s"] = best
        dm, dh, rel = _crosscheck(ctx, name, rows[name])
        tol[f"{name}_{ca.mkey(dm)}_max_step_within_1pct_s"] = (dh, 1.0)   # the default step is within
        metrics[f"{name}_default_crosscheck_rel"] = rel
        tol[f"{name}_default_crosscheck_rel"] = (0.0, CROSSCHECK_REL)
        notes[f"{name}_default_crosscheck_rel"] = (f"{dm} at {dh * 1e3:g} ms: the sweep's NRMSE against "
                                                   "cosim-accuracy's run_one of the same case")
    _write(out, rows, cluster)
    _plot(out / "nrmse_vs_step.png", rows, masters)
    n_cases = sum(len(r) for r in rows.values())
    sim_s = sum(ca.study(n).stop * len(rows[n]) for n in SYSTEMS)
    return Outcome("sweep-cosim-step", metrics, {k: None for k in metrics}, tol, ca.PER_SYSTEM,
                   {n: ca.system_defaults(n)[1] for n in SYSTEMS}, time.perf_counter() - wall0, sim_s,
                   notes={**notes, "max_step_within_1pct": "the largest swept step whose run and every smaller "
                          f"step's stay within {TARGET_NRMSE_PCT:g} % NRMSE of the monolithic reference "
                          "(null: not even the smallest)",
                          "cases": f"{n_cases} co-simulations: {', '.join(masters)} x cosim-accuracy's steps"})


def _write(out: Path, rows: dict, cluster: dict) -> None:
    with open(out / "results.csv", "w") as fh:
        fh.write("case,system,master,step_s,status,nrmse_pct,error\n")
        for i, r in enumerate(r for name in SYSTEMS for r in rows[name]):
            err = r["error"].replace('"', "'").replace("\n", " ")
            fh.write(f'{i},{r["system"]},{r["master"]},{r["step_s"]!r},{r["status"]},{r["nrmse_pct"]!r},"{err}"\n')
    (out / "cluster.json").write_text(json.dumps({"cluster": cluster}, indent=2) + "\n")


def _plot(path: Path, rows: dict, masters: tuple) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(SYSTEMS), figsize=(5 * len(SYSTEMS), 3.8))
    for ax, name in zip(axes, SYSTEMS):
        for i, m in enumerate(masters):      # markers and sizes differ: equal masters (jacobi = multirate on the HDU) show
            pts = sorted((r["step_s"], r["nrmse_pct"]) for r in rows[name] if r["master"] == m)
            ax.plot([p[0] * 1e3 for p in pts], [p[1] for p in pts], marker="os^vD"[i % 5], ms=9 - 1.3 * (i % 5),
                    ls=("-", "--", ":", "-.")[i % 4], label=m, color=color(m))
        ax.axhline(TARGET_NRMSE_PCT, color="k", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("communication step [ms]")
        ax.set_ylabel("NRMSE against the reference [%]")
        ax.set_title(ca.study(name).label, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)


EXPERIMENTS = {"sweep-cosim-step": sweep_cosim_step}
DEFAULT_MASTER = {"sweep-cosim-step": ca.PER_SYSTEM}
DEFAULT_STEP = {"sweep-cosim-step": None}
