"""Iterative: implicit coupling.  Each macro step is repeated from the FMU states saved at t
until every iterated input equals, to atol + rtol |y|, the output at t + h it is connected
to (a fixed point), the iterates given by IQN-ILS (iqn_ils.py).

A pass steps the FMUs in Gauss-Seidel's order, each with the outputs this pass already gave.
Held at their value at t, not iterated: the delay lines (org.hydroleg.delay-line), the
Real inputs of a sampled component (org.hydroleg.sampled) from a component stepped at or
after it (a digital controller samples at t), and the inputs an FMU declares as its
start-of-step values (modelDescription VendorAnnotations, fmus/model_description.py: the
cylinder's rod position and velocity, which it extrapolates over the step itself).  The
unknowns x are the other values from an output that enter an FMU stepped before (or as)
their source; Integer / Boolean ones are iterated plainly.  The first guess of a step extrapolates the values at the last two
communication points linearly.  See docs/masters.md for the stall acceptance and the statistics.

Where the passes run in C (ssp/kernel) and nothing but Real values is iterated, the whole
macro step does (hl_master.c, hl_iterate_step: the states, the passes, the convergence and
stall tests, IQN-ILS), with the same arithmetic in the same order as ``_iterate`` here, the
reference (HYDROLEG_PY_MASTER=1): the same results and statistics bit for bit.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .. import kernel as _kernel
from ..reader import SSPError
from .base import Algorithm, Execution, Ordered, tolerances
from .fixed_step import run_in_c
from .errors import CosimError
from . import iqn_ils
from .io import SavedStates
from .iqn_ils import IQNILS

# a stalled step is accepted: the change has not halved for STALL_ITERS iterations and each
# iterated signal agrees with its input to STALL_REL of its magnitude (its largest so far)
STALL_REL, STALL_ITERS = 1e-3, 5


@dataclass(frozen=True)
class IterativeOptions(Ordered):
    """rtol, atol: the fixed point's tolerance atol + rtol |y|; max_iterations per step;
    ``order``: its passes' (default Simulation.topological_order)."""
    rtol: float = 1e-8
    atol: float = 1e-10
    max_iterations: int = 30

    def __post_init__(self):
        super().__post_init__()
        rtol, atol = tolerances(self.rtol, self.atol)
        object.__setattr__(self, "rtol", rtol)
        object.__setattr__(self, "atol", atol)
        m = self.max_iterations
        if not (isinstance(m, int) and m >= 1):
            raise ValueError(f"max_iterations must be an integer >= 1, got {m!r}")


@dataclass
class _Progress:
    """The smallest largest change of a step so far and the iterations since it halved."""
    best: float = math.inf
    since_best: int = 0


