"""Shared pieces of the experiments: running a packed system, metrics, the output contract.

Every experiment is a function ``(ctx: RunContext, master=..., step=...) -> Outcome``: it
runs with what its context says (FMU build, master options, sweep size and cluster; its runs'
trust checks go to ``ctx.trust``) and writes into ``ctx.out_dir`` results.csv, *.png; `hydroleg
run` writes summary.json = {"experiment", "metrics", "paper", "tolerance", "master", "step_s",
"wall_time_s", "simulated_time_s", "notes", "energy", "plausibility"} (tolerance: the band
each metric is checked against, or null; energy, plausibility: Trust.summary(), docs/energy.md).
"""
from __future__ import annotations

import contextlib
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..archive import open_ssp
from ..master import Simulation, options_for
from ..metrics import step_response
from ..reader import read_ssd
from .. import packing


@dataclass
class Run:
    """One simulation of a packed system: what was asked and what came out."""
    system: str
    overrides: dict
    stop: float
    step: float
    master: str
    result: object = None
    wall_time_s: float = 0.0


@dataclass(frozen=True)
class Sweeps:
    """The sweep studies' size and cluster: `hydroleg run --full` (the size for a cluster) and
    `--scheduler tcp://HOST:PORT` (an existing dask cluster; None: a LocalCluster, one worker per core)."""
    full: bool = False
    scheduler: str | None = None


class Trust:
    """The trust checks of one experiment's runs (ssp/masters/energy.py, plausibility.py):
    (system, Result.energy, Result.plausibility) of every run it checks (``checked``), and of
    the runs a study makes on purpose at steps, masters or parameters off the design
    (``studied``: inside ``studying()``); ``summary()`` gives summary.json's "energy" and
    "plausibility"."""

    def __init__(self):
        self.checked: list = []
        self.studied: list = []
        self._depth = 0   # > 0 inside studying()

    @contextlib.contextmanager
    def studying(self):
        """Runs a study makes on purpose at steps / masters that break the coupling (the accuracy
        studies): their energy and plausibility warnings are results there, not warnings; they
        are recorded as studied."""
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="(energy residual|plausibility)")
            self._depth += 1
            try:
                yield
            finally:
                self._depth -= 1

    def record(self, system: str, result) -> None:
        (self.studied if self._depth else self.checked).append((system, result.energy, result.plausibility))

    def summary(self) -> tuple[dict, list]:
        """summary.json's "energy" (per '<system>: <bond>' its worst checked run: residual_rel,
        residual_rel_system, residual_J, energy_transferred_J, line_energy_J, runs; the tolerance,
        the bonds above it; "studied": the same counts of the studies' deliberate runs) and
        "plausibility" (the distinct component warnings with their system; the studies' marked
        "studied": true)."""
        bonds, tol = _bond_table(self.checked)
        sbonds, stol = _bond_table(self.studied)
        tol = tol if tol is not None else stol

        def above(table):
            return sorted(k for k, b in table.items() if tol is not None and b["residual_rel_system"] > tol)

        def worst(table):
            return max((b["residual_rel_system"] for b in table.values()), default=0.0)

        energy = {"tolerance": tol, "runs": len(self.checked), "bonds": bonds, "worst_rel_system": worst(bonds),
                  "above_tolerance": above(bonds),
                  "studied": {"runs": len(self.studied), "worst_rel_system": worst(sbonds),
                              "above_tolerance": above(sbonds)}}
        return energy, _plausibility(self.checked, False) + _plausibility(self.studied, True)


@dataclass(frozen=True)
class RunContext:
    """What one experiment runs with (`hydroleg run` makes one per experiment): its output
    folder, the FMU build of its systems (packing.BUILDS; `--fmus`), the options of the
    tolerance-driven masters (`--rtol`, `--atol`, `--min-step`, `--max-step`, `--coupling`;
    each run gets those its master takes, ssp.master.options_for), the sweep studies' size
    and cluster, and the collector of its runs' trust checks."""
    out_dir: Path = Path("out")
    build: str = "pythonfmu"
    master_options: Mapping = field(default_factory=dict)
    sweeps: Sweeps = Sweeps()
    trust: Trust = field(default_factory=Trust)

    def __post_init__(self):
        object.__setattr__(self, "out_dir", Path(self.out_dir))
        object.__setattr__(self, "master_options", MappingProxyType(dict(self.master_options)))

    def options_for(self, master: str) -> dict:
        """The master options that ``master`` takes."""
        return options_for(master, dict(self.master_options))

    def ssp_path(self, system: str) -> Path:
        """The archive of ``system`` in this context's FMU build."""
        return packing.ssp_path(system, self.build)

    def simulate(self, system: str, overrides: dict, stop: float, step: float, master: str) -> Run:
        """One run of a packed system (``simulate``) in this context, its trust checks recorded."""
        return simulate(system, overrides, stop, step, master, build=self.build,
                        options=self.options_for(master), trust=self.trust)

    def studied(self):
        """The runs inside are a study's deliberate ones (Trust.studying)."""
        return self.trust.studying()


