"""Jacobi: every FMU sees the outputs of the previous communication point.

At each point all FMUs get their inputs, then all step, then all publish their outputs (in C:
fixed_step.py, ssp/kernel/hl_master.c jacobi_pass).
Multirate is Jacobi with a per-unit decimation factor m (its SSD annotation
org.hydroleg.multirate, or ``multipliers``): a unit steps only at every m-th point, over
m steps, and publishes its outputs right after its step.  See docs/masters.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping

from .fixed_step import FixedStep


@dataclass(frozen=True)
class MultirateOptions:
    """``multipliers``: {component: m}, integers >= 1, over its SSD annotation
    org.hydroleg.multirate (the others keep theirs, default 1)."""
    multipliers: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self):
        for cname, m in dict(self.multipliers).items():
            if not (isinstance(m, int) and m >= 1):
                raise ValueError(f"multiplier of {cname!r} must be an integer >= 1, got {m!r}")
        object.__setattr__(self, "multipliers", MappingProxyType(dict(self.multipliers)))


class Jacobi(FixedStep):
    name = "jacobi"


class Multirate(Jacobi):
    name = "multirate"
    Options = MultirateOptions

    @property
    def ROWS_ARE_STEPS(self) -> bool:   # noqa: N802 -- a unit stepping over m rows holds its inputs m rows
        return all(m == 1 for m in self.options.multipliers.values())

    def check(self, sim, grid) -> None:
        """Every component's multiplier (its annotation, then ``multipliers``) into the run's
        options; refused: one for an unknown component, steps not a multiple of one."""
        super().check(sim, grid)
        mult = {c.name: c.step_multiplier for c in sim.system.components}
        for cname, m in self.configured.multipliers.items():
            if cname not in mult:
                raise ValueError(f"multiplier for unknown component {cname!r}")
            mult[cname] = m
        self.options = replace(self.configured, multipliers=MappingProxyType(mult))
        for c in sim.system.components:
            if grid.n_steps % mult[c.name]:
                raise ValueError(f"multirate: {self.grid.n_steps} steps are not a multiple of {c.name}'s "
                                 f"multiplier {mult[c.name]}")

    def decimation(self) -> list[int]:
        return [self.options.multipliers[u.name] for u in self.ex.units]