class Iterative(Algorithm):
    name = "iterative"
    Options = IterativeOptions
    NEEDS_STATES = True
    TOPOLOGICAL_ORDER = True

    def setup(self, ex: Execution) -> None:
        super().setup(ex)
        sim, layout, conns = ex.sim, ex.layout, ex.sim.system.connections
        slot, n_o = layout.slot, layout.n_out_region
        pos = {u.name: i for i, u in enumerate(ex.units)}

        def real(c) -> bool:        # the connection carries a Real value
            return layout.is_real(c.start_element, c.start_connector)

        def from_output(c) -> bool:  # its source is an output (not a parameter)
            return layout.is_output(c.start_element, c.start_connector)
        sampled_held = {id(c) for c in conns
                        if from_output(c) and real(c) and not c.delay_line
                        and sim.unit(c.end_element).comp.sampled and pos[c.end_element] <= pos[c.start_element]}
        # inputs the FMU takes as their value at the start of the step (it extrapolates them over
        # the step itself, e.g. the cylinder's rod position with its velocity): held at t too
        start_held = {id(c) for c in conns if c.end_connector in sim.unit(c.end_element).start_of_step}
        held = sampled_held | start_held
        it_conns = [c for c in conns if not c.delay_line and from_output(c) and id(c) not in held]
        self.x_slots = np.asarray(sorted({slot[(c.start_element, c.start_connector)] for c in it_conns
                                          if real(c) and pos[c.end_element] <= pos[c.start_element]}),
                                  dtype=np.intp)
        self.o_slots = np.asarray(sorted({slot[(c.start_element, c.start_connector)] for c in it_conns
                                          if not real(c)}), dtype=np.intp)
        for c in conns:
            if c.delay_line and not real(c):
                raise SSPError(f"connection {c}: a delay line (org.hydroleg.delay-line) must be Real")
        # the Python pass reads feed = [this iteration's values | the outputs at t]
        self.held_in = {(c.end_element, c.end_connector) for c in conns if c.delay_line or id(c) in held}
        self.feed = np.zeros(2 * max(n_o, 1))
        self.idx_feed = self._input_slots(n_o)
        # the first unit that reads an iterated value (held inputs read from n_o on): the ones
        # before it get the same inputs in every pass, so they step once per macro step
        iterated = set(self.x_slots.tolist()) | set(self.o_slots.tolist())
        self.first = next((i for i, ix in enumerate(self.idx_feed) if iterated.intersection(ix.tolist())),
                          len(ex.units))
        self.out_region, self.y_t = layout.out_region, np.empty(n_o)
        self.peak = np.zeros(len(self.x_slots))     # largest |value| of each iterated signal so far
        self.x_last = None                          # the Real iterated values at the last point
        self.stalled_on: dict[str, int] = {}
        o = self.options
        self.st = {"accepted": self.grid.n_steps, "rejected": 0, "iterations": 0, "max_iterations_used": 0,
                   "stalled": 0, "stalled_worst": 0.0,
                   "rtol": o.rtol, "atol": o.atol, "max_iterations": o.max_iterations,
                   "delay_lines": sum(1 for c in conns if c.delay_line),
                   "sampled_held": len(sampled_held - start_held), "start_of_step_held": len(start_held),
                   "iterated_signals": len(self.x_slots) + len(self.o_slots)}

    def _input_slots(self, held_off: int) -> list[np.ndarray]:
        """Per unit the slots its Real inputs read, the held ones from ``held_off`` on."""
        slot, feeds = self.ex.layout.slot, self.ex.layout.feeds
        return [np.asarray([slot[feeds[(u.name, cn)]] + (held_off if (u.name, cn) in self.held_in else 0)
                            for cn in u.ports.real_in], dtype=np.intp) for u in self.ex.units]

    def initialize(self, t0: float) -> None:
        ex = self.ex
        # the pass in C (ssp/kernel, Gauss-Seidel over one step) when it can: its own signal
        # array [outputs | inputs | outputs at t], the held inputs reading the last part
        self.kernel = self.c_step = None
        if not any(u.ports.slow for u in ex.units):
            n_sig = len(ex.layout.signals)
            self.sig2 = np.zeros(n_sig + ex.layout.n_out_region)
            self.kernel = _kernel.prepare_step(ex.units, self.sig2, "gauss-seidel", in_idx=self._input_slots(n_sig))
        if not len(self.o_slots):   # the whole step in C: only Real values are iterated
            o = self.options
            self.c_step = _kernel.prepare_iterate(self.kernel, self.x_slots, self.peak, o.rtol, o.atol,
                                                  o.max_iterations, (STALL_REL, STALL_ITERS),
                                                  (iqn_ils.OMEGA0, iqn_ils.MAX_COLUMNS, iqn_ils.RCOND),
                                                  self.first)
        if self.kernel is not None and self.c_step is None:
            self.first = 0      # the C pass (_evaluate_c) steps every unit
        # nothing to iterate (every coupling held: delay lines, sampled and start-of-step
        # inputs): the step is one Gauss-Seidel pass, so the whole loop runs in C as
        # Gauss-Seidel's does, on sig2 with its held part refreshed each step (the same bits)
        self.gs_loop = None
        if self.c_step is not None and not len(self.x_slots):
            n_sig = len(ex.layout.signals)
            self.gs_loop = _kernel.prepare(ex.units, [1] * len(ex.units), self.sig2, "gauss-seidel",
                                           ex.observer.rows, ex.layout.perm, ex.observer.every, slow=False,
                                           hold=(n_sig, ex.layout.n_out_region), in_idx=self._input_slots(n_sig))
        self.states = SavedStates(ex.units[self.first:], ex.failures)

    def advance(self, k0: int, k1: int) -> None:
        if self.gs_loop is None:
            return super().advance(k0, k1)
        signals, sig2, n_sig = self.ex.layout.signals, self.sig2, len(self.ex.layout.signals)
        sig2[:n_sig] = signals

        def back() -> None:
            signals[:] = sig2[:n_sig]
        run_in_c(self.gs_loop, self.grid, self.ex, k0, k1, after_chunk=back)
        self.st["iterations"] += k1 - k0
        self.st["max_iterations_used"] = max(self.st["max_iterations_used"], 1 if k1 > k0 else 0)

    def do_step(self, t: float, h: float) -> float:
        n_o = self.ex.layout.n_out_region
        self.y_t[:] = self.out_region
        if self.c_step is not None:
            it, converged, change = self._step_c(t, h)
            o_change = np.zeros(0)
        else:
            self.feed[n_o:n_o + n_o] = self.y_t
            self.states.save(t)
            it, converged, change, o_change = self._iterate(t, h)
        if not converged:
            raise self._no_fixed_point(t, it, change, o_change)
        self.st["iterations"] += it + 1
        self.st["max_iterations_used"] = max(self.st["max_iterations_used"], it + 1)
        if self.c_step is None:
            self.states.free()
        return h

    def _step_c(self, t: float, h: float):
        """The step in C (hl_iterate_step, the states kept between steps): (iterations - 1,
        converged, the last changes), as ``_iterate``."""
        layout, sig2 = self.ex.layout, self.sig2
        n_sig = len(layout.signals)
        sig2[:layout.n_out_region] = self.out_region
        sig2[n_sig:] = self.y_t
        res, fail = self.c_step.step(t, h)
        layout.signals[:] = sig2[:n_sig]
        if fail.unit >= 0:
            raise self.ex.failures.kernel(fail, self.ex.units, t, h)
        if res.stalled:
            self._count_stall(res.c_max, res.worst)
        return res.passes - 1, bool(res.converged), self.c_step.change.copy()

    def _iterate(self, t: float, h: float):
        """Passes from the states at t until a fixed point: (iterations - 1, converged, the
        last changes relative to atol + rtol |y| of the Real and of the other iterated values)."""
        rtol, atol = self.options.rtol, self.options.atol
        x, o = self.y_t[self.x_slots], self.y_t[self.o_slots]
        accel, progress = IQNILS(rtol, atol), _Progress()
        np.maximum(self.peak, np.abs(x), out=self.peak)
        x, self.x_last = (x if self.x_last is None else x + (x - self.x_last)), x
        for it in range(self.options.max_iterations):
            xt, ot = self._evaluate(t, h, x, o, first=self.first if it else 0)
            change = np.abs(xt - x) / (atol + rtol * np.abs(xt))
            o_change = np.where(ot == o, 0.0, np.inf)
            if np.all(change <= 1.0) and np.all(o_change <= 1.0):
                return it, True, change, o_change
            if not np.all(np.isfinite(change)):
                return it, False, change, o_change
            if self._stalled(progress, change, o_change, x, xt):
                return it, True, change, o_change
            self.states.restore(t)
            x, o = accel.update(x, xt), ot
        return it, False, change, o_change

    def _stalled(self, progress: _Progress, change, o_change, x, xt) -> bool:
        """A step the iteration cannot resolve further: the FMUs' own noise floor (an FMU with an
        adaptive integrator moves its outputs by its solver tolerance when its inputs move by
        less) or a discontinuity of the coupled map (a switching law: H(x) jumps across x).
        Accepted, counted and warned (finish)."""
        c_max = float(change.max()) if len(change) else 0.0
        if c_max < 0.5 * progress.best:
            progress.best, progress.since_best = c_max, 0
        else:
            progress.since_best += 1
        if not (progress.since_best >= STALL_ITERS and np.all(o_change <= 1.0) and np.all(
                np.abs(xt - x) <= STALL_REL * np.maximum(np.abs(xt), self.peak))):
            return False
        self._count_stall(c_max, int(np.argmax(change)))
        return True

    def _count_stall(self, c_max: float, worst_index: int) -> None:
        worst = self.ex.layout.slot_names.get(int(self.x_slots[worst_index]), "?")
        self.st["stalled"] += 1
        self.st["stalled_worst"] = max(self.st["stalled_worst"], c_max)
        self.stalled_on[worst] = self.stalled_on.get(worst, 0) + 1

    def _evaluate(self, t: float, h: float, x, o, first: int = 0):
        """One pass over the FMUs in order, from unit ``first`` on (the ones before it already
        stepped with the same inputs), from the states at t with the iterated values x, o;
        returns their new values."""
        out_region = self.out_region
        if self.kernel is not None:
            return self._evaluate_c(t, h, x)
        out_region[self.x_slots] = x
        out_region[self.o_slots] = o
        feed, io = self.feed, self.ex.io
        feed[:self.ex.layout.n_out_region] = out_region
        for u, ix in zip(self.ex.units[first:], self.idx_feed[first:]):
            io.set_inputs(u, t, source=feed, idx=ix)
            io.do_step(u, t, h)
            io.get_outputs(u, t + h)
            p = u.ports
            feed[p.out_start:p.out_start + p.n_real_out] = p.out_view
        return out_region[self.x_slots].copy(), out_region[self.o_slots].copy()

    def _evaluate_c(self, t: float, h: float, x):
        layout, sig2, out_region = self.ex.layout, self.sig2, self.out_region
        n_sig = len(layout.signals)
        out_region[self.x_slots] = x
        sig2[:layout.n_out_region] = out_region
        sig2[n_sig:] = self.y_t
        _, fail = self.kernel.run(t, h, 0, 1, 0)
        layout.signals[:] = sig2[:n_sig]
        if fail.unit >= 0:
            raise self.ex.failures.kernel(fail, self.ex.units, t, h)
        return out_region[self.x_slots].copy(), out_region[self.o_slots].copy()

    def _no_fixed_point(self, t: float, it: int, change, o_change) -> CosimError:
        allc = np.full(self.ex.layout.n_out_region, -np.inf)
        allc[self.x_slots] = change
        allc[self.o_slots] = o_change
        allc = np.where(np.isnan(allc), np.inf, allc)
        worst = int(np.argmax(allc))
        return CosimError(f"iterative master: no fixed point after {it + 1} iterations at t={t!r} "
                          f"(largest change relative to atol + rtol |y|: "
                          f"{self.ex.layout.slot_names.get(worst, str(worst))}, {float(allc[worst]):.3g})",
                          result=self.ex.failures.result(), time=t)

    def finish(self) -> dict:
        st = self.st
        if st["stalled"]:
            st["stalled_on"] = dict(sorted(self.stalled_on.items(), key=lambda kv: -kv[1])[:5])
            warnings.warn(f"iterative master: {st['stalled']} step(s) accepted where the iteration stalled "
                          f"(noise floor of the FMUs or a discontinuity; change up to "
                          f"{st['stalled_worst']:.3g} x atol + rtol |y|, within {STALL_REL:g} of the "
                          f"signal; on {', '.join(st['stalled_on'])})", RuntimeWarning, stacklevel=3)
        return st
