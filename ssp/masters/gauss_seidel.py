"""Gauss-Seidel: the FMUs step one after the other, each with the outputs its predecessors
computed in this step.

The order is Simulation.topological_order (components annotated org.hydroleg.sampled first),
or the ``order`` given; an algebraic loop (direct feedthrough all around a cycle) has no such
order and is refused (AlgebraicLoopError).  A delay line (org.hydroleg.delay-line) carries
the value of the start of the step, as in Jacobi: its inputs read the layout's held copy of
the outputs at t.  The steps run in C (fixed_step.py, ssp/kernel/hl_master.c
gauss_seidel_pass).  See docs/masters.md.
"""
from __future__ import annotations

from .base import Ordered
from .errors import AlgebraicLoopError
from .fixed_step import FixedStep


def algebraic_loop_error(sim, who: str = "gauss-seidel", instead: str = "--master iterative (fixed point) "
                         "or jacobi") -> AlgebraicLoopError | None:
    """The error for a system with an algebraic loop, which no sequential order can step
    (``who``: the master, ``instead``: what to use); None without one."""
    loops = sim.algebraic_loops()
    if not loops:
        return None
    desc = "; ".join(" -> ".join(f"'{c}'" for c in lp + lp[:1]) for lp in loops)
    return AlgebraicLoopError(
        f"{who}: algebraic loop (direct feedthrough declared in every FMU of the "
        f"cycle) through components {desc}: a sequential master cannot order it; use {instead}", loops)


class GaussSeidel(FixedStep):
    name = "gauss-seidel"
    Options = Ordered            # ``order``: default Simulation.topological_order
    TOPOLOGICAL_ORDER = True
    HOLDS_DELAY_LINES = True

    def check(self, sim, grid) -> None:
        super().check(sim, grid)
        err = algebraic_loop_error(sim)
        if err is not None:
            raise err