def _bond_table(runs: list) -> tuple[dict, float | None]:
    """Per '<system>: <bond>' its worst run (by residual_rel_system) and the runs counted."""
    bonds: dict = {}
    tol = None
    for system, rep, _ in runs:
        tol = rep.get("tolerance", tol)
        for name, b in rep.get("bonds", {}).items():
            key = f"{system}: {name}"
            cur = bonds.get(key)
            if cur is None or b["residual_rel_system"] > cur["residual_rel_system"]:
                bonds[key] = {k: b[k] for k in ("residual_rel", "residual_rel_system", "residual_J",
                                                  "energy_transferred_J", "line_energy_J")}
                bonds[key]["runs"] = (cur or {}).get("runs", 0)
            bonds[key]["runs"] += 1
    return bonds, tol


def _plausibility(runs: list, studied: bool) -> list:
    seen, out = set(), []
    for system, _, items in runs:
        for it in items:
            key = (system, it["component"], it["message"])
            if key not in seen:
                seen.add(key)
                out.append({"system": system, **it, **({"studied": True} if studied else {})})
    return out


def simulate(system: str, overrides: dict, stop: float, step: float, master: str, *, build: str = "pythonfmu",
             options: dict | None = None, trust: Trust | None = None) -> Run:
    """One run of the packed ``system`` (its archive of ``build``) with ``overrides``, by
    ``master`` with ``options``; its trust checks recorded into ``trust`` when given
    (RunContext.simulate: the context's)."""
    path = packing.ssp_path(system, build)
    if not path.exists():
        raise FileNotFoundError(f"{path} is not built: run `make build` (or `hydroleg build`)")
    t0 = time.perf_counter()
    with open_ssp(path) as folder:
        sim = Simulation(read_ssd(folder), parameters=overrides)
        result = sim.run(stop, step, master, **(options or {}))
    if trust is not None:
        trust.record(system, result)
    return Run(system, overrides, stop, step, master, result, time.perf_counter() - t0)


def step_metrics(t, y, t_step: float, ref: float, tail_s: float = 0.05) -> dict:
    """Rise time 10-90 % [ms], overshoot [%] and steady-state error [%] of a step to ref
    (ssp/metrics.py step_response, the one implementation)."""
    m = step_response(t, y, t_step, ref, tail_s=tail_s)
    return {"rise_time_ms": m["rise_time_s"] * 1e3, "overshoot_pct": m["overshoot_pct"],
            "steady_state_error_pct": m["steady_state_error_pct"]}


def nrmse_pct(y, y_ref) -> float:
    """RMS of the difference / peak-to-peak of the reference response x 100."""
    y, y_ref = np.asarray(y), np.asarray(y_ref)
    return float(np.sqrt(np.mean((y - y_ref) ** 2)) / np.ptp(y_ref) * 100.0)


@dataclass
class Outcome:
    name: str
    metrics: dict
    paper: dict
    tolerance: dict
    master: str
    step_s: float
    wall_time_s: float
    simulated_time_s: float
    notes: dict = field(default_factory=dict)
    energy: dict = field(default_factory=dict)        # Trust.summary(): the power bonds' residuals
    plausibility: list = field(default_factory=list)  # Trust.summary(): the components' warnings
    fmus: str = "pythonfmu"                           # the FMU build the systems ran with

    def failures(self) -> list[str]:
        bad = []
        for k, tol in self.tolerance.items():
            if tol is None:
                continue
            lo, hi = tol
            v = self.metrics.get(k)
            if v is None or not (lo <= v <= hi):
                bad.append(f"{k} = {v} outside [{lo:g}, {hi:g}]")
        return bad

    def write(self, out_dir: Path) -> Path:
        """summary.json; a metric that is not finite (e.g. a settling time never reached) is null."""
        out_dir.mkdir(parents=True, exist_ok=True)
        metrics = {k: (v if v is None or math.isfinite(v) else None) for k, v in self.metrics.items()}
        summary = {"experiment": self.name, "metrics": metrics, "paper": self.paper,
                   "tolerance": self.tolerance, "master": self.master, "step_s": self.step_s,
                   "fmus": self.fmus,
                   "wall_time_s": self.wall_time_s, "simulated_time_s": self.simulated_time_s,
                   "notes": self.notes, "energy": self.energy, "plausibility": self.plausibility}
        path = out_dir / "summary.json"
        path.write_text(json.dumps(summary, indent=2, default=_json_default, allow_nan=False) + "\n")
        return path


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o))


