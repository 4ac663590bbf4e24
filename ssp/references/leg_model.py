"""The one Python model of the HyQ leg's mechanics (components/leg_mechanics/leg_mechanics.c,
paper 001 eq. 9): inertia B(q), Coriolis C(q, dq) dq, gravity G(q), the mounting-triangle
cylinder length and lever, joint limits. Shared by the monolithic reference
(leg_system.Leg) and the LQR design (hydroleg.ssp.tools.design_lqr). Parameters: the
LegMechanics table's names (a dict, SI units)."""
from __future__ import annotations

import math

import numpy as np

JOINTS = ("hip", "knee")


class LegModel:
    def __init__(self, p: dict):
        self.p = p
        self.j = [{k: p[f"{k}_{n}"] for k in ("a", "b", "theta0", "L_retracted", "q", "damp")
                   if f"{k}_{n}" in p} for n in JOINTS]
        for jt, n in zip(self.j, JOINTS):
            jt["q_min"], jt["q_max"] = p.get(f"q_{n}_min", -math.inf), p.get(f"q_{n}_max", math.inf)

    # ---- rigid-body terms (scalars, in leg_mechanics.c's order of operations)
    def inertia(self, q2: float) -> tuple[float, float, float]:
        """B11, B12, B22 of the 2x2 mass matrix (kg m^2)."""
        p = self.p
        l1, m1, m2 = p["l_femur"], p["m_femur"], p["m_tibia"]
        d1, d2 = p["c_femur"] * l1, p["c_tibia"] * p["l_tibia"]
        I1, I2 = p["I_femur"], p["I_tibia"]
        c2 = math.cos(q2)
        return (I1 + m1 * d1 * d1 + I2 + m2 * (l1 * l1 + d2 * d2 + 2.0 * l1 * d2 * c2),
                I2 + m2 * (d2 * d2 + l1 * d2 * c2), I2 + m2 * d2 * d2)

    def coriolis(self, q2: float, w1: float, w2: float) -> tuple[float, float]:
        """C(q, dq) dq (N m)."""
        p = self.p
        h = p["m_tibia"] * p["l_femur"] * (p["c_tibia"] * p["l_tibia"]) * math.sin(q2)
        return -h * (2.0 * w1 * w2 + w2 * w2), h * w1 * w1

    def gravity(self, q1: float, q2: float) -> tuple[float, float]:
        """G(q) (N m)."""
        p = self.p
        l1, m1, m2, g = p["l_femur"], p["m_femur"], p["m_tibia"], p["g"]
        d1, d2 = p["c_femur"] * l1, p["c_tibia"] * p["l_tibia"]
        s12 = math.sin(q1 + q2)
        return g * (m1 * d1 + m2 * l1) * math.sin(q1) + g * m2 * d2 * s12, g * m2 * d2 * s12

    # ---- cylinder mounting triangle
    def length(self, i: int, q: float) -> float:
        jt = self.j[i]
        phi = q + jt["theta0"]
        return math.sqrt(jt["a"] ** 2 + jt["b"] ** 2 - 2.0 * jt["a"] * jt["b"] * math.cos(phi))

    def lever(self, i: int, q: float) -> float:
        jt = self.j[i]
        return jt["a"] * jt["b"] * math.sin(q + jt["theta0"]) / self.length(i, q)

    def piston(self, i: int, q: float, w: float) -> tuple[float, float]:
        """x = L(q) - L_retracted, v = lever dq."""
        return self.length(i, q) - self.j[i]["L_retracted"], self.lever(i, q) * w

    def limit_torque(self, i: int, q: float, w: float) -> float:
        k, d = self.p["k_limit"], self.p["d_limit"]
        jt = self.j[i]
        if q < jt["q_min"]:
            return max(0.0, k * (jt["q_min"] - q) - d * w)
        if q > jt["q_max"]:
            return min(0.0, k * (jt["q_max"] - q) - d * w)
        return 0.0

    def joint_torques(self, q1, q2, w1, w2, F1, F2, limits: bool = True) -> list[float]:
        """tau = F lever - damping dq (+ limit torque) - C dq - G, per joint."""
        cq, G = self.coriolis(q2, w1, w2), self.gravity(q1, q2)
        tau = []
        for i, (q, w, F) in enumerate(((q1, w1, F1), (q2, w2, F2))):
            lim = self.limit_torque(i, q, w) if limits else 0.0
            tau.append(F * self.lever(i, q) - self.j[i]["damp"] * w + lim - cq[i] - G[i])
        return tau

    def accel(self, q1, q2, w1, w2, F1, F2, limits: bool = True) -> tuple[float, float]:
        """Joint accelerations B^-1 tau (the free leg)."""
        B0, B1, B2 = self.inertia(q2)
        tau = self.joint_torques(q1, q2, w1, w2, F1, F2, limits)
        det = B0 * B2 - B1 * B1
        return (B2 * tau[0] - B1 * tau[1]) / det, (B0 * tau[1] - B1 * tau[0]) / det

    # ---- array forms for linearisation (the LQR design)
    def inertia_matrix(self, q) -> np.ndarray:
        b11, b12, b22 = self.inertia(q[1])
        return np.array([[b11, b12], [b12, b22]])

    def gravity_vector(self, q) -> np.ndarray:
        return np.array(self.gravity(q[0], q[1]))

    def rhs(self, s, F) -> np.ndarray:
        """d/dt [q1, q2, w1, w2] inside the joint limits."""
        return np.array([s[2], s[3], *self.accel(s[0], s[1], s[2], s[3], F[0], F[1], limits=False)])
