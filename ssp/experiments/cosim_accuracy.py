"""Co-simulation accuracy of the HDU and the leg against their monolithic references.

For each system, each master in ssp.master.MASTERS (read at run time, so a
master added later is swept too) and each communication step of STUDIES, the
packed system is co-simulated and its key outputs are compared with the
monolithic reference (one stiff ODE of the same equations, the sampled
controllers evaluated at their sample instants without communication delay):

  hdu   hdu-step (1000 N force step at 10 ms, 0.3 s); output hdu.F_out;
        reference ssp/references/hdu_system.py
  leg   leg-position (leg-step references, 1.0 s); outputs leg.q_hip and
        leg.q_knee (the worse of the two); reference
        ssp/references/leg_system.py; the TLM impedances of valves and
        cylinders set per step, Zc = beta_eff h / V_hose (leg_accuracy.py)

Error: NRMSE [%] = RMS(cosim - ref) / peak-to-peak(ref) x 100 at the
reference's 1 ms samples (the controllers' sample instants).  A run whose
grid does not contain those instants (a step above 1 ms, or a master that
chooses its own steps) is interpolated linearly between its communication
points.

Stable: the run finishes, its key outputs are finite and their NRMSE is at
most STABLE_NRMSE_PCT (5 %).  Each master has RUN_BUDGET_S of wall time per
system: its steps run from the largest (cheapest) down, a run still going
when the budget is spent is stopped ("timeout") and the rest are "skipped".  <system>_<master>_max_stable_step_s is the
largest swept step h such that the runs at h and at every smaller swept step
are stable (null if the smallest is not).

The default master and step of each system are its own, from its SSD's default experiment
(packing.defaults, the same defaults its experiments run at); --master and --step override
both systems' (the step is then added to both sweeps).
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .. import packing
from ..archive import open_ssp
from ..master import MASTERS, Simulation
from ..reader import read_ssd
from ..recorder import Recorder
from .common import Outcome, RunContext, color, nrmse_pct, save_figure, write_columns_csv
from . import ecco_compare
from .leg_accuracy import tlm_overrides

PER_SYSTEM = "per-system"   # master / step argument: each system's own default
STABLE_NRMSE_PCT = 5.0
RUN_BUDGET_S = 120.0         # wall seconds per system and master (see the module docstring)
TARGET_NRMSE_PCT = 1.0
DEG = math.pi / 180.0
PLOT_WINDOW_S = {"hdu": 0.1}   # the time-series plots show the transient


@dataclass(frozen=True)
class Study:
    system: str                       # packed SSP system
    stop: float                       # s
    steps: tuple                      # swept communication steps [s]
    outputs: tuple                    # compared connectors
    defaults_of: str                  # the experiment whose default master / step the system has
    overrides: Callable[[float], dict]
    label: str


def _no_overrides(h: float) -> dict:
    return {}


STUDIES = {
    "hdu": Study("hdu-step", 0.3, (1e-4, 2.5e-4, 5e-4, 1e-3, 2e-3, 4e-3), ("hdu.F_out",), "hdu-step",
                 _no_overrides, "HDU (hdu-step): output force"),
    "leg": Study("leg-position", 1.0, (6.25e-5, 1.25e-4, 2.5e-4, 5e-4, 1e-3), ("leg.q_hip", "leg.q_knee"),
                 "leg-step", tlm_overrides, "leg (leg-position, leg-step): joint angles, worse of hip and knee"),
}


# The other systems with a monolithic reference, checked at their default master and step only
# (every master is run there once, at that step): the same plants under the LoadCompensator, a
# variable load, the LQR and the FL controller, and the support rig's five systems (body slider and
# ground contact in ssp/references/leg_system.py; their own references, 0.5 s: the fall onto the
# ground or the force loop's settling to 300 N; leg-support-phases: its 2.5 s of swing,
# touch-down, support and lift-off).
CHECKS = {
    "hdu_variable_load": Study("hdu-variable-load", 3.0, (), ("hdu.F_out",), "hdu-variable-load",
                               _no_overrides, "hdu-variable-load: output force"),
    "hdu_compensation": Study("hdu-compensation", 0.3, (), ("hdu.F_out",), "hdu-compensation",
                              _no_overrides, "hdu-compensation: output force"),
    # the HDU split at its power bonds; its reference is hdu-step's equations (hdu_system.split_as_hdu)
    "hdu_step_split": Study("hdu-step-split", 0.3, (), ("load.F_out",), "hdu-step-split",
                            _no_overrides, "hdu-step-split (valve, cylinder, load as three FMUs): output force"),
    "leg_position_lqr": Study("leg-position-lqr", 1.0, (), ("leg.q_hip", "leg.q_knee"), "leg-step",
                              tlm_overrides, "leg-position-lqr (leg-step references): joint angles"),
    "leg_position_fl": Study("leg-position-fl", 1.0, (), ("leg.q_hip", "leg.q_knee"), "leg-step",
                             tlm_overrides, "leg-position-fl (leg-step references): joint angles"),
    # the fall and the bounces: the impact wants the step of support-phases (0.125 ms)
    "leg_support": Study("leg-support", 0.5, (), ("leg.q_hip", "leg.q_knee"), "support-phases",
                         tlm_overrides, "leg-support (10 mm fall onto the ground): joint angles"),
    # the hip force only: from the steady start (issue 25) the joints hold their pose to about 1e-3 rad,
    # and an NRMSE over that peak-to-peak measures the seal friction's ringing at rest, not the loop
    **{n.replace("-", "_"): Study(n, 0.5, (), ("cyl_hip.F_hydraulic",), "imc-force",
                                  tlm_overrides, f"{n} (300 N hip force reference): hip force")
       for n in ("leg-support-pid", "leg-support-imc", "leg-support-improved-imc")},
    # swing, touch-down onto Hunt-Crossley ground, support, lift-off: the whole 2.5 s experiment
    "leg_support_phases": Study("leg-support-phases", 2.5, (), ("leg.q_hip", "leg.q_knee", "cyl_hip.F_hydraulic"),
                                "support-phases", tlm_overrides,
                                "leg-support-phases (swing, touch-down, support, lift-off): joint angles, hip force"),
}


def study(name: str) -> Study:
    return STUDIES[name] if name in STUDIES else CHECKS[name]


def reference(name: str, **kw) -> dict:
    """The monolithic reference of a study (or check) at its 1 ms samples."""
    st = study(name)
    if st.system.startswith("hdu"):
        from hydroleg.ssp.references.hdu_system import simulate_monolithic
    else:
        from hydroleg.ssp.references.leg_system import simulate_monolithic
    return simulate_monolithic(st.stop, system=st.system, **kw)


def masters() -> tuple:
    """The masters the study sweeps: every one of ssp.master.MASTERS."""
    return tuple(MASTERS)


def system_defaults(name: str) -> tuple[str, float]:
    """The master and step of the study's system: its SSD's default experiment (packing.defaults)."""
    d = packing.defaults(study(name).system)
    return d.master, d.step


def mkey(master: str) -> str:
    return master.replace("-", "_")


def step_key(h: float) -> str:
    """1e-4 -> '100us', 6.25e-5 -> '62p5us'."""
    return f"{h * 1e6:.6g}".replace(".", "p") + "us"


def sample(result, column: str, times: np.ndarray) -> tuple[np.ndarray, bool]:
    """The column at `times`: exact when the run's grid holds them, else linear interpolation."""
    t = np.asarray(result.time, float)
    y = np.asarray(result[column], float)
    if len(t) == 0 or t[-1] < times[-1] - 1e-9:
        raise ValueError(f"the run ended at t = {t[-1] if len(t) else 'start'} before {times[-1]}")
    idx = np.minimum(np.searchsorted(t, times - 1e-9), len(t) - 1)
    if np.all(np.abs(t[idx] - times) <= 1e-9):
        return y[idx], False
    return np.interp(times, t, y), True


