"""ECCO's step controller (ecco.py), the one step controller written in Python.

The adaptive master's controller (H_new = H clamp(SAFETY err^(-1/2), FMIN, FMAX) on a grid of
step sizes) runs in C with its stepping (ssp/kernel/hl_master.c, constants in hl_master.h; its
Python reference is tests/masters/oracle.py); docs/masters.md describes both.
"""
from __future__ import annotations

# ECCO's PI controller (Sadjina et al. 2017): safety factor and gains as libcosim's ecco_algorithm
# defaults (libcosimpy EccoParams: 0.8, p_gain 0.2, i_gain 0.15); the change of H per step is
# limited to [0.2, 1.5] (ours)
ECCO_SAFETY, ECCO_P, ECCO_I, ECCO_FMIN, ECCO_FMAX = 0.8, 0.2, 0.15, 0.2, 1.5
ECCO_FIRST = 0.1   # the first step, a fraction of max_step (ssp/interop_ecco.py gives libcosim this one too)


class EccoController:
    """H_new = H clamp(SAFETY err^-I (err_prev / err)^P, FMIN, FMAX) within [min_step,
    max_step] from the energy residual's error norm err (energy residual over atol + rtol x
    the energy level); no step is rejected, so the controller never grows H on no
    information, as libcosim's ecco_algorithm: the first H is max_step x ECCO_FIRST, and a step
    across which no power flowed through any bond (err = 0: a system at rest, waiting for an
    input) keeps H and the PI's memory err_prev.  (Growing H there made hdu-step-split meet
    its force step at 10 ms with 1 ms steps: 0.64 % off the monolithic reference, 0.037 % with
    this rule; docs/cosim-accuracy.md.)  The steps are not quantised to a grid of sizes."""

    def __init__(self, min_step: float, max_step: float):
        self.hmin, self.hmax = min_step, max_step
        self.H = max(min_step, max_step * ECCO_FIRST)   # the proposal, carried across points
        self.err_prev = 1.0

    def first(self, rem: float) -> tuple[float, bool]:
        """The step to take with ``rem`` left to the next communication point, and whether it
        lands there; a step that would leave a sliver is split into two equal ones."""
        if self.H >= rem - 1e-9 * self.hmin:
            return rem, True
        if self.H > 0.5 * rem:
            return 0.5 * rem, False
        return self.H, False

    def accept(self, err: float, hh: float, land: bool) -> None:
        """The proposal after the step ``hh`` with the error norm ``err``."""
        if err <= 0.0:
            f = 1.0
        else:
            f = ECCO_SAFETY * err ** -ECCO_I * (self.err_prev / err) ** ECCO_P
            f = min(ECCO_FMAX, max(ECCO_FMIN, f))
            self.err_prev = max(err, 1e-12)
        H_new = min(self.hmax, max(self.hmin, hh * f))
        if land and hh < self.H:
            H_new = max(H_new, min(self.H, self.hmax))   # cut short by the grid, not by the error
        self.H = H_new
