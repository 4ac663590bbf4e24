"""Python port of components/common/hl_integrator.c (Bogacki-Shampine 3(2), same control)."""
from __future__ import annotations

import math

import numpy as np


class BS23:
    def __init__(self, n: int, rtol: float, h_max: float, atol: np.ndarray):
        self.n, self.rtol, self.h_max, self.atol = n, rtol, h_max, np.asarray(atol, float)
        self.h_min = 1e-12
        self.h = 0.1 * h_max
        self.n_steps = 0
        self.n_rejected = 0

    def advance(self, f, t: float, dt: float, x: np.ndarray) -> np.ndarray:
        if dt <= 0:
            return x
        t_end = t + dt
        h = self.h if 0 < self.h <= self.h_max else self.h_max
        k1 = f(t, x)
        while t < t_end:
            remaining = t_end - t
            last = False
            hs = h
            if hs >= remaining * (1.0 - 1e-12):
                hs, last = remaining, True
            k2 = f(t + 0.5 * hs, x + 0.5 * hs * k1)
            k3 = f(t + 0.75 * hs, x + 0.75 * hs * k2)
            xn = x + hs * (2.0 / 9.0 * k1 + 1.0 / 3.0 * k2 + 4.0 / 9.0 * k3)
            k4 = f(t + hs, xn)
            e = hs * (-5.0 / 72.0 * k1 + 1.0 / 12.0 * k2 + 1.0 / 9.0 * k3 - 1.0 / 8.0 * k4)
            sc = self.atol + self.rtol * np.maximum(np.abs(x), np.abs(xn))
            r = e / sc
            finite = bool(np.all(np.isfinite(r)) and np.all(np.isfinite(xn)))
            err = math.sqrt(float(np.dot(r, r)) / self.n) if finite else math.inf
            if finite and err <= 1.0:
                t = t_end if last else t + hs
                x, k1 = xn, k4
                self.n_steps += 1
                fac = min(5.0, 0.9 * err ** (-1.0 / 3.0)) if err > 1e-10 else 5.0
                if not last or hs >= h:
                    h = hs * fac
                h = min(h, self.h_max)
            else:
                self.n_rejected += 1
                fac = 0.9 * err ** (-1.0 / 3.0) if finite else 0.25
                h = hs * min(0.9, max(0.2, fac))
                if h < self.h_min:
                    raise FloatingPointError("step size underflow")
        self.h = h
        return x
