"""Adaptive: error-controlled macro steps with rejection and rollback (fmi2GetFMUstate /
fmi2SetFMUstate) between the communication points.

Step doubling: from the states saved at t, one pass of H (outputs y_H), roll back, two passes
of H/2 (outputs y_H/2, kept if accepted).  A pass is a Gauss-Seidel step (``coupling``
"gauss-seidel", the default: the FMUs in the Gauss-Seidel master's order, each with its
predecessors' new outputs, the delay lines read at the start of the pass, as that master's
step) or a Jacobi step (``coupling`` "jacobi"; the default too on a system with an algebraic
loop, which no order can step).  Error over the connected Real outputs (the coupling signals):
    err = max_i |y_H,i - y_H/2,i| / (atol + rtol max(|y_H/2,i|, peak_i)),
peak_i the largest |y_i| at accepted points so far.  err <= 1 accepts; else the FMUs are
rolled back to t and H shrinks (the controller, in C; the steps taken lie on its grid of sizes,
so that what the FMUs compute per step size stays cached).  No macro step crosses a
communication point.  See docs/masters.md for the forced and stalled steps and the
transmission lines.

A non-finite output in any of the three passes makes the estimate non-finite (rejected; at
min_step a CosimError) and skips the passes after it (a Gauss-Seidel pass stops after the unit
that gave it).

The stepping runs in C, its one implementation (ssp/kernel/hl_master.c: hl_adaptive_step, the
states, the three passes, the error, the controller, the statistics; hl_adaptive_run, the
intervals with their rows; constants in hl_master.h); this module sets it up and reports.  The
Python reference it is tested against is tests/masters/oracle.py.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .. import kernel as _kernel
from . import normalise
from .base import Algorithm, Execution, Ordered, tolerances
from .fixed_step import CHUNK
from .errors import CosimError
from .gauss_seidel import algebraic_loop_error

# communication points a fixed-delay transmission line keeps (HL_LINE_HIST, components/common/hl_line.h)
LINE_HISTORY = 128
LINE_MIN_STEP_DIV = 32   # the smallest step on line systems: T_line / 32
COUPLINGS = ("gauss-seidel", "jacobi")   # the passes (option ``coupling``)


def line_delays(sim, max_step: float) -> dict[str, float]:
    """The delays T_line of the transmission-line components (those at an end of an
    org.hydroleg.delay-line connection with a T_line parameter and tlm set).  A line whose
    T_line is 0 (its delay is the communication step, for fixed-step masters) gets
    T_line = max_step for the run: under a varying step its delay stays fixed (the component
    keeps the waves it received, components/common/hl_line.h).  Returns {component: T_line}."""
    ends = {e for c in sim.system.connections if c.delay_line for e in (c.start_element, c.end_element)}
    out = {}
    for name in sorted(ends):
        u = sim.unit(name)
        if "T_line" not in u.vars or not sim.parameter_values[name].get("tlm", False):
            continue
        T = float(sim.parameter_values[name].get("T_line", u.vars["T_line"].start or 0.0))
        out[name] = T if T > 0.0 else float(max_step)
    return out


def step_bounds(min_step, max_step) -> tuple[float | None, float | None]:
    """The options min_step, max_step as floats (None: the default, set by the run's step);
    ValueError unless each given one is positive and finite and min_step <= max_step."""
    lo, hi = (None if v is None else float(v) for v in (min_step, max_step))
    for v in (lo, hi):
        if v is not None and not (0 < v and math.isfinite(v)):
            raise ValueError(f"need 0 < min_step <= max_step, got {lo!r}, {hi!r}")
    if lo is not None and hi is not None and lo > hi:
        raise ValueError(f"need 0 < min_step <= max_step, got {lo!r}, {hi!r}")
    return lo, hi


@dataclass(frozen=True)
class AdaptiveOptions(Ordered):
    """rtol, atol: the error's tolerance atol + rtol max(|y|, peak); min_step, max_step: the
    macro steps' bounds (default step_size / 1000 and step_size; with transmission lines
    T_line / 16); coupling: the passes, "gauss-seidel" (default) or "jacobi"; ``order``: the
    Gauss-Seidel passes' (default Simulation.topological_order)."""
    rtol: float = 1e-3
    atol: float = 1e-6
    min_step: float | None = None
    max_step: float | None = None
    coupling: str | None = None

    def __post_init__(self):
        super().__post_init__()
        for k, v in zip(("rtol", "atol", "min_step", "max_step"),
                        tolerances(self.rtol, self.atol) + step_bounds(self.min_step, self.max_step)):
            object.__setattr__(self, k, v)
        if self.coupling is not None and normalise(self.coupling) not in COUPLINGS:
            raise ValueError(f"coupling must be one of {', '.join(COUPLINGS)}, got {self.coupling!r}")


