"""sweep-hdu-compensation: the load compensator of paper 002 over the load's K0 x M x Bp0 x N
around Table 2 and over the sine frequency, as sweeps on dask (hydroleg.ssp.sweeps).

Each case is the hdu-compensation system under a 1000 +- 500 N sine with the variable load
K = K0 + M|x|^3, B = Bp0 + N x^2 (eq. 6), uncompensated or with the compensator (eq. 2, full
form) told the load's K0 and Bp0 (linked design names: the compensator models the linear part of
the load and cannot know M and N).  Error: NRMSE [%] of F_out against the run with the desired
load (K_D, B_pD), as hdu-compensation measures it.  Benefit: compensated / uncompensated NRMSE
(below 1: the compensator helps).  Metrics come from the rows in case order: they do not depend
on the number of workers or the order the cases finish in."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..master import CosimError
from .common import Outcome, RunContext, save_figure
from .hdu import DESIRED, _reference

SYSTEM = "hdu-compensation"
STOP = 2.0
GRID_FREQ = 3.0                                  # Hz: the sine of the load grid
K0, M, BP0, N = "hdu.K0+compensator.K", "hdu.M", "hdu.Bp0+compensator.Bp", "hdu.N"
# around Table 2 (K0 = 1e6 N/m, M = 1e15 N/m4, Bp0 = 5e4 N s/m, N = 5e10 N s/m3)
GRID = {K0: (5e5, 1e6, 2e6), M: (0.0, 1e15, 3e15), BP0: (2.5e4, 5e4, 1e5), N: (0.0, 5e10, 1.5e11)}
GRID_FULL = {K0: tuple(np.geomspace(2.5e5, 4e6, 9)), M: tuple(np.linspace(0.0, 4e15, 9)),
             BP0: tuple(np.geomspace(1.25e4, 2e5, 9)), N: tuple(np.linspace(0.0, 2e11, 9))}
FREQS = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0)
FREQS_FULL = tuple(np.round(np.geomspace(0.25, 16.0, 25), 4))
FREQ_LOADS = {"soft": (5.0e5, 2.5e4), "stiff": (2.0e6, 1.0e5)}   # as hdu-compensation, Table 2's M and N
OUTPUT = "hdu.F_out"
COL = f"{OUTPUT}.nrmse_pct"


def _fixed(freq: float, variable: bool = True) -> dict:
    return {**_reference(freq), "hdu.variable_load": variable, "compensator.K_D": DESIRED[0],
            "compensator.B_pD": DESIRED[1], "compensator.full_form": True}


def _desired(ctx: RunContext, freq: float, master: str, step: float) -> dict:
    """The reference: the HDU against the desired load (K_D, B_pD), no compensator."""
    ov = {**_reference(freq), "hdu.K0": DESIRED[0], "hdu.Bp0": DESIRED[1], "hdu.variable_load": False,
          "compensator.enabled": False}
    r = ctx.simulate(SYSTEM, ov, STOP, step, master).result
    return {"time": r.time, OUTPUT: r[OUTPUT]}


def _run(ctx: RunContext, client, out: Path, master: str, step: float, vary: dict, fixed: dict, reference: dict):
    from ..sweeps import sweep
    r = sweep(ctx.ssp_path(SYSTEM), STOP, step, master,
              vary={"compensator.enabled": [False, True], **vary}, fixed=fixed, outputs=[OUTPUT],
              reference=reference, client=client, out=out, progress=False, plots=False, **ctx.options_for(master))
    bad = [row for row in r.rows if row["status"] == "failed"]   # diverged / warning: recorded, counted
    if bad:
        raise CosimError(f"sweep-hdu-compensation: case {bad[0]['case']}: {bad[0]['error']}")
    half = len(r.rows) // 2                      # enabled is the slowest name: off, then on
    return r.rows[:half], r.rows[half:], r.summary


# What the grid's worst corner is (issue 27; measured by tests/systems/test_compensation_limit_cycle.py on hdu-compensation
# at K0 = 5e5 N/m, M = 0, Bp0 = 2.5e4 N.s/m, N = 5e10 N.s/m^3, the 3 Hz sine, compensator on)
WORST_POINTS = ("the corner where the compensator is 30-40 times worse than none (soft K0, low Bp0, N > 0) is a "
                "limit cycle of the compensated loop, not a co-simulation artefact: at K0 = 5e5, Bp0 = 2.5e4, "
                "N = 5e10 the force oscillates at about 20 Hz with 4.3 kN peak to peak, the same with Gauss-Seidel "
                "at 1 ms and 0.25 ms and with the iterative master. The load's damping there is dominated by the "
                "term the compensator is not told: N x^2 is about 2e5 N.s/m at the 2 mm stroke, 8 times Bp0, and "
                "the compensator inverts its model of the load (K0, Bp0) in the loop. Told the damping at the "
                "amplitude (Bp = Bp0 + N x^2 / 2) the same point tracks the sine (1.0 kN peak to peak, no "
                "oscillation). A rig whose compensator misses a damping of that size would oscillate the same "
                "way. The run's verdict stays ok: a constant-amplitude oscillation is not flagged (docs/status.md)")
NOTHING_TO_COMPENSATE_PCT = 0.01    # uncompensated NRMSE below this: the load is the desired one


def _ratio(compensated: float, uncompensated: float) -> float:
    """Compensated / uncompensated NRMSE; NaN where the load already is the desired one."""
    return compensated / uncompensated if uncompensated >= NOTHING_TO_COMPENSATE_PCT else float("nan")


def _grid_study(ctx: RunContext, client, master: str, step: float) -> tuple[list[dict], dict]:
    grid = GRID_FULL if ctx.sweeps.full else GRID
    off, on, summary = _run(ctx, client, ctx.out_dir / "load_grid", master, step,
                            {k: list(v) for k, v in grid.items()}, _fixed(GRID_FREQ), _desired(ctx, GRID_FREQ, master, step))
    points = [{**{k: a[k] for k in grid}, "uncompensated_nrmse_pct": a[COL], "compensated_nrmse_pct": b[COL],
               "ratio": _ratio(b[COL], a[COL]), "benefit_pct": a[COL] - b[COL],
               "compensated_diverged": float(b["status"] == "diverged"),
               "uncompensated_diverged": float(a["status"] == "diverged")} for a, b in zip(off, on)]
    return points, summary


def _freq_study(ctx: RunContext, client, master: str, step: float) -> dict:
    """Per load (soft, stiff: K0 and Bp0 of hdu-compensation) and sine frequency: (f, NRMSE
    uncompensated, NRMSE compensated, ratio).  One small sweep per frequency and load: each
    frequency has its own reference run."""
    freqs = FREQS_FULL if ctx.sweeps.full else FREQS
    lines = {load: [] for load in FREQ_LOADS}
    for f in freqs:
        ref = _desired(ctx, f, master, step)
        for load, (k, b) in FREQ_LOADS.items():
            (off,), (on,), _ = _run(ctx, client, ctx.out_dir / "frequency" / f"{load}_{f:g}hz", master, step, {},
                                    {**_fixed(f, variable=False), K0: k, BP0: b}, ref)
            lines[load].append((float(f), off[COL], on[COL], on[COL] / off[COL]))
    return lines


def _where(p: dict) -> str:
    return ", ".join(f"{k.split('+')[0]} = {p[k]:.4g}" for k in GRID)


def _grid_metrics(points: list[dict]) -> tuple[dict, dict]:
    ok = [p for p in points if np.isfinite(p["ratio"])]
    best, worst = max(points, key=lambda p: p["benefit_pct"]), min(points, key=lambda p: p["benefit_pct"])
    linear = [p for p in points if p[M] == 0.0 and p[N] == 0.0 and p[K0] == FREQ_LOADS["stiff"][0]
              and p[BP0] == FREQ_LOADS["stiff"][1]]
    m = {"grid_points": len(points), "grid_helped_fraction": float(np.mean([p["ratio"] < 1.0 for p in ok])),
         "grid_ratio_median": float(np.median([p["ratio"] for p in ok])),
         "grid_ratio_min": min(p["ratio"] for p in ok), "grid_ratio_max": max(p["ratio"] for p in ok),
         "grid_benefit_max_pct": best["benefit_pct"], "grid_benefit_min_pct": worst["benefit_pct"]}
    if linear:
        m["grid_stiff_linear_ratio"] = linear[0]["ratio"]
    unstable = [p for p in points if p["compensated_diverged"]]
    m["grid_compensated_diverged"] = len(unstable)
    m["grid_uncompensated_diverged"] = int(sum(p["uncompensated_diverged"] for p in points))
    notes = {"grid_benefit_max_pct": f"the largest benefit (uncompensated - compensated NRMSE): {_where(best)}",
             "grid_benefit_min_pct": f"the smallest benefit: {_where(worst)}",
             "grid_undefined": f"{len(points) - len(ok)} load point(s) are the desired load itself "
                               f"(uncompensated NRMSE < {NOTHING_TO_COMPENSATE_PCT} %): no ratio",
             "grid_compensated_diverged": "load points where the compensated loop oscillates with a growing "
                                          "amplitude (masters/verdict.py; their NRMSE is that of the unstable run): "
                                          + ("; ".join(_where(p) for p in unstable[:5]) or "none")}
    return m, notes


def _freq_metrics(lines: dict) -> dict:
    m = {}
    for load, rows in lines.items():
        best, worst = min(rows, key=lambda r: r[3]), max(rows, key=lambda r: r[3])
        m.update({f"{load}_best_freq_hz": best[0], f"{load}_best_ratio": best[3],
                  f"{load}_worst_freq_hz": worst[0], f"{load}_worst_ratio": worst[3]})
        at3 = [r for r in rows if r[0] == GRID_FREQ]
        if at3:
            m[f"{load}_sine3hz_compensated_over_uncompensated"] = at3[0][3]
    return m


def sweep_hdu_compensation(ctx: RunContext, master: str = "gauss-seidel", step: float = 1e-3) -> Outcome:
    """The load compensator's benefit over K0 x M x Bp0 x N around Table 2 and over the sine frequency (dask sweeps)."""
    out = ctx.out_dir
    from ..sweeps import open_client
    out.mkdir(parents=True, exist_ok=True)
    client, cleanup, cluster = open_client(scheduler=ctx.sweeps.scheduler)
    try:
        points, summary = _grid_study(ctx, client, master, step)
        lines = _freq_study(ctx, client, master, step)
    finally:
        cleanup()
    metrics, notes = _grid_metrics(points)
    metrics.update(_freq_metrics(lines))
    _write(out, points, lines, cluster, summary)
    _plot_grid(out / "benefit_grid.png", points)
    _plot_freq(out / "benefit_frequency.png", lines)
    tol = {"grid_stiff_linear_ratio": (0.0, 0.30), "stiff_sine3hz_compensated_over_uncompensated": (0.0, 0.30),
           "soft_sine3hz_compensated_over_uncompensated": (0.0, 0.30)}
    n_cases = 2 * (len(points) + sum(len(r) for r in lines.values()))
    return Outcome("sweep-hdu-compensation", metrics, {k: None for k in metrics}, tol, master, step,
                   summary["wall_time_s"], STOP * n_cases,
                   notes={**notes, "ratio": "compensated / uncompensated NRMSE of F_out against the desired load's "
                                            "run (below 1: the compensator helps)",
                          "grid": f"{GRID_FREQ:g} Hz sine, variable load (eq. 6); the compensator is told K0 and "
                                  "Bp0, not M and N", "frequency": "constant soft / stiff loads of hdu-compensation",
                          "cases": f"{n_cases} co-simulations", "worst_points": WORST_POINTS})


