"""Iterative: implicit coupling.  Each macro step is repeated from the FMU states saved at t
until every iterated input equals, to atol + rtol |y|, the output at t + h it is connected
to (a fixed point), the iterates given by IQN-ILS (in C: hl_master.c iqn_update).

A pass steps the FMUs in Gauss-Seidel's order, each with the outputs this pass already gave.
Held at their value at t, not iterated: the delay lines (org.hydroleg.delay-line), the
Real inputs of a sampled component (org.hydroleg.sampled) from a component stepped at or
after it (a digital controller samples at t), and the inputs an FMU declares as its
start-of-step values (modelDescription VendorAnnotations, fmus/model_description.py: the
cylinder's rod position and velocity, which it extrapolates over the step itself).  The
unknowns x are the other values from an output that enter an FMU stepped before (or as)
their source; Integer / Boolean ones are iterated plainly.  The first guess of a step extrapolates the values at the last two
communication points linearly.  See docs/masters.md for the stall acceptance and the statistics.

The macro step runs in C, its one implementation (ssp/kernel/hl_master.c, hl_iterate_step: the
states, the passes, the convergence and stall tests, IQN-ILS; constants in hl_master.h); this
module sets it up and reports.  The Python reference it is tested against is
tests/masters/oracle.py.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .. import kernel as _kernel
from ..reader import SSPError
from .base import Algorithm, Execution, Ordered, tolerances
from .fixed_step import run_in_c
from .errors import CosimError

# a stalled step is accepted: the change has not halved for STALL_ITERS iterations and each
# iterated signal agrees with its input to STALL_REL of its magnitude (its largest so far)
STALL_REL, STALL_ITERS = _kernel.C["HL_STALL_REL"], _kernel.C["HL_STALL_ITERS"]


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
        # the held inputs read the outputs at t, a copy after the signals (initialize)
        self.held_in = {(c.end_element, c.end_connector) for c in conns if c.delay_line or id(c) in held}
        # the first unit that reads an iterated value (held inputs read from n_o on): the ones
        # before it get the same inputs in every pass, so they step once per macro step
        iterated = set(self.x_slots.tolist()) | set(self.o_slots.tolist())
        reads = [set(ix.tolist()) | {p.source for p in u.ports.other_in_ports}
                 for u, ix in zip(ex.units, self._input_slots(n_o))]
        self.first = next((i for i, r in enumerate(reads) if iterated & r), len(ex.units))
        self.out_region, self.y_t = layout.out_region, np.empty(n_o)
        self.peak = np.zeros(len(self.x_slots))     # largest |value| of each iterated signal so far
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
        """The macro step in C over a Gauss-Seidel step kernel on its own signal array
        [outputs | inputs | outputs at t], the held inputs reading the last part."""
        ex = self.ex
        n_sig = len(ex.layout.signals)
        self.sig2 = np.zeros(n_sig + ex.layout.n_out_region)
        self.kernel = _kernel.prepare_step(ex.units, self.sig2, "gauss-seidel", in_idx=self._input_slots(n_sig))
        o = self.options
        self.c_step = _kernel.IterateStep(self.kernel, self.x_slots, self.o_slots, self.peak, o.rtol, o.atol,
                                          o.max_iterations, self.first)
        # nothing to iterate (every coupling held: delay lines, sampled and start-of-step
        # inputs): the step is one Gauss-Seidel pass, so the whole loop runs in C as
        # Gauss-Seidel's does, on sig2 with its held part refreshed each step (the same bits)
        self.gs_loop = None
        if not len(self.x_slots) and not len(self.o_slots):
            self.gs_loop = _kernel.prepare(ex.units, [1] * len(ex.units), self.sig2, "gauss-seidel",
                                           ex.observer.rows, ex.layout.perm, ex.observer.every,
                                           hold=(n_sig, ex.layout.n_out_region), in_idx=self._input_slots(n_sig))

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
        """One macro step in C (hl_iterate_step, the states kept between steps)."""
        layout, sig2 = self.ex.layout, self.sig2
        n_sig = len(layout.signals)
        self.y_t[:] = self.out_region
        sig2[:layout.n_out_region] = self.out_region
        sig2[n_sig:] = self.y_t
        res, fail = self.c_step.step(t, h)
        layout.signals[:] = sig2[:n_sig]
        if fail.unit >= 0:
            raise self.ex.failures.kernel(fail, self.ex.units, t, h)
        if res.stalled:
            self._count_stall(res.c_max, res.worst)
        if not res.converged:
            raise self._no_fixed_point(t, res.passes - 1, self.c_step.change.copy(), self.c_step.o_change.copy())
        self.st["iterations"] += res.passes
        self.st["max_iterations_used"] = max(self.st["max_iterations_used"], res.passes)
        return h

    def _count_stall(self, c_max: float, worst_index: int) -> None:
        worst = self.ex.layout.slot_names.get(int(self.x_slots[worst_index]), "?")
        self.st["stalled"] += 1
        self.st["stalled_worst"] = max(self.st["stalled_worst"], c_max)
        self.stalled_on[worst] = self.stalled_on.get(worst, 0) + 1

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