@dataclass
class RunRecord:
    system: str
    master: str
    step: float
    status: str                       # ok | inaccurate | non-finite | error | timeout | skipped
    nrmse: float                      # worst over the outputs (nan if none)
    per_output: dict
    series: dict                      # output -> values at the reference samples
    interpolated: bool
    wall_time_s: float
    message: str = ""

    @property
    def stable(self) -> bool:
        return self.status == "ok"


class _OverBudget(Exception):
    pass


def _simulate(ctx: RunContext, system: str, overrides: dict, stop: float, h: float, master: str, deadline: float):
    """One co-simulation (as RunContext.simulate, at the masters' defaults), stopped at the
    first recorded row after `deadline`."""
    def guard(t, row):
        if time.perf_counter() > deadline:
            raise _OverBudget(f"wall-time budget spent at t = {t:g} s")
    path = ctx.ssp_path(system)
    if not path.exists():
        raise FileNotFoundError(f"{path} is not built: run `make build` (or `hydroleg build`)")
    with open_ssp(path) as folder, ctx.studied():   # the steps that break the coupling are the study
        sim = Simulation(read_ssd(folder), parameters=overrides)
        result = sim.run(stop, h, master, recorder=Recorder(on_row=guard))
        ctx.trust.record(system, result)
        return result