class Adaptive(Algorithm):
    name = "adaptive"
    Options = AdaptiveOptions
    NEEDS_STATES = True
    ROWS_ARE_STEPS = False   # macro steps between the rows
    DEFAULT_COUPLING = "gauss-seidel"

    # Gauss-Seidel passes: the units in Simulation.topological_order (or ``order``), the
    # delay lines reading the layout's held copy of the outputs at the start of the pass
    @property
    def TOPOLOGICAL_ORDER(self) -> bool:   # noqa: N802 -- Algorithm's flag, per run here
        return self.coupling == "gauss-seidel"

    @property
    def HOLDS_DELAY_LINES(self) -> bool:   # noqa: N802
        return self.coupling == "gauss-seidel"

    def check(self, sim, grid) -> None:
        """The run's step bounds (from the options and the step, the transmission lines' delays)
        and coupling; refused: bounds that do not fit the step or the lines, an explicit
        Gauss-Seidel coupling on a system with an algebraic loop."""
        super().check(sim, grid)
        o, step_size = self.options, grid.h
        max_step = float(step_size if o.max_step is None else o.max_step)
        self.line_delay = line_delays(sim, max_step)
        T_min = min(self.line_delay.values()) if self.line_delay else None
        min_step = o.min_step
        if min_step is None:   # with transmission lines: T_line / 16 (their history, below)
            min_step = max(1e-3 * step_size, T_min / 16) if self.line_delay else 1e-3 * step_size
        min_step = float(min_step)
        if not (0 < min_step <= max_step and math.isfinite(max_step)):
            raise ValueError(f"adaptive master: need 0 < min_step <= max_step, got {min_step!r}, {max_step!r}")
        if max_step > step_size * (1 + 1e-12):
            raise ValueError(f"adaptive master: max_step {max_step!r} exceeds step_size {step_size!r}, "
                             "the output interval and communication grid: use a larger step_size")
        if self.line_delay and max_step > T_min * (1 + 1e-9):
            raise ValueError(f"adaptive master: max_step {max_step!r} exceeds the delay T_line = {T_min!r} "
                             "of a transmission line: steps up to the line delay only")
        # a step H is judged by two FMU steps of H/2 (step doubling), and a line keeps the
        # waves of LINE_HISTORY - 1 FMU steps within its delay: H >= T_line / 32 leaves room
        if self.line_delay and min_step < T_min / LINE_MIN_STEP_DIV * (1 - 1e-9):
            raise ValueError(f"adaptive master: min_step {min_step!r} is below T_line / {LINE_MIN_STEP_DIV} = "
                             f"{T_min / LINE_MIN_STEP_DIV!r}: a transmission line keeps the waves of "
                             f"{LINE_HISTORY - 1} FMU steps (half steps of the adaptive master) within its delay")
        self.min_step, self.max_step = min_step, max_step
        self.coupling = self._coupling()

    def _coupling(self) -> str:
        """The passes, from the option ``coupling`` (default DEFAULT_COUPLING; Jacobi where an
        algebraic loop leaves no Gauss-Seidel order, which an explicit "gauss-seidel" refuses)."""
        c = getattr(self.options, "coupling", None)   # ECCO has none: Jacobi
        if c is None:
            return "jacobi" if self.DEFAULT_COUPLING == "jacobi" or self.sim.algebraic_loops() else "gauss-seidel"
        name = normalise(c)   # one of COUPLINGS (the options' check)
        err = name == "gauss-seidel" and algebraic_loop_error(self.sim, f"{self.name} master, coupling gauss-seidel",
                                                              "coupling 'jacobi' (or --master iterative)")
        if err:
            raise err
        return name

    def parameter_overrides(self) -> dict[str, dict[str, object]]:
        return {name: {"T_line": T} for name, T in self.line_delay.items()}

    def setup(self, ex: Execution) -> None:
        super().setup(ex)
        layout = ex.layout
        self.err_slots = layout.coupling_outputs()
        self.err_idx = np.asarray(self.err_slots, dtype=np.intp)
        self.real_out = np.asarray([s for u in ex.units for s in range(u.ports.out_start,
                                                                         u.ports.out_start + u.ports.n_real_out)],
                                   dtype=np.intp)
        self.out_region = layout.out_region
        self.limiting: dict[str, int] = {}
        o = self.options
        self.st = {"accepted": 0, "rejected": 0, "forced": 0, "stalled": 0, "do_steps": 0,
                   "h_min": math.inf, "h_max": 0.0, "rtol": o.rtol, "atol": o.atol,
                   "min_step": self.min_step, "max_step": self.max_step, "coupling": self.coupling,
                   "line_delay": min(self.line_delay.values()) if self.line_delay else None}

    def initialize(self, t0: float) -> None:
        ex, o = self.ex, self.options
        layout = ex.layout
        self.peak = np.abs(self.out_region[self.err_idx])
        self.kernel = _kernel.prepare_step(ex.units, layout.signals, self.coupling,
                                           hold=(layout.hold_off, layout.n_hold))
        self.c_step = _kernel.AdaptiveStep(self.kernel, self.err_idx, len(self.out_region), self.peak,
                                           o.rtol, o.atol, self.min_step, self.max_step)

    def advance(self, k0: int, k1: int) -> None:
        """Communication points k0 + 1 .. k1 in C (hl_adaptive_run: each interval and its row),
        in chunks as the fixed-step masters' (one per row when someone waits for the rows)."""
        grid, observer = self.grid, self.ex.observer
        self.c_step.record_into(observer.rows, self.ex.layout.perm, observer.every)
        chunk = observer.every if observer.on_row is not None else CHUNK
        k = k0
        while k < k1:
            k_end = min(k1, k + chunk)
            res, fail, n_rows, _ = self.c_step.run(grid.t0, grid.h, k, k_end, observer.n_rows)
            observer.rows_recorded(n_rows)
            self._raise_c(res, fail)
            observer.rows_written(n_rows, k_end)
            k = k_end

    def do_step(self, t: float, h: float) -> float:
        """The macro steps from communication point t until the next one, in C (hl_adaptive_step,
        the states kept between steps)."""
        self._raise_c(*self.c_step.step(t, self.grid.point(self.grid.index(t) + 1)))
        return h

    def _raise_c(self, res, fail) -> None:
        """A C interval's failure raised (nothing when it went well)."""
        if res.status == _kernel.AD_FAIL_FMI:
            raise self.ex.failures.kernel(fail, self.ex.units, res.fail_t, res.fail_h)
        if res.status == _kernel.AD_NONFINITE_AT_MIN:
            raise self._nonfinite_at_min(res.fail_t, res.fail_h)

    def _nonfinite_at_min(self, t: float, hh: float) -> CosimError:
        """The estimate from t over the minimum step hh was not finite: the first non-finite
        output (the signals hold the pass that gave it), else the error itself."""
        for u in self.ex.units:
            self.ex.io.check_finite(u, t + hh)
        return CosimError(f"adaptive master: non-finite coupling error at t={t!r} "
                          f"with the minimum step {self.min_step!r}", result=self.ex.failures.result(), time=t)

    def _c_stats(self) -> None:
        """The statistics the C step accumulated, into st and limiting (in the order in which
        each signal was first counted, as the Python path inserts them)."""
        c, st = self.c_step, self.st
        for key in ("accepted", "rejected", "forced", "stalled", "do_steps", "h_min", "h_max"):
            st[key] = getattr(c.ad, key)
        names = self.ex.layout.slot_names
        order = sorted((int(f), i) for i, f in enumerate(c.first_seen) if f >= 0)
        self.limiting = {names[self.err_slots[i]]: int(c.limiting[i]) for _, i in order}

    def finish(self) -> dict:
        st = self.st
        if self.c_step is not None:   # ECCO steps in Python (ecco.py)
            self._c_stats()
        st["limiting"] = dict(sorted(self.limiting.items(), key=lambda kv: -kv[1])[:5])
        if st["forced"]:
            warnings.warn(f"adaptive master: {st['forced']} step(s) accepted at min_step "
                          f"{self.min_step!r} with the error above tolerance", RuntimeWarning, stacklevel=3)
        if st["stalled"]:
            warnings.warn(f"adaptive master: {st['stalled']} step(s) accepted with the error above "
                          "tolerance because shrinking the step did not reduce it (a jump passed "
                          "through within a step)", RuntimeWarning, stacklevel=3)
        return st
