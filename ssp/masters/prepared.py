"""A run wired and ready (``Simulation.prepare``): what ``Simulation.run`` drives, and what the
bench and the tests drive phase by phase.

    run = sim.prepare(stop, step, "gauss-seidel")   # the master checked and set up; no FMU loaded
    try:
        run.start()             # instantiate and initialise the FMUs (lifecycle.py), the row at t0,
                                # the master's initialize
        run.advance()           # to the last communication point (advance(k): to point k)
        result = run.finish()   # the master's statistics, the trust checks, the verdict
    finally:
        run.close()             # the master lets go of the FMUs, then they are freed
                                # (close(keep=True) after a finished run: reset and kept)
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from ..recorder import Result
from . import energy, lifecycle, plausibility, verdict

if TYPE_CHECKING:
    from .base import Algorithm, Execution
    from .simulation import RunSettings


class PreparedRun:
    """One run of a master over a Simulation's FMUs: its wiring (``ex``: the units in the
    master's order, the signal layout, the observer, the failures, the grid) and its phases."""

    def __init__(self, master: Algorithm, settings: RunSettings, ex: Execution):
        self.master, self.settings, self.ex = master, settings, ex
        self.sim = ex.sim
        self.k = 0                 # the communication point reached
        self.loop_time_s = 0.0     # wall time in advance (Result.loop_time_s)
        self.started = self.finished = self.closed = False
        self._np_err: dict | None = None

    @property
    def grid(self):
        return self.ex.grid

    @property
    def units(self):
        """The units in the order the master steps them."""
        return self.ex.units

    @property
    def layout(self):
        return self.ex.layout

    @property
    def observer(self):
        return self.ex.observer

    def start(self) -> None:
        """Instantiate and initialise the FMUs (the SSD's and the user's parameters, then the
        master's overrides; the initial exchange), record the row at t0, initialise the master."""
        if self.started or self.closed:
            raise RuntimeError("a prepared run starts once")
        self.started = True
        self._np_err = np.seterr(invalid="ignore")   # inf * 0 in the finiteness probe is meant to give nan
        ex, alg, t0 = self.ex, self.master, self.ex.grid.t0
        lifecycle.instantiate(self.sim.units, self.sim.logger, ex.failures, t0)
        lifecycle.initialize(ex, self.sim.parameter_values, alg.parameter_overrides())
        ex.observer.simulation_initialized(t0)
        alg.initialize(t0)

    def advance(self, k: int | None = None) -> None:
        """The communication points up to ``k`` (default: the last), each recorded."""
        k = self.grid.n_steps if k is None else int(k)
        if not self.started or self.closed or self.finished:
            raise RuntimeError("advance: the run is not started, or finished")
        if not self.k <= k <= self.grid.n_steps:
            raise ValueError(f"advance to point {k}: the run is at {self.k} of {self.grid.n_steps}")
        t0 = time.perf_counter()
        self.master.advance(self.k, k)
        self.loop_time_s += time.perf_counter() - t0
        self.k = k

    def finish(self, energy_tol: float = energy.DEFAULT_TOL) -> Result:
        """The result of a run advanced to its last point: the rows, the master's statistics,
        what ran (meta), the components' plausibility warnings, the power bonds' energy
        residuals (warned above ``energy_tol``) and the verdict."""
        if self.k != self.grid.n_steps or self.finished:
            raise RuntimeError(f"finish: the run is at point {self.k} of {self.grid.n_steps}")
        sim, alg, observer = self.sim, self.master, self.ex.observer
        stats = alg.finish()
        res = observer.result()
        res.loop_time_s = self.loop_time_s
        res.stats = dict(stats, master=alg.name)
        res.meta.update(self.settings.meta(sim.fmu_build))
        units = sim.units_by_name()
        res.units = {c: units.get(c, "") for c in res.columns}
        res.plausibility = plausibility.collect(self.ex.units)
        plausibility.warn(res.plausibility)
        if observer.every == 1 and sim.system.power_bonds and alg.ROWS_ARE_STEPS:
            res.energy = energy.assess(sim.system, res, energy_tol, sim.parameter_values)
        outs = [n for n in sim.recorded(kinds=("output",)) if n in res]
        free = {u.name for u in sim.units if not any(c.kind == "input" for c in u.comp.connectors)}
        res.verdict = verdict.assess(res, outs, [n for n in outs if n.split(".", 1)[0] in free])
        self.finished = True
        return res

    def close(self, keep: bool = False) -> None:
        """The master lets go of the FMUs (release), then they are freed; with ``keep``, after a
        finished run, reset (fmi2Reset) and kept for the Simulation's next run instead.  Once
        (later calls do nothing); a run never started loads nothing and frees nothing."""
        if self.closed:
            return
        self.closed = True
        if not self.started:
            return
        try:
            np.seterr(**self._np_err)
            self.master.release()
        finally:
            if not (keep and self.finished and lifecycle.reset_all(self.sim.units)):
                lifecycle.free_all(self.sim.units)

    def __enter__(self) -> PreparedRun:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
