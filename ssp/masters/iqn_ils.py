"""IQN-ILS: interface quasi-Newton with an approximation of the inverse Jacobian from a least
squares model (Degroote et al. 2009, as in preCICE), for the fixed point x = H(x) of one step.

The residual is r = (H(x) - x) / s, s = atol + rtol max(|x|, |H(x)|) at the first
iteration of the step.  The first update is an under-relaxation x + OMEGA0 (H(x) - x); then
x = H(x) + W alpha, alpha the least squares solution of V alpha = -r, with V the differences
of the residuals and W those of H(x), over the newest MAX_COLUMNS secant pairs of the step.
The coupled map is far from linear in the cylinders' Stribeck friction: older pairs, or pairs
of earlier steps, made it stall or diverge on the leg-support systems.  Singular values below
RCOND times the largest are dropped in the least squares solve (dependent columns).
"""
from __future__ import annotations

import collections

import numpy as np

OMEGA0, MAX_COLUMNS, RCOND = 0.5, 4, 1e-10


class IQNILS:
    """The accelerator of one step: ``x = update(x, H(x))`` after each pass."""

    def __init__(self, rtol: float, atol: float):
        self.rtol, self.atol = rtol, atol
        self.dR: collections.deque = collections.deque(maxlen=MAX_COLUMNS)   # columns of V
        self.dX: collections.deque = collections.deque(maxlen=MAX_COLUMNS)   # columns of W
        self.s = self.r_prev = self.xt_prev = None

    def update(self, x: np.ndarray, xt: np.ndarray) -> np.ndarray:
        """The next iterate from the last one, ``x``, and its image ``xt`` = H(x)."""
        if self.s is None:
            self.s = self.atol + self.rtol * np.maximum(np.abs(x), np.abs(xt))
        r = (xt - x) / self.s
        if self.r_prev is not None:
            self.dR.append(r - self.r_prev)
            self.dX.append(xt - self.xt_prev)
        self.r_prev, self.xt_prev = r, xt
        if self.dR:
            alpha = np.linalg.lstsq(np.array(self.dR).T, -r, rcond=RCOND)[0]
            return xt + np.array(self.dX).T @ alpha
        return x + OMEGA0 * (xt - x)