def write_columns_csv(path: Path, time_s: np.ndarray, columns: dict[str, np.ndarray]) -> None:
    names = list(columns)
    data = np.column_stack([time_s] + [np.asarray(columns[n]) for n in names])
    header = ",".join(["time"] + names)
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.17g")


# One colour per controller and per master across every figure (issue 27, item 4): a series
# whose name is one of these (or starts with one, e.g. "PID (tuned)") gets its colour.
COLORS = {
    "pid": "#1f77b4", "tuned pid": "#1f77b4", "pid, table i gains": "#a0a0a0", "lqr": "#d62728", "lqr_full_state": "#ff9896", "fl": "#2ca02c",
    "imc": "#ff7f0e", "improved_imc": "#9467bd", "improved imc": "#9467bd",
    "jacobi": "#8c564b", "gauss-seidel": "#e377c2", "multirate": "#7f7f7f", "iterative": "#bcbd22",
    "adaptive": "#17becf", "ecco": "#393b79"}
REFERENCE_COLOR = "k"         # the reference / desired curve
PAPER_COLOR = "#b00000"       # a paper value or a specification drawn on a figure


def color(name: str) -> str | None:
    """The colour of a controller or a master (COLORS), of a reference ("reference", "F_ref", ...)
    or None (matplotlib's cycle)."""
    key = name.strip().lower()
    if key.startswith(("reference", "f_ref", "q_ref", "desired")):
        return REFERENCE_COLOR
    for k in sorted(COLORS, key=len, reverse=True):   # the longest name it starts with, as a word
        if key == k or (key.startswith(k) and not key[len(k)].isalnum() and key[len(k)] not in "_-"):
            return COLORS[k]
    return None


def describe(drawn: Mapping | None) -> str:
    """A figure's PNG Description: the paper values and specifications it draws, as
    "paper: rise_time_ms=9.63; overshoot_pct=4.4" (the report puts it into the image's alt text)."""
    if not drawn:
        return "paper: none drawn"
    return "paper: " + "; ".join(f"{k}={v:g}" if isinstance(v, (int, float)) else f"{k}={v}"
                                 for k, v in drawn.items())


def save_figure(fig, path: Path, drawn: Mapping | None = None, dpi: int = 110) -> None:
    """The one way an experiment saves a figure: PNG with a Description (tEXt) listing the
    paper values / specifications drawn on it ({metric: value}); closes the figure."""
    import matplotlib.pyplot as plt
    fig.savefig(path, dpi=dpi, metadata={"Description": describe(drawn)})
    plt.close(fig)


def figure_description(path: Path) -> str:
    """The Description a figure was saved with (save_figure), or ''."""
    from PIL import Image
    with Image.open(path) as im:
        return str(getattr(im, "text", {}).get("Description", ""))


def plot(path: Path, time_s, series: list[tuple[str, dict[str, np.ndarray], str]], title: str,
         decorate=None, drawn: Mapping | None = None) -> None:
    """series: (axis label, {legend: y}, unit scale label) per subplot; ``decorate(axes)`` draws
    the paper values / specifications ``drawn`` ({metric: value}, save_figure) on the axes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(series), 1, figsize=(8, 2.6 * len(series)), sharex=True, squeeze=False)
    for ax, (label, lines, _) in zip(axes[:, 0], series):
        for name, y in lines.items():
            ax.plot(time_s, y, label=name, lw=1.2, color=color(name))
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    if decorate is not None:
        decorate(axes[:, 0])
    for ax in axes[:, 0]:
        if ax.get_legend() is None:    # decorate may have placed it
            ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, drawn)