def run_one(ctx: RunContext, name: str, master: str, h: float, ref: dict, deadline: float = math.inf) -> RunRecord:
    """One run of study (or check) ``name`` by ``master`` at step ``h`` against ``ref``, in
    ``ctx`` (its FMU build; its trust checks, as studied runs)."""
    st = study(name)
    t0 = time.perf_counter()
    if t0 > deadline:
        return RunRecord(name, master, h, "skipped", math.nan, {}, {}, False, 0.0,
                         f"the master's {RUN_BUDGET_S:g} s wall-time budget on this system was spent")
    try:
        result = _simulate(ctx, st.system, st.overrides(h), st.stop, h, master, deadline)
        series, interp = {}, False
        for c in st.outputs:
            series[c], i = sample(result, c, ref["time"])
            interp |= i
    except Exception as e:           # a diverged / refused / too slow run is a result of the study
        over = isinstance(e, _OverBudget) or isinstance(e.__cause__, _OverBudget)
        return RunRecord(name, master, h, "timeout" if over else "error", math.nan, {}, {}, False,
                         time.perf_counter() - t0, f"{type(e).__name__}: {e}".splitlines()[0][:300])
    wall = time.perf_counter() - t0
    if not all(np.all(np.isfinite(v)) for v in series.values()):
        return RunRecord(name, master, h, "non-finite", math.nan, {}, series, interp, wall,
                         "non-finite value in a compared output")
    per = {c: nrmse_pct(series[c], ref[c]) for c in st.outputs}
    worst = max(per.values())
    status = "ok" if worst <= STABLE_NRMSE_PCT else "inaccurate"
    return RunRecord(name, master, h, status, worst, per, series, interp, wall)


def max_stable_step(records: list[RunRecord]):
    best = None
    for r in sorted(records, key=lambda r: r.step):
        if not r.stable:
            break
        best = r.step
    return best


def _none_if_nan(v):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


@dataclass
class _Sweep:
    """What the study gathers: per-system references and defaults, every run, the metrics."""
    ctx: RunContext
    master: str | None
    step: float | None
    masters: tuple
    metrics: dict = field(default_factory=dict)
    records: dict = field(default_factory=dict)
    checks: dict = field(default_factory=dict)
    refs: dict = field(default_factory=dict)
    defaults: dict = field(default_factory=dict)
    ref_wall: dict = field(default_factory=dict)
    sim_s: float = 0.0

    def default_of(self, name: str) -> tuple[str, float]:
        m_def, h_def = system_defaults(name)
        self.defaults[name] = (self.master or m_def, self.step or h_def)
        return self.defaults[name]

    def reference(self, name: str, **kw):
        t0 = time.perf_counter()
        ref = reference(name, **kw)
        self.ref_wall[name] = self.ref_wall.get(name, 0.0) + time.perf_counter() - t0
        return ref


