"""The adaptive master's step controller: H_new = H clamp(SAFETY err^(-1/2), FMIN, FMAX)
within [min_step, max_step], and its judgement of an error that does not fall with H.

With the inputs held (zero-order hold) the coupling error of one step in the states is
O(H^2) (the input error O(H) integrated over H), the global one O(H); step doubling
estimates the O(H^2) term, hence the exponent -1/(1+1).  Outputs with direct feedthrough
carry an O(H) error, for which the exponent under-corrects: one more rejection, never an
oscillation.

The steps taken are quantised (``GRID``): a free step is the controller's proposal rounded
down to the geometric grid max_step 2^(-k/4) (k = 0, 1, ...; never below min_step), and a
step to the next communication point (or half of what is left, the split) is snapped to the
grid size within a relative SNAP of it, which only t's rounding tells apart.  The FMUs then
see few distinct step sizes, so what they compute once per step size stays cached (the
valve spool's exact step, hl_lti: 1.2 us per new size and valve): step-size freezing, as
implicit solvers keep a factorisation.  Rounding down never asks for more accuracy than the
controller's proposal; it costs at most a factor 2^(1/4) in step size (on leg-position the
steps are the communication step or its half nearly always, already on the grid).
"""
from __future__ import annotations

import math

SAFETY, FMIN, FMAX = 0.9, 0.2, 2.0
# the step-size grid max_step 2^(-k/4): 2^(-i/4), i = 0..3, and the octave k // 4 (hl_master.c AD_ROOTS)
GRID_ROOTS = (1.0, 0.8408964152537145, 0.7071067811865476, 0.5946035575013605)
GRID_K_MAX = 256   # 2^-64 max_step: below any step
SNAP = 1e-9        # relative: a landing step within this of a grid size is that size


class StepController:
    GRID = True    # quantise the steps (module docstring); ECCO's controller does not

    def __init__(self, min_step: float, max_step: float):
        self.hmin, self.hmax = min_step, max_step
        self.H = max_step          # the proposal, carried across communication points

    def grid_floor(self, h: float) -> float:
        """The largest max_step 2^(-k/4) <= h (the smallest of the grid for a tinier h)."""
        k = 0
        g = self.hmax
        while g > h and k < GRID_K_MAX:
            k += 1
            g = self.hmax * GRID_ROOTS[k % 4] * 0.5 ** (k // 4)
        return g

    def quantise(self, H: float) -> float:
        """The free step for the proposal H: rounded down to the grid, at least min_step."""
        return max(self.hmin, self.grid_floor(H)) if self.GRID else H

    def snap(self, h: float) -> float:
        """A step to a communication point (or half of what is left): the grid size within
        SNAP of h, else h."""
        if not self.GRID:
            return h
        g = self.grid_floor(h * (1 + SNAP))
        return g if g >= h * (1 - SNAP) else h

    def first(self, rem: float) -> tuple[float, bool]:
        """The first step to try with ``rem`` left to the next communication point, and
        whether it lands there; a step that would leave a sliver is split into two equal ones."""
        if self.H >= rem - 1e-9 * self.hmin:
            hh, land = self.snap(rem), True
        elif self.H > 0.5 * rem:
            hh, land = self.snap(0.5 * rem), False
        else:
            hh, land = self.quantise(self.H), False
        self.prev_err, self.prev_hh, self.stalls, self.h_first = math.inf, hh, 0, hh
        return hh, land

    def at_min(self, hh: float) -> bool:
        return hh <= self.hmin * (1 + 1e-9)

    def not_falling(self, err: float, hh: float, finite: bool) -> bool:
        """The error did not fall with H twice in a row (less than with the square root of the
        step ratio, an empirical order below 1/2): no step-size error (typically a sampled
        controller's output jumps at a grid point and a component passes it on within the
        step, which the big step sees a step later than the half steps whatever H)."""
        self.stalls = self.stalls + 1 if finite and err >= self.prev_err * math.sqrt(hh / self.prev_hh) else 0
        return self.stalls >= 2

    def reject(self, err: float, hh: float, finite: bool) -> float:
        """The step to try after ``hh`` was rejected with ``err``."""
        self.prev_err, self.prev_hh = err, hh
        f = FMIN if not finite else min(1.0, max(FMIN, SAFETY * err ** -0.5))
        self.H = max(self.hmin, hh * f)
        return self.quantise(self.H)

    def accept(self, err: float, hh: float, land: bool) -> None:
        """The proposal after ``hh`` was accepted with ``err``."""
        f = FMAX if err == 0.0 else min(FMAX, max(FMIN, SAFETY * err ** -0.5))
        H_new = min(self.hmax, max(self.hmin, hh * f))
        if land and hh < self.H and err <= 1.0:
            H_new = max(H_new, self.H)   # cut short by the grid, not by the error
        elif err > 1.0:   # the estimate said nothing about H: back to the first try, or up
            H_new = min(self.hmax, max(self.h_first, FMAX * hh))
        self.H = H_new


# ECCO's PI controller (Sadjina et al. 2017): safety factor and gains as libcosim's ecco_algorithm
# defaults (libcosimpy EccoParams: 0.8, p_gain 0.2, i_gain 0.15); the change of H per step is
# limited to [0.2, 1.5] (ours)
ECCO_SAFETY, ECCO_P, ECCO_I, ECCO_FMIN, ECCO_FMAX = 0.8, 0.2, 0.15, 0.2, 1.5
ECCO_FIRST = 0.1   # the first step, a fraction of max_step (ssp/interop_ecco.py gives libcosim this one too)


class EccoController(StepController):
    """H_new = H clamp(SAFETY err^-I (err_prev / err)^P, FMIN, FMAX) within [min_step,
    max_step] from the energy residual's error norm err (energy residual over atol + rtol x
    the energy level); no step is rejected, so the controller never grows H on no
    information, as libcosim's ecco_algorithm: the first H is max_step x ECCO_FIRST, and a step
    across which no power flowed through any bond (err = 0: a system at rest, waiting for an
    input) keeps H and the PI's memory err_prev.  (Growing H there made hdu-step-split meet
    its force step at 10 ms with 1 ms steps: 0.64 % off the monolithic reference, 0.037 % with
    this rule; docs/cosim-accuracy.md.)"""

    def __init__(self, min_step: float, max_step: float):
        super().__init__(min_step, max_step)
        self.H = max(min_step, max_step * ECCO_FIRST)
        self.err_prev = 1.0

    def accept(self, err: float, hh: float, land: bool) -> None:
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

    GRID = False   # its steps are not quantised (StepController.GRID): ECCO was not studied with the grid
