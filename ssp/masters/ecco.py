"""ECCO: energy-conservation-based step control (Sadjina et al. 2017, "Energy
conservation-based co-simulation"; OSP libcosim's ``ecco_algorithm``), a mode of the
adaptive master (``--master ecco``).

Jacobi macro steps between the communication points, as the adaptive master's, whose size
a PI controller (step_control.EccoController) sets from the power bonds' energy residual
(org.hydroleg.power-bonds, docs/energy.md) after each step:

    dE_b = H |P_a - P_b|,  P_a = e_a f_a, P_b = e_b f_b   (each side's values after the step:
                                                           its outputs at t + H, its inputs held)
    err  = max_b dE_b / (atol + rtol H max(|P_a|, |P_b|))

No step is rejected and no FMU state is saved (as libcosim's): the residual steers the next
step.  Bonds through a transmission line are left out (a TLM line holds energy in transit
and keeps the bond's energy by construction); a system without another bond is refused.
Deterministic: the same step sequence bit for bit on every run (Result.stats["step_sizes"]).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import kernel as _kernel
from . import energy
from .adaptive import Adaptive, step_bounds
from .base import Algorithm, tolerances
from .errors import CosimError
from .step_control import EccoController


@dataclass(frozen=True)
class EccoOptions:
    """rtol of the energy level per step, atol [J]; min_step, max_step as the adaptive
    master's.  No ``coupling`` (Jacobi steps, as libcosim's) and no ``order``."""
    rtol: float = 1e-2
    atol: float = 1e-6
    min_step: float | None = None
    max_step: float | None = None

    def __post_init__(self):
        for k, v in zip(("rtol", "atol", "min_step", "max_step"),
                        tolerances(self.rtol, self.atol) + step_bounds(self.min_step, self.max_step)):
            object.__setattr__(self, k, v)


class Ecco(Adaptive):
    name = "ecco"
    Options = EccoOptions
    NEEDS_STATES = False
    DEFAULT_COUPLING = "jacobi"

    def check(self, sim, grid) -> None:
        super().check(sim, grid)
        system = sim.system
        self.bonds = [b for b in system.power_bonds
                      if energy.line_params(system, b, sim.parameter_values) is None]
        if not self.bonds:
            raise ValueError(f"ecco master: system {system.name!r} declares no power bond outside a "
                             "transmission line (org.hydroleg.power-bonds, docs/energy.md)")

    def setup(self, ex) -> None:
        super().setup(ex)
        slot = ex.layout.slot
        self.bond_idx = np.asarray([[slot[(b.a.element, b.a.effort)], slot[(b.a.element, b.a.flow)],
                                     slot[(b.b.element, b.b.effort)], slot[(b.b.element, b.b.flow)]]
                                    for b in self.bonds], dtype=np.intp)
        self.st.update({"rejected": 0, "err_max": 0.0, "bonds": [b.name for b in self.bonds]})
        self.step_sizes: list[float] = []
        self.residual_J = np.zeros(len(self.bonds))      # per bond: sum of H (P_a - P_b)
        self.transferred_J = np.zeros(len(self.bonds))   # per bond: sum of H max(|P_a|, |P_b|)

    def initialize(self, t0: float) -> None:
        """Its own macro steps (below, the one implementation of ECCO's control) over Jacobi
        passes in C (a single-step kernel)."""
        self.kernel = _kernel.prepare_step(self.ex.units, self.ex.layout.signals, "jacobi")
        self.c_step = None
        self.control = EccoController(self.min_step, self.max_step)

    def advance(self, k0: int, k1: int) -> None:
        Algorithm.advance(self, k0, k1)

    def do_step(self, t: float, h: float) -> float:
        """Macro steps from communication point t until the next one."""
        t_next, landed = self.grid.point(self.grid.index(t) + 1), False
        while not landed:
            t, landed = self._macro_step(t, t_next)
        return h

    def _pass(self, t: float, hh: float) -> None:
        """One Jacobi step in C; a non-finite output is judged by the caller."""
        ex = self.ex
        _, fail = self.kernel.run(t, hh, 0, 1, 0)
        if fail.unit >= 0:
            err = ex.failures.kernel(fail, ex.units, t, hh, nonfinite=False)
            if err is not None:
                raise err

    def _macro_step(self, t: float, t_next: float) -> tuple[float, bool]:
        ctl, st, s = self.control, self.st, self.ex.layout.signals
        hh, land = ctl.first(t_next - t)
        self._pass(t, hh)
        if not np.isfinite(self.out_region[self.real_out]).all():
            for u in self.ex.units:
                self.ex.io.check_finite(u, t + hh)
            raise CosimError(f"ecco master: non-finite output at t={t + hh!r}",
                             result=self.ex.failures.result(), time=t + hh)
        v = s[self.bond_idx]
        pa, pb = v[:, 0] * v[:, 1], v[:, 2] * v[:, 3]
        self.residual_J += hh * (pa - pb)
        self.transferred_J += hh * np.maximum(np.abs(pa), np.abs(pb))
        o = self.options
        err = float(np.max(hh * np.abs(pa - pb) / (o.atol + o.rtol * hh * np.maximum(np.abs(pa), np.abs(pb)))))
        st["accepted"] += 1
        st["do_steps"] += len(self.ex.units)
        st["h_min"], st["h_max"] = min(st["h_min"], hh), max(st["h_max"], hh)
        st["err_max"] = max(st["err_max"], err) if math.isfinite(err) else math.inf
        self.step_sizes.append(hh)
        ctl.accept(err, hh, land)
        return (t_next, True) if land else (t + hh, False)

    def finish(self) -> dict:
        st = self.st
        st["limiting"] = {}
        st["step_sizes"] = self.step_sizes
        st["bond_residual_J"] = {b.name: float(r) for b, r in zip(self.bonds, self.residual_J)}
        st["bond_transferred_J"] = {b.name: float(e) for b, e in zip(self.bonds, self.transferred_J)}
        return st