def _sweep_study(sw: _Sweep, name: str, st) -> None:
    """Every master over the study's steps against the reference, and the per-master figures."""
    m_def, h_def = sw.default_of(name)
    sw.refs[name] = ref = sw.reference(name)
    sw.sim_s += st.stop
    steps = tuple(sorted(set(st.steps) | {h_def}))
    for m in dict.fromkeys(sw.masters + (m_def,)):
        deadline = time.perf_counter() + RUN_BUDGET_S
        for h in sorted(steps, reverse=True):          # cheapest first
            r = run_one(sw.ctx, name, m, h, ref, deadline)
            sw.records[(name, m, h)] = r
            sw.sim_s += st.stop if r.series else 0.0
    for m in dict.fromkeys(sw.masters + (m_def,)):
        recs = [sw.records[(name, m, h)] for h in steps]
        sw.metrics[f"{name}_{mkey(m)}_nrmse_pct"] = _none_if_nan(sw.records[(name, m, h_def)].nrmse)
        sw.metrics[f"{name}_{mkey(m)}_max_stable_step_s"] = max_stable_step(recs)
        for r in recs:
            sw.metrics[f"{name}_{mkey(m)}_nrmse_pct_at_{step_key(r.step)}"] = _none_if_nan(r.nrmse)
    sw.metrics[f"{name}_default_nrmse_pct"] = _none_if_nan(sw.records[(name, m_def, h_def)].nrmse)
    _delay_diagnostic(sw, name, st)


def _delay_diagnostic(sw: _Sweep, name: str, st) -> None:
    """The co-simulation's remaining difference at the default, explained by a delay in the reference."""
    if name == "hdu":
        dref = sw.reference(name, command_delay=1)
        d_m, d_h, what = "jacobi", 1e-3, "hdu_jacobi_1ms_nrmse_pct_vs_reference_with_command_delay"
    else:
        dref = sw.reference(name, filter_to_pid_delay=1)
        d_m, d_h, what = "jacobi", system_defaults(name)[1], \
            "leg_jacobi_default_step_nrmse_pct_vs_reference_with_filter_to_pid_delay"
    sw.sim_s += st.stop
    dr = sw.records.get((name, d_m, d_h)) or run_one(sw.ctx, name, d_m, d_h, dref)
    sw.metrics[what] = max(nrmse_pct(dr.series[c], dref[c]) for c in st.outputs) if dr.series else None


def _check_system(sw: _Sweep, name: str, st) -> None:
    """Every master at the system's default step against its reference, the default checked."""
    m_def, h_def = sw.default_of(name)
    ref = sw.reference(name)
    sw.sim_s += st.stop
    for m in dict.fromkeys(sw.masters + (m_def,)):
        r = sw.checks[(name, m, h_def)] = run_one(sw.ctx, name, m, h_def, ref, time.perf_counter() + RUN_BUDGET_S)
        sw.sim_s += st.stop if r.series else 0.0
        sw.metrics[f"{name}_{mkey(m)}_nrmse_pct"] = _none_if_nan(r.nrmse)
    sw.metrics[f"{name}_default_nrmse_pct"] = _none_if_nan(sw.checks[(name, m_def, h_def)].nrmse)