def _write(out: Path, points, lines, cluster, summary) -> None:
    with open(out / "results.csv", "w") as fh:      # the load grid, one row per load point
        cols = list(points[0])
        fh.write(",".join(["case", *(c.split("+")[0] for c in cols)]) + "\n")
        for i, p in enumerate(points):
            fh.write(",".join([str(i), *(repr(float(p[c])) for c in cols)]) + "\n")
    with open(out / "frequency.csv", "w") as fh:
        fh.write("load,freq_hz,uncompensated_nrmse_pct,compensated_nrmse_pct,ratio\n")
        for load, rows in lines.items():
            for r in rows:
                fh.write(",".join([load, *(repr(float(v)) for v in r)]) + "\n")
    costs = {k: summary.get(k) for k in ("first_case_s", "per_case_after_first_s", "worker_processes")}
    (out / "cluster.json").write_text(json.dumps({"cluster": cluster, "grid_costs": costs}, indent=2) + "\n")


def _plot_grid(path: Path, points: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ks, bs = sorted({p[K0] for p in points}), sorted({p[BP0] for p in points})
    corners = [(min(p[M] for p in points), min(p[N] for p in points)),
               (max(p[M] for p in points), max(p[N] for p in points))]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (m, n) in zip(axes, corners):
        z = np.full((len(bs), len(ks)), np.nan)
        for p in points:
            if p[M] == m and p[N] == n:
                z[bs.index(p[BP0]), ks.index(p[K0])] = p["ratio"]
        im = ax.imshow(z, origin="lower", aspect="auto", vmin=0.0, vmax=max(1.0, np.nanmax(z)))
        ax.set_xticks(range(len(ks)), [f"{v:.3g}" for v in ks], rotation=45)
        ax.set_yticks(range(len(bs)), [f"{v:.3g}" for v in bs])
        ax.set_xlabel("K0 [N/m]")
        ax.set_ylabel("Bp0 [N s/m]")
        ax.set_title(f"M = {m:.3g} N/m4, N = {n:.3g} N s/m3", fontsize=9)
        fig.colorbar(im, ax=ax, label="compensated / uncompensated NRMSE")
    fig.suptitle(f"sweep-hdu-compensation: {GRID_FREQ:g} Hz sine, variable load")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)


def _plot_freq(path: Path, lines: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 3.8))
    for load, rows in lines.items():
        ax.plot([r[0] for r in rows], [r[3] for r in rows], marker="o", label=f"{load} load")
    ax.set_xscale("log")
    ax.set_xlabel("sine frequency [Hz]")
    ax.set_ylabel("compensated / uncompensated NRMSE")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=100)


EXPERIMENTS = {"sweep-hdu-compensation": sweep_hdu_compensation}
DEFAULTS_FROM = {n: "hdu-compensation" for n in EXPERIMENTS}
