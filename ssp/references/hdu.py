"""Python port of components/variable_load_hdu/variable_load_hdu.c (same equations, same integrator)."""
from __future__ import annotations

import math

import numpy as np

from .integrator import BS23


class PythonHDU:
    def __init__(self, p: dict[str, float]):
        self.p = dict(p)
        p = self.p
        xs = p["xv_max"] * 1e-3
        atol = [xs, xs, xs * p["omega_mf"], p["ps"] * 1e-6, p["ps"] * 1e-6, 1e-9, 1e-7]
        self.ode = BS23(7, p["solver_rtol"], p["solver_h_max"], np.array(atol))
        self.x = np.zeros(7)
        self.x[3] = self.x[4] = 0.5 * (p["ps"] + p["p0"])
        self.u = 0.0

    def _load(self, x):
        p = self.p
        if p["variable_load"]:
            return p["K0"] + p["M"] * abs(x) ** 3, p["Bp0"] + p["N"] * x * x
        return p["K0"], p["Bp0"]

    def _limit(self, xv):
        m = self.p["xv_max"]
        return min(max(xv, -m), m)

    def _flows(self, xv, p1, p2):
        p = self.p
        x = self._limit(xv)
        xp, xn = max(x, 0.0), max(-x, 0.0)
        sq = lambda dp: dp / math.sqrt(math.sqrt(dp * dp + p["dp_lam"] ** 2))
        qA = p["Kd"] * (xp * sq(p["ps"] - p1) - xn * sq(p1 - p["p0"]))
        qB = p["Kd"] * (xn * sq(p["ps"] - p2) - xp * sq(p2 - p["p0"]))
        return qA, qB

    def rhs(self, t, s):
        p = self.p
        y1, xv, vv, p1, p2, x, v = s
        ds = np.empty(7)
        x_cmd = self._limit(p["Ka"] * p["Kxv"] * self.u)
        ds[0] = p["Kvf"] * (x_cmd - y1)
        ds[1] = vv
        ds[2] = p["omega_mf"] ** 2 * (y1 - xv) - 2.0 * p["zeta_mf"] * p["omega_mf"] * vv
        qA, qB = self._flows(xv, p1, p2)
        pos = p["L0"] + x
        V1 = p["Vg1"] + p["Ap"] * max(pos, 0.0)
        V2 = p["Vg2"] + p["Ap"] * max(p["L"] - pos, 0.0)
        q_int = p["Cip"] * (p1 - p2)
        ds[3] = p["beta_e"] / V1 * (qA - p["Ap"] * v - q_int - p["Cep"] * p1)
        ds[4] = p["beta_e"] / V2 * (qB + p["Ap"] * v + q_int - p["Cep"] * p2)
        K, B = self._load(x)
        F_fric = p["F_coulomb"] * math.tanh(v / p["v_coulomb"]) + p["b_viscous"] * v
        F_stop = 0.0
        if pos < 0.0:
            F_stop = -p["k_endstop"] * pos - p["d_endstop"] * v
        elif pos > p["L"]:
            F_stop = -p["k_endstop"] * (pos - p["L"]) - p["d_endstop"] * v
        ds[5] = v
        ds[6] = (p["Ap"] * (p1 - p2) - (K * x + B * v) - F_fric + F_stop) / p["m_t"]
        return ds

    def step(self, t: float, h: float, u: float) -> float:
        self.u = u
        self.x = self.ode.advance(self.rhs, t, h, self.x)
        K, B = self._load(self.x[5])
        return K * self.x[5] + B * self.x[6]
