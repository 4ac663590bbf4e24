"""The one interface of the masters, after OSP libcosim's ``cosim::algorithm``
(include/cosim/algorithm/algorithm.hpp), and what a master is given.

A master is an object built with its own options, as libcosim's algorithms are
(``Jacobi()``, ``Adaptive(rtol=1e-4, coupling="jacobi")``; by name:
``hydroleg.ssp.masters.create("adaptive", rtol=1e-4)``): its configuration, with the defaults
and checks of its ``Options``, refused at construction when foreign or bad.  What a run is
made of comes later.  A run (simulation.Simulation.prepare, then prepared.PreparedRun) calls,
in this order:

    alg = Master(**options)            # its configuration (ValueError: a foreign or bad option)
    alg.check(sim, grid)               # refuse a system it cannot run, before any FMU is loaded;
                                       # settle what depends on the system (multipliers, coupling)
    alg.setup(execution)               # its plan over the wiring: its units, the signal layout
    (the FMUs are instantiated and initialised: lifecycle.py)
    alg.initialize(t0)                 # the values at t0 are in the signals
    alg.advance(0, n_steps)            # do_step(t, h) at each communication point
    stats = alg.finish()
    alg.release()                      # after every run, failed or not, before the FMUs go

One master object may run several runs, one after the other (check and setup start each
afresh).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, fields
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


# ------------------------------------------------------------------ options
def tolerances(rtol, atol) -> tuple[float, float]:
    """rtol, atol as floats; ValueError unless finite, >= 0 and not both 0."""
    rtol, atol = float(rtol), float(atol)
    if not (rtol >= 0 and atol >= 0 and rtol + atol > 0 and math.isfinite(rtol + atol)):
        raise ValueError(f"rtol, atol must be finite, >= 0 and not both 0, got {rtol!r}, {atol!r}")
    return rtol, atol


def unit_order(order) -> tuple[str, ...] | None:
    """The option ``order`` (component names, the order a master steps the FMUs in) as a tuple."""
    if order is None:
        return None
    if isinstance(order, str) or not all(isinstance(n, str) for n in order):
        raise ValueError(f"order must be a list of component names, got {order!r}")
    return tuple(order)


@dataclass(frozen=True)
class NoOptions:
    """The options of a master that has none."""


@dataclass(frozen=True)
class Ordered:
    """``order``: the order a sequential master steps the FMUs in (default: the system's
    Simulation.topological_order); a permutation of the component names (checked by check)."""
    order: tuple[str, ...] | None = None

    def __post_init__(self):
        object.__setattr__(self, "order", unit_order(self.order))


def foreign_options(master: str, foreign: list[str], takes: tuple[str, ...]) -> str:
    """The message for options ``foreign`` given to ``master``, which takes ``takes``: which
    masters they apply to, and the master's own."""
    from . import takers
    hints = []
    for k in foreign:
        owners = takers(k)
        if owners:
            who = owners[0] if len(owners) == 1 else f"{', '.join(owners[:-1])} and {owners[-1]}"
            hints.append(f"{k} applies to the {who} master{'s' if len(owners) > 1 else ''}")
    return (f"{master} master: {', '.join(foreign)} {'is not an option' if len(foreign) == 1 else 'are not options'} "
            f"of it (its options: {', '.join(takes) or 'none'})" + (f"; {'; '.join(hints)}" if hints else ""))


@dataclass
class Execution:
    """What a master is set up on: the run's wiring (Simulation.prepare)."""
    sim: Simulation
    units: list[Unit]          # in the master's order
    layout: SignalLayout
    io: UnitIO
    failures: Failures
    observer: RecordingObserver
    grid: Grid


class Algorithm(ABC):
    name = ""                        # its name in the registry (masters/__init__.py)
    Options: type = NoOptions        # its options: a frozen dataclass, their defaults, their checks
    OPTIONS: tuple[str, ...] = ()    # their names (from Options, for each subclass)
    NEEDS_STATES = False             # rolls back: fmi2GetFMUstate / fmi2SetFMUstate
    TOPOLOGICAL_ORDER = False        # steps the FMUs in Simulation.topological_order (else SSD order)
    HOLDS_DELAY_LINES = False        # the layout's held copy of the outputs at t, for the delay lines
    ROWS_ARE_STEPS = True            # every FMU steps once per row, inputs held: the rows carry the
                                     # power bonds' energies (energy.py); not with sub-steps

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.OPTIONS = tuple(f.name for f in fields(cls.Options))

    def __init__(self, **options):
        """The master configured with ``options`` (those of its Options; None: the default).
        ValueError naming the master and its options for a foreign one or a bad value."""
        self.given = {k: v for k, v in options.items() if v is not None}   # as given (Result.meta)
        foreign = [k for k in self.given if k not in self.OPTIONS]
        if foreign:
            raise ValueError(foreign_options(self.name, foreign, self.OPTIONS))
        try:
            self.configured = self.Options(**self.given)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{self.name} master: {e}") from None
        self.options = self.configured   # the run's: completed by check where they depend on the system

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{k}={v!r}' for k, v in self.given.items())})"

    def check(self, sim: Simulation, grid: Grid) -> None:
        """Refuse a system this master cannot run on ``grid`` (ValueError, SSPError), before any
        FMU is loaded, and settle what its run takes from the system."""
        self.sim, self.grid = sim, grid
        self.options = self.configured
        if self.NEEDS_STATES:
            lacking = [u.name for u in sim.units if not u.md.coSimulation.canGetAndSetFMUstate]
            if lacking:
                raise ValueError(f"{self.name} master: {', '.join(lacking)} cannot get and set its FMU state")

    def unit_order(self, sim: Simulation) -> list[str]:
        """The component names in the order it steps them: its option ``order`` where it has
        one and it is given, else Simulation.topological_order (TOPOLOGICAL_ORDER) or SSD order."""
        names = [u.name for u in sim.units]
        order = getattr(self.options, "order", None)
        if order is not None:
            run_order = list(order)
        else:
            run_order = sim.topological_order() if self.TOPOLOGICAL_ORDER else list(names)
        if sorted(run_order) != sorted(names) or len(set(run_order)) != len(names):
            raise ValueError(f"order must be a permutation of the component names {names}, got {run_order}")
        return run_order

    def parameter_overrides(self) -> dict[str, dict[str, object]]:
        """Parameter values the master sets after the SSD's and the user's: {component: {name: value}}."""
        return {}

    def setup(self, ex: Execution) -> None:
        self.ex = ex
        self.sim, self.grid = ex.sim, ex.grid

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