def _study_notes(sw: _Sweep) -> dict:
    met = {n: (sw.metrics[f"{n}_default_nrmse_pct"] is not None
               and sw.metrics[f"{n}_default_nrmse_pct"] <= TARGET_NRMSE_PCT) for n in (*STUDIES, *CHECKS)}
    not_stable = {f"{n} {m} {h:g}": r.status + (f": {r.message}" if r.message else "")
                  for (n, m, h), r in {**sw.records, **sw.checks}.items() if not r.stable}
    return {
        "defaults": {n: {"master": d[0], "step_s": d[1], "from_experiment": study(n).defaults_of}
                     for n, d in sw.defaults.items()},
        "checked_at_the_default_step_only": {n: st.system for n, st in CHECKS.items()},
        "support_rig": "leg-support*: reference ssp/references/leg_system.py with the rig "
                       "(hybrid contact integration); force systems also compare cyl_hip.F_hydraulic",
        "target_1pct_met_at_default": met,
        "masters": list(sw.masters),
        "steps_s": {n: sorted({r.step for (nn, _, _), r in sw.records.items() if nn == n}) for n in STUDIES},
        "metric": "NRMSE = RMS(cosim - ref) / ptp(ref) x 100 at the reference's 1 ms samples; "
                  "leg: the worse of q_hip and q_knee",
        "stable": f"finished, compared outputs finite, NRMSE <= {STABLE_NRMSE_PCT:g} %; "
                  "max_stable_step_s: largest swept step with every swept step up to it stable",
        "interpolated": "runs whose grid lacks the 1 ms samples (steps > 1 ms) are interpolated "
                        "linearly between their communication points",
        "multirate": "the SSD's org.hydroleg.multirate multipliers (leg: filter and controllers "
                     "N = 4; hdu: none, so multirate = Jacobi)",
        "leg_tlm": "Zc_A = Zc_B = beta_eff h / V_hose at each step h (leg_accuracy.py)",
        "not_stable_runs": not_stable,
        "reference_wall_time_s": sw.ref_wall,
        "docs": "docs/cosim-accuracy.md"}


def cosim_accuracy(ctx: RunContext, master: str | None = PER_SYSTEM, step: float | None = None) -> Outcome:
    """Error vs communication step of every master against the monolithic references (HDU and leg)."""
    out = ctx.out_dir
    wall0 = time.perf_counter()
    sw = _Sweep(ctx, None if master in (None, PER_SYSTEM) else master, step, masters())
    for name, st in STUDIES.items():
        _sweep_study(sw, name, st)
    for name, st in CHECKS.items():     # the other systems: every master at the default step
        _check_system(sw, name, st)
    out.mkdir(parents=True, exist_ok=True)
    _write_results(out, {**sw.records, **sw.checks})
    _write_timeseries(out, sw.refs, sw.records, sw.defaults)
    _plot_error_vs_step(out / "cosim_accuracy.png", sw.records, sw.defaults)
    _plot_timeseries(out, sw.refs, sw.records, sw.defaults)
    # ours against libcosim's ECCO, on the leg and on the split HDU
    ecco, ecco_tol, ecco_notes = ecco_compare.compare(ctx, {"leg": sw.refs["leg"], "hdu": reference("hdu_step_split")})
    (out / "table.md").write_text(markdown_tables(sw.records, sw.defaults) + "\n" + checks_table(sw.checks, sw.defaults)
                                  + "\n" + ecco_table(ecco, ecco_notes))
    tolerance = {f"{n}_default_nrmse_pct": (0.0, TARGET_NRMSE_PCT) for n in (*STUDIES, *CHECKS)}
    metrics = {**sw.metrics, **ecco}
    return Outcome("cosim-accuracy", metrics, {k: None for k in metrics}, {**tolerance, **ecco_tol},
                   sw.master or PER_SYSTEM, {n: d[1] for n, d in sw.defaults.items()}, time.perf_counter() - wall0,
                   sw.sim_s + 3 * ecco_compare.STOP, notes={**_study_notes(sw), **ecco_notes})


# ------------------------------------------------------------------ outputs

def _write_results(out: Path, records: dict) -> None:
    outputs = list(dict.fromkeys(c for st in (*STUDIES.values(), *CHECKS.values()) for c in st.outputs))
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["case", "system", "master", "step_s", "status", "nrmse_pct"] +
                   [f"nrmse_pct_{c}" for c in outputs] + ["interpolated", "wall_time_s", "message"])
        order = list(dict.fromkeys(m for (_, m, _) in records))
        names = [*STUDIES, *CHECKS]
        for (n, m, h), r in sorted(records.items(), key=lambda kv: (names.index(kv[0][0]),
                                                                    order.index(kv[0][1]), kv[0][2])):
            w.writerow([f"{n}/{m}/{h:g}", n, m, repr(h), r.status,
                        "" if not math.isfinite(r.nrmse) else repr(r.nrmse)] +
                       [repr(r.per_output[c]) if c in r.per_output else "" for c in outputs] +
                       [int(r.interpolated), f"{r.wall_time_s:.3f}", r.message])


