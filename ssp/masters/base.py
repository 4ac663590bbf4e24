"""The one interface of the masters, after OSP libcosim's ``cosim::algorithm``
(include/cosim/algorithm/algorithm.hpp), and what a master is given.

A run (simulation.Simulation.run) calls, in this order:

    alg = Master(sim, options, grid)   # refuse what it cannot run, before any FMU is loaded
    alg.setup(execution)               # its plan over the signal layout
    (the FMUs are instantiated and initialised: lifecycle.py)
    alg.initialize(t0)                 # the values at t0 are in the signals
    alg.advance(0, n_steps)            # do_step(t, h) at each communication point
    stats = alg.finish()
    alg.release()                      # after every run, failed or not, before the FMUs go
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .failures import Failures
    from .io import UnitIO
    from .layout import SignalLayout
    from .lifecycle import Unit
    from .observer import RecordingObserver
    from .simulation import Simulation


@dataclass(frozen=True)
class Grid:
    """The communication points t0 + k h, k = 0 .. n_steps: the rows of the result."""
    t0: float
    h: float
    n_steps: int

    @classmethod
    def of(cls, start_time: float, stop_time: float, step_size: float) -> Grid:
        if not (step_size > 0 and math.isfinite(step_size)):
            raise ValueError(f"step_size must be positive and finite, got {step_size!r}")
        if not (math.isfinite(start_time) and math.isfinite(stop_time)) or stop_time < start_time:
            raise ValueError(f"invalid time range [{start_time!r}, {stop_time!r}]")
        n_steps = int(round((stop_time - start_time) / step_size))
        if abs(start_time + n_steps * step_size - stop_time) > 1e-9 * max(1.0, abs(stop_time)):
            raise ValueError(f"(stop_time - start_time) = {stop_time - start_time!r} is not a multiple "
                             f"of step_size {step_size!r}")
        return cls(start_time, float(step_size), n_steps)

    def point(self, k: int) -> float:
        return self.t0 + k * self.h

    def index(self, t: float) -> int:
        """k of the communication point t (= point(k))."""
        return int(round((t - self.t0) / self.h))


@dataclass
class Options:
    """The options of Simulation.run, checked and with their defaults (docs/masters.md)."""
    rtol: float
    atol: float
    max_iterations: int = 30
    min_step: float | None = None
    max_step: float | None = None
    multipliers: dict[str, int] = field(default_factory=dict)   # every component's
    coupling: str | None = None     # the adaptive master's passes: "gauss-seidel" | "jacobi"


@dataclass
class Execution:
    """What a master is set up on."""
    sim: Simulation
    units: list[Unit]          # in the master's order
    layout: SignalLayout
    io: UnitIO
    failures: Failures
    observer: RecordingObserver
    grid: Grid


class Algorithm(ABC):
    name = ""                        # its name in the registry (masters/__init__.py)
    OPTIONS: tuple[str, ...] = ()    # the options of run() it reads among rtol, atol, min_step, max_step,
                                     # coupling
    TOLERANCES = (1e-8, 1e-10)       # defaults of rtol, atol
    NEEDS_STATES = False             # rolls back: fmi2GetFMUstate / fmi2SetFMUstate
    TOPOLOGICAL_ORDER = False        # steps the FMUs in Simulation.topological_order (else SSD order)
    HOLDS_DELAY_LINES = False        # the layout's held copy of the outputs at t, for the delay lines
    ROWS_ARE_STEPS = True            # every FMU steps once per row, inputs held: the rows carry the
                                     # power bonds' energies (energy.py); not with sub-steps

    def __init__(self, sim: Simulation, options: Options, grid: Grid):
        self.sim, self.options, self.grid = sim, options, grid
        self.check()

    def check(self) -> None:
        """Refuse options or a system this master cannot run (ValueError, SSPError)."""
        o = self.options
        if "min_step" not in self.OPTIONS and (o.min_step is not None or o.max_step is not None):
            raise ValueError(f"min_step / max_step apply to the adaptive master, not to {self.name!r}")
        if "coupling" not in self.OPTIONS and o.coupling is not None:
            raise ValueError(f"coupling applies to the adaptive master, not to {self.name!r}")
        if self.NEEDS_STATES:
            lacking = [u.name for u in self.sim.units if not u.md.coSimulation.canGetAndSetFMUstate]
            if lacking:
                raise ValueError(f"{self.name} master: {', '.join(lacking)} cannot get and set its FMU state")

    def parameter_overrides(self) -> dict[str, dict[str, object]]:
        """Parameter values the master sets after the SSD's and the user's: {component: {name: value}}."""
        return {}

    def setup(self, ex: Execution) -> None:
        self.ex = ex

    def initialize(self, t0: float) -> None:
        """The FMUs are initialised and the signals hold their values at t0."""

    @abstractmethod
    def do_step(self, t: float, h: float) -> float:
        """From communication point ``t`` to the next one, ``t + h``; returns the step taken."""

    def advance(self, k0: int, k1: int) -> None:
        """Communication points k0 + 1 .. k1, each reported to the observer."""
        grid, observer = self.grid, self.ex.observer
        for k in range(k0, k1):
            self.do_step(grid.point(k), grid.h)
            observer.step_complete(k + 1, grid.point(k + 1))

    def finish(self) -> dict:
        """The run's statistics (Result.stats)."""
        return {"accepted": self.grid.n_steps, "rejected": 0}

    def release(self) -> None:
        """Whatever it holds of the FMUs, before they are reset or freed; after every run, failed
        or not: the FMU states a step in C keeps (``c_step``, the iterative and adaptive
        masters'), not those of units that failed hard (their instance may be gone)."""
        c_step = getattr(self, "c_step", None)
        if c_step is not None:
            c_step.free(skip=[i for i, u in enumerate(self.ex.units) if u.failed_hard])
            self.c_step = None
