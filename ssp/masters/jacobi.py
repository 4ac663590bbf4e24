"""Jacobi: every FMU sees the outputs of the previous communication point.

At each point all FMUs get their inputs, then all step, then all publish their outputs (in C:
fixed_step.py, ssp/kernel/hl_master.c jacobi_pass).
Multirate is Jacobi with a per-unit decimation factor m (its SSD annotation
org.hydroleg.multirate, or ``multipliers``): a unit steps only at every m-th point, over
m steps, and publishes its outputs right after its step.  See docs/masters.md.
"""
from __future__ import annotations

from .fixed_step import FixedStep


class Jacobi(FixedStep):
    name = "jacobi"


class Multirate(Jacobi):
    name = "multirate"

    @property
    def ROWS_ARE_STEPS(self) -> bool:   # noqa: N802 -- a unit stepping over m rows holds its inputs m rows
        return all(m == 1 for m in self.options.multipliers.values())

    def check(self) -> None:
        super().check()
        mult = self.options.multipliers
        for c in self.sim.system.components:
            if self.grid.n_steps % mult[c.name]:
                raise ValueError(f"multirate: {self.grid.n_steps} steps are not a multiple of {c.name}'s "
                                 f"multiplier {mult[c.name]}")

    def decimation(self) -> list[int]:
        return [self.options.multipliers[u.name] for u in self.ex.units]