def _write_timeseries(out: Path, refs: dict, records: dict, defaults: dict) -> None:
    for n, st in STUDIES.items():
        ref = refs[n]
        cols = {f"monolithic.{c}": ref[c] for c in st.outputs}
        for (nn, m, h), r in records.items():
            if nn == n and r.series:
                for c in st.outputs:
                    cols[f"{m}.{step_key(h)}.{c}"] = r.series[c]
        write_columns_csv(out / f"{n}_timeseries.csv", ref["time"], cols)


def _plot_error_vs_step(path: Path, records: dict, defaults: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(STUDIES), figsize=(5.2 * len(STUDIES), 4.4), squeeze=False)
    for ax, (n, st) in zip(axes[0], STUDIES.items()):
        recs = [r for (nn, _, _), r in records.items() if nn == n]
        finite = [r.nrmse for r in recs if math.isfinite(r.nrmse)]
        top = max(finite + [10.0]) * 2.0
        lo = max(min(finite + [1e-3]) / 3.0, 1e-5)
        ms = list(dict.fromkeys(r.master for r in recs))
        for i, m in enumerate(ms):
            rr = sorted((r for r in recs if r.master == m), key=lambda r: r.step)
            h = np.array([r.step for r in rr])
            e = np.array([r.nrmse for r in rr])
            line, = ax.loglog(h * 1e3, np.where(np.isfinite(e), e, np.nan), marker="os^vDP*"[i % 7],
                              lw=1.3, ms=5, label=m, color=color(m))
            bad = ~np.isfinite(e)
            if bad.any():
                ax.scatter(h[bad] * 1e3, np.full(bad.sum(), top), marker="x", s=60, color=line.get_color(),
                           zorder=5)
        ax.axhline(TARGET_NRMSE_PCT, color="k", ls="--", lw=0.8)
        ax.axhline(STABLE_NRMSE_PCT, color="r", ls=":", lw=0.8)
        ax.axvline(defaults[n][1] * 1e3, color="0.5", ls="-.", lw=0.8)
        ax.text(defaults[n][1] * 1e3, lo * 1.3, f" default ({defaults[n][0]})", fontsize=7, rotation=90,
                va="bottom", color="0.4")
        ax.set_ylim(lo, top * 1.6)
        ax.set_xlabel("communication step [ms]")
        ax.set_ylabel("NRMSE vs monolithic [%]")
        ax.set_title(st.label, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="lower right", title="x at top: raised / non-finite", title_fontsize=6)
    fig.suptitle(f"cosim-accuracy: error vs step (dashed 1 % target, dotted {STABLE_NRMSE_PCT:g} % stability bound)",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def _plot_timeseries(out: Path, refs: dict, records: dict, defaults: dict) -> None:
    from .common import plot
    for n, st in STUDIES.items():
        ref, (m_def, h_def) = refs[n], defaults[n]
        scale, unit = (1.0 / DEG, "deg") if n == "leg" else (1.0, "N")
        win = ref["time"] <= PLOT_WINDOW_S.get(n, st.stop) + 1e-9
        series = []
        for c in st.outputs:
            runs = {f"{m} {h_def * 1e3:g} ms": r.series[c][win] for (nn, m, h), r in records.items()
                    if nn == n and h == h_def and r.series}
            y_ref = ref[c][win]
            series.append((f"{c} [{unit}]", {"monolithic": y_ref * scale, **{k: v * scale for k, v in runs.items()}}, ""))
            series.append((f"cosim - mono [{unit}]", {"monolithic": 0.0 * y_ref,
                                                      **{k: (v - y_ref) * scale for k, v in runs.items()}}, ""))
        plot(out / f"{n}_timeseries.png", ref["time"][win], series,
             f"cosim-accuracy {n}: every master at the default step {h_def * 1e3:g} ms vs the monolithic reference")


def _fmt(r: RunRecord) -> str:
    if r.status == "error":
        return "raised"
    if r.status in ("non-finite", "timeout", "skipped"):
        return r.status
    s = f"{r.nrmse:.3g}" if r.nrmse < 1000 else f"{r.nrmse:.0f}"
    return s if r.stable else f"{s} (>{STABLE_NRMSE_PCT:g})"


def markdown_tables(records: dict, defaults: dict) -> str:
    """One table per system: NRMSE [%] per master and step, the default's cell in bold."""
    lines = []
    for n, st in STUDIES.items():
        steps = sorted({h for (nn, _, h) in records if nn == n})
        ms = list(dict.fromkeys(m for (nn, m, _) in records if nn == n))
        m_def, h_def = defaults[n]
        lines += [f"**{st.label}** (NRMSE [%]; default {m_def} at {h_def * 1e3:g} ms in bold)", "",
                  "| master | " + " | ".join(f"{h * 1e3:g} ms" for h in steps) + " | max stable step |",
                  "|---|" + "---|" * (len(steps) + 1)]
        for m in ms:
            cells = []
            for h in steps:
                c = _fmt(records[(n, m, h)])
                cells.append(f"**{c}**" if (m, h) == (m_def, h_def) else c)
            mss = max_stable_step([records[(n, m, h)] for h in steps])
            lines.append(f"| {m} | " + " | ".join(cells) + f" | {'none' if mss is None else f'{mss * 1e3:g} ms'} |")
        lines.append("")
    return "\n".join(lines)


def checks_table(checks: dict, defaults: dict) -> str:
    """The other systems: one row each, NRMSE [%] per master at the system's default step."""
    ms = list(dict.fromkeys(m for (_, m, _) in checks))
    lines = ["**Other systems at their default step** (NRMSE [%] against their monolithic references; "
             "the default master in bold)", "",
             "| system | step | " + " | ".join(ms) + " |", "|---|---|" + "---|" * len(ms)]
    for n, st in CHECKS.items():
        m_def, h_def = defaults[n]
        cells = [(f"**{_fmt(checks[(n, m, h_def)])}**" if m == m_def else _fmt(checks[(n, m, h_def)])) for m in ms]
        lines.append(f"| {st.system} | {h_def * 1e3:g} ms | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def ecco_table(m: dict, notes: dict) -> str:
    """Our ECCO mode against libcosim's (ecco_compare), one markdown table per case."""
    rows = [("ours, --master ecco (rtol 1e-2, atol 1e-6 J)", "ours"),
            ("libcosim ECCO, our settings", "libcosim"),
            ("ours, libcosim's default tolerances (rtol 1e-4, atol 1e-4 J)", "ours_libcosim_tolerances"),
            ("libcosim ECCO, EccoParams defaults", "libcosim_defaults")]
    out = []
    for case in ecco_compare.CASES:
        k, wall = case.key, notes.get(f"{case.key}_ecco_wall_s", {})
        out += [f"ECCO on {case.label}:", "", "| run | steps | NRMSE [%] | wall [s] |", "|---|---|---|---|"]
        for label, tag in rows:
            if f"{k}_ecco_{tag}_steps" in m:
                out.append(f"| {label} | {m[f'{k}_ecco_{tag}_steps']} | {m[f'{k}_ecco_{tag}_nrmse_pct']:.3f} | "
                           f"{wall.get(tag, float('nan')):.2f} |")
        out.append("")
    return "\n".join(out)


EXPERIMENTS = {"cosim-accuracy": cosim_accuracy}
DEFAULT_MASTER = {"cosim-accuracy": PER_SYSTEM}   # each system's own (STUDIES[...].defaults_of)
DEFAULT_STEP = {"cosim-accuracy": None}           # idem; summary.json's step_s is then {"hdu": h, "leg": h}
