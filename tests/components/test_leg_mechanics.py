"""LegMechanics through FMI: energy, gravity torque, lever arms, joint limits, bad input,
and the C core against an independent Lagrangian model (B from the COM Jacobians,
C from Christoffel symbols of B by finite differences, G from the potential)."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import table_defaults

P = table_defaults("LegMechanics")
FMI_ERROR = 3
M = "LegMechanics"
G_ACC = P["g"]
L1, L2 = P["l_femur"], P["l_tibia"]
D1, D2 = P["c_femur"] * L1, P["c_tibia"] * L2
M1, M2 = P["m_femur"], P["m_tibia"]
NO_LIMITS = {"k_limit": 0.0, "d_limit": 0.0, "damp_hip": 0.0, "damp_knee": 0.0}


def test_energy_is_conserved_without_damping(raw_fmu):
    """2 s of free swinging from a tilted start, no damping, limits off (never touched)."""
    leg = raw_fmu(M, {**NO_LIMITS, "q_hip_start": math.radians(60), "q_knee_start": math.radians(-45)})
    E0 = leg.get("E_total")
    # at rest E = V = -g (m1 d1 cos q1 + m2 (l1 cos q1 + d2 cos(q1 + q2)))
    q1, q2 = math.radians(60), math.radians(-45)
    assert E0 == pytest.approx(-G_ACC * (M1 * D1 * math.cos(q1) + M2 * (L1 * math.cos(q1) + D2 * math.cos(q1 + q2))),
                               rel=1e-12)
    r = leg.run({"F_hip": 0.0, "F_knee": 0.0}, 2.0, 1e-3, record=("E_total", "q_hip", "q_knee", "dq_hip"))
    E = r[:, 1]
    assert np.max(np.abs(E - E0)) < 1e-6 * abs(E0)
    assert np.ptp(r[:, 2]) > 1.0 and np.ptp(r[:, 3]) > 1.0 and np.max(np.abs(r[:, 4])) > 3.0  # it really swung


def test_damping_only_removes_energy(raw_fmu):
    leg = raw_fmu(M, {"k_limit": 0.0, "d_limit": 0.0, "q_hip_start": 1.0, "q_knee_start": -0.8})
    E0 = leg.get("E_total")
    E = leg.run({}, 1.0, 1e-3, record=("E_total",))[:, 1]
    assert np.all(np.diff(E) < 1e-9) and E[-1] < E0 - 0.1


def _pose(raw_fmu, q_hip, q_knee, **extra):
    return raw_fmu(M, {"q_hip_start": q_hip, "q_knee_start": q_knee, **extra}, instance=f"p{q_hip}_{q_knee}")


def test_gravity_torque_at_known_poses(raw_fmu):
    down = _pose(raw_fmu, 0.0, 0.0)
    assert down.get("tau_gravity_hip", "tau_gravity_knee") == pytest.approx([0.0, 0.0], abs=1e-12)
    assert down.get("foot_x", "foot_y") == pytest.approx([0.0, -(L1 + L2)], abs=1e-12)
    horiz = _pose(raw_fmu, math.pi / 2, 0.0)
    # by hand: 9.81 (2.6 * 0.15 + 0.9 * (0.3 + 0.12)) = 7.53408 N m, 0.9 * 9.81 * 0.12 = 1.05948 N m
    assert horiz.get("tau_gravity_hip") == pytest.approx(7.53408, rel=1e-12)
    assert horiz.get("tau_gravity_knee") == pytest.approx(1.05948, rel=1e-12)
    assert horiz.get("foot_x", "foot_y") == pytest.approx([L1 + L2, 0.0], abs=1e-12)


def test_gravity_torque_is_the_gradient_of_the_potential(raw_fmu):
    """G = dV/dq, with V = E_total of a leg at rest, by central differences."""
    q, dq = (0.7, -1.2), 1e-5
    G = _pose(raw_fmu, *q).get("tau_gravity_hip", "tau_gravity_knee")
    for i in range(2):
        lo, hi = list(q), list(q)
        lo[i] -= dq
        hi[i] += dq
        dV = (_pose(raw_fmu, *hi).get("E_total") - _pose(raw_fmu, *lo).get("E_total")) / (2 * dq)
        assert dV == pytest.approx(G[i], rel=1e-7)


@pytest.mark.parametrize("q", [(math.pi / 2, 0.0), (0.7, -1.2), (-0.2, -0.4)])
def test_cylinder_forces_G_over_lever_hold_the_leg(raw_fmu, q):
    leg = _pose(raw_fmu, *q)
    G1, G2, r1, r2 = leg.get("tau_gravity_hip", "tau_gravity_knee", "lever_hip", "lever_knee")
    r = leg.run({"F_hip": G1 / r1, "F_knee": G2 / r2}, 1.0, 1e-3, record=("q_hip", "q_knee"))
    assert np.max(np.abs(r[:, 1] - q[0])) < 1e-9 and np.max(np.abs(r[:, 2] - q[1])) < 1e-9
    # without the forces it falls; with 5 % more force it lifts (positive force raises q)
    fall = raw_fmu(M, {"q_hip_start": q[0], "q_knee_start": q[1]}, instance="fall")
    if abs(G1) > 1e-6:
        q_end = fall.run({}, 0.05, 1e-3, record=("q_hip",))[-1, 1]
        assert (q_end - q[0]) * G1 < -1e-4
        lift = raw_fmu(M, {"q_hip_start": q[0], "q_knee_start": q[1]}, instance="lift")
        q_end = lift.run({"F_hip": 1.05 * G1 / r1, "F_knee": G2 / r2}, 0.05, 1e-3, record=("q_hip",))[-1, 1]
        assert (q_end - q[0]) * G1 > 1e-6


@pytest.mark.parametrize("q", [(-0.3, -1.85), (0.5, -0.6), (1.7, 0.15)])
def test_lever_arm_is_dL_dtheta(raw_fmu, q):
    """Lever output against a central difference of L = x + L_retracted at two nearby poses."""
    d = 1e-5
    mid = _pose(raw_fmu, *q)
    lo = _pose(raw_fmu, q[0] - d, q[1] - d)
    hi = _pose(raw_fmu, q[0] + d, q[1] + d)
    for j in ("hip", "knee"):
        L_hi = hi.get(f"x_{j}") + P[f"L_retracted_{j}"]
        L_lo = lo.get(f"x_{j}") + P[f"L_retracted_{j}"]
        assert mid.get(f"lever_{j}") == pytest.approx((L_hi - L_lo) / (2 * d), rel=1e-7)
        # and L itself is the law of cosines
        a, b, t0 = P[f"a_{j}"], P[f"b_{j}"], P[f"theta0_{j}"]
        qj = q[0] if j == "hip" else q[1]
        L = math.sqrt(a * a + b * b - 2 * a * b * math.cos(qj + t0))
        assert mid.get(f"x_{j}") == pytest.approx(L - P[f"L_retracted_{j}"], abs=1e-15)


def test_piston_velocity_and_range_fit_the_stroke(raw_fmu):
    leg = raw_fmu(M, {"q_hip_start": 0.3, "q_knee_start": -1.0})
    r = leg.run({"F_hip": 150.0, "F_knee": -40.0}, 0.2, 1e-3,
                record=("dq_hip", "dq_knee", "v_hip", "v_knee", "lever_hip", "lever_knee"))
    assert r[:, 3] == pytest.approx(r[:, 5] * r[:, 1], rel=1e-12, abs=1e-15)
    assert r[:, 4] == pytest.approx(r[:, 6] * r[:, 2], rel=1e-12, abs=1e-15)
    for j in ("hip", "knee"):
        ends = [_pose(raw_fmu, P["q_hip_min"] if j == "hip" else 0.0,
                      P["q_knee_min"] if j == "knee" else 0.0).get(f"x_{j}"),
                _pose(raw_fmu, P["q_hip_max"] if j == "hip" else 0.0,
                      P["q_knee_max"] if j == "knee" else 0.0).get(f"x_{j}")]
        assert 0.002 < ends[0] < ends[1] < P[f"stroke_{j}"] - 0.002     # range inside the 70 mm stroke
        rmin, rmax = leg.get(f"lever_{j}_min", f"lever_{j}_max")
        assert 0.018 < rmin < rmax <= P[f"a_{j}"] + 1e-12                 # lever far from zero


@pytest.mark.parametrize("F", [3000.0, -3000.0])
def test_joint_limits_hold_the_leg_under_a_large_force(raw_fmu, F):
    """3 kN (the LB6's 16 mm bore at 160 bar) drives both joints into their stops."""
    leg = raw_fmu(M, {"q_hip_start": 0.5, "q_knee_start": -0.8}, instance=f"lim{F}")
    r = leg.run({"F_hip": F, "F_knee": F}, 0.5, 1e-3, record=("q_hip", "q_knee", "x_hip", "x_knee",
                                                              "lever_hip", "lever_knee"))
    for col, j in ((1, "hip"), (2, "knee")):
        q, x, lever = r[:, col], r[:, col + 2], r[:, col + 4]
        q_stop = P[f"q_{j}_max"] if F > 0 else P[f"q_{j}_min"]
        static = abs(F) * lever[-1] / P["k_limit"]               # spring deflection under the held force
        assert abs(q[-1] - q_stop) == pytest.approx(static, rel=0.05, abs=1e-4)
        assert np.all(q <= P[f"q_{j}_max"] + math.radians(3)) and np.all(q >= P[f"q_{j}_min"] - math.radians(3))
        assert np.all(x > 0.0) and np.all(x < P[f"stroke_{j}"])  # the stop, not the cylinder end, holds it


def test_matches_an_independent_lagrangian_model(raw_fmu):
    """Lagrange from the COM kinematics alone: B = sum m J^T J + I Jw^T Jw with the COM Jacobians
    by complex-step differentiation, C from the Christoffel symbols of B (central differences),
    G = dV/dq (complex step), lever = dL/dq of the law of cosines (complex step)."""
    I1, I2 = P["I_femur"], P["I_tibia"]

    def coms(q):
        q1, q2 = q
        return (np.array([D1 * np.sin(q1), -D1 * np.cos(q1)]),
                np.array([L1 * np.sin(q1) + D2 * np.sin(q1 + q2), -L1 * np.cos(q1) - D2 * np.cos(q1 + q2)]))

    def cs_grad(f, q, h=1e-30):  # d f / d q_k by complex step, one column per k
        return np.stack([np.imag(f(np.asarray(q, complex) + 1j * h * np.eye(2)[k])) / h for k in range(2)], axis=-1)

    def B(q):
        J1 = cs_grad(lambda z: coms(z)[0], q)
        J2 = cs_grad(lambda z: coms(z)[1], q)
        Jw1, Jw2 = np.array([[1.0, 0.0]]), np.array([[1.0, 1.0]])
        return M1 * J1.T @ J1 + M2 * J2.T @ J2 + I1 * Jw1.T @ Jw1 + I2 * Jw2.T @ Jw2

    def V(q):
        c1, c2 = coms(q)
        return G_ACC * (M1 * c1[1] + M2 * c2[1])

    def lever(j, qj):
        a, b, t0 = P[f"a_{j}"], P[f"b_{j}"], P[f"theta0_{j}"]
        z = qj + 1e-30j
        return np.imag(np.sqrt(a * a + b * b - 2 * a * b * np.cos(z + t0))) / 1e-30

    F = (120.0, -35.0)

    def rhs(t, s):
        q, w = s[:2], s[2:]
        h = 1e-4
        dB = np.stack([(B(q + h * e) - B(q - h * e)) / (2 * h) for e in np.eye(2)], axis=-1)  # dB_ij/dq_k
        Cw = np.einsum("ijk,j,k->i", 0.5 * (dB + dB.transpose(0, 2, 1) - dB.transpose(2, 1, 0)), w, w)
        G = cs_grad(V, q)
        tau = np.array([F[0] * lever("hip", q[0]) - P["damp_hip"] * w[0],
                        F[1] * lever("knee", q[1]) - P["damp_knee"] * w[1]])
        return np.concatenate([w, np.linalg.solve(B(q), tau - Cw - G)])

    s0 = [0.4, -1.0, 0.5, -1.0]
    leg = raw_fmu(M, {"q_hip_start": s0[0], "q_knee_start": s0[1], "dq_hip_start": s0[2], "dq_knee_start": s0[3]})
    r = leg.run({"F_hip": F[0], "F_knee": F[1]}, 0.3, 0.01, record=("q_hip", "q_knee", "dq_hip", "dq_knee"))
    assert np.all(r[:, 1] < P["q_hip_max"]) and np.all(r[:, 2] > P["q_knee_min"])  # limits not touched
    assert np.ptp(r[:, 1]) > 0.1 and np.ptp(r[:, 2]) > 0.1
    ref = solve_ivp(rhs, (0, r[-1, 0]), s0, method="DOP853", t_eval=r[:, 0], rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(r[:, 1:3] - ref.y[:2].T)) < 1e-7
    assert np.max(np.abs(r[:, 3:5] - ref.y[2:].T)) < 1e-6


@pytest.mark.parametrize("params,needle,rng", [
    ({"m_femur": 0.0}, "m_femur", "(0, inf)"),
    ({"m_tibia": -0.9}, "m_tibia", "(0, inf)"),
    ({"I_tibia": 0.0}, "I_tibia", "(0, inf)"),
    ({"l_femur": 0.0}, "l_femur", "(0, 10]"),
    ({"a_hip": 0.0}, "a_hip", "(0, 10]"),
    ({"b_knee": -0.2}, "b_knee", "(0, 10]"),
    ({"theta0_knee": 0.3}, "theta0_knee", "valid range (1.91986, 2.96706)"),   # triangle cannot close
    ({"theta0_hip": 3.0}, "theta0_hip", "valid range (0.349066, 1.39626)"),
    ({"stroke_hip": 0.05}, "stroke_hip", "shorter than the hip joint range needs"),
    ({"L_retracted_knee": 0.2}, "L_retracted_knee", "outside the stroke"),
    ({"q_hip_min": 1.8}, "q_hip_min", "must be below q_hip_max"),
    ({"q_knee_start": -2.5}, "q_knee_start", "outside the joint range"),
    ({"q_hip_start": 1.8}, "q_hip_start", "outside the joint range"),
])
def test_bad_parameters_are_fmi2Error_naming_the_parameter(raw_fmu, params, needle, rng):
    f = raw_fmu(M, params)
    assert f.status == FMI_ERROR
    msgs = [m for s, m in f.log if s == FMI_ERROR]
    assert msgs and needle in msgs[-1] and rng in msgs[-1], f.log
    assert f.step(1e-3) == FMI_ERROR          # alive, keeps answering fmi2Error


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_force_is_fmi2Error(raw_fmu, value):
    f = raw_fmu(M)
    assert f.step(1e-3) == 0
    assert f.set("F_knee", value) == 0
    assert f.step(1e-3) == FMI_ERROR
    msg = [m for s, m in f.log if s == FMI_ERROR][-1]
    assert "input F_knee" in msg and "not finite" in msg


# ---- plausibility: the energy balance E_total - E_total(t0) = W_in - W_diss ----

def _forced_into_the_limits(raw_fmu, extra, instance, h=1e-3):
    """Cylinder forces that swing both joints into both limits and back (4 s)."""
    leg = raw_fmu(M, {"q_hip_start": 0.5, "q_knee_start": -0.8, **extra}, instance=instance)
    rows = []
    for Fh, Fk in ((3000.0, 0.0), (-3000.0, 0.0), (0.0, 3000.0), (0.0, -3000.0)):
        leg.set("F_hip", Fh)
        leg.set("F_knee", Fk)
        for _ in range(int(round(1.0 / h))):
            assert leg.step(h) in (0, 1)
            rows.append([leg.t, Fh, Fk, *leg.get("v_hip", "v_knee", "W_in", "W_diss", "E_balance", "E_total")])
    return leg, np.array(rows)


def test_energy_balance_closes_and_its_work_is_the_input_power_integrated(raw_fmu):
    """Both joints driven into both limits (the stiff, dissipative part of the model): the
    residual stays below 1e-4 of the energy that went through (the integrator's error in
    energy at rtol 1e-8); W_in equals the integral of F_hip v_hip + F_knee v_knee from the
    outputs (trapezoid at 0.1 ms, written here: to 1e-4); W_diss never decreases; no warning."""
    leg, r = _forced_into_the_limits(raw_fmu, {}, "bal", h=1e-4)
    t, Fh, Fk, vh, vk, W_in, W_diss, E_bal = r[:, :8].T
    # over step k the forces of row k are held: F_k (v_k-1 + v_k) / 2 h
    dW = (Fh[1:] * (vh[1:] + vh[:-1]) + Fk[1:] * (vk[1:] + vk[:-1])) * 0.5 * np.diff(t)
    W_trap = np.concatenate([[0.0], np.cumsum(dW)]) + W_in[0]
    assert np.max(np.abs(W_in - W_trap)) < 1e-4 * np.max(np.abs(W_in))
    assert np.all(np.diff(W_diss) >= -1e-12) and W_diss[-1] > 100.0   # the limits took hundreds of J
    throughput = np.sum(np.abs(np.diff(W_in))) + W_diss[-1]
    assert np.max(np.abs(E_bal)) < 1e-4 * throughput
    assert not [m for s, m in leg.log if s == 1], leg.log


def test_energy_balance_that_does_not_close_is_one_fmi2Warning(raw_fmu):
    """The same motion with a far too loose integrator (rtol 1e-2, 10 ms sub-steps allowed):
    the residual exceeds energy_tol of the throughput; one fmi2Warning naming E_balance,
    the bound and solver_rtol; the run goes on."""
    leg, r = _forced_into_the_limits(raw_fmu, {"solver_rtol": 1e-2, "solver_h_max": 1e-2}, "loose")
    warns = [m for s, m in leg.log if s == 1]
    assert len(warns) == 1, leg.log
    assert "energy balance does not close" in warns[0] and "E_balance" in warns[0]
    assert "energy_tol" in warns[0] and "solver_rtol = 0.01" in warns[0]
    assert r[-1, 0] == pytest.approx(4.0)


def test_energy_balance_closes_on_the_support_rig(raw_fmu):
    """support_rig: the leg dropped onto rigid ground (slider, contact, friction all in the
    balance): the residual stays below 1e-4 of the energy dissipated; nothing is put in
    (no cylinder force, no F_body), so W_in = 0 and E_total falls by W_diss."""
    leg = raw_fmu(M, {"support_rig": True, "q_hip_start": 0.3, "q_knee_start": -0.6}, instance="rig")
    r = leg.run({}, 1.0, 2.5e-4, record=("W_in", "W_diss", "E_balance", "E_total", "contact"))
    W_in, W_diss, E_bal, E, contact = r[:, 1:].T
    assert np.max(contact) == 1.0 and W_diss[-1] > 1.0
    assert np.all(W_in == 0.0)
    assert np.max(np.abs(E_bal)) < 1e-4 * W_diss[-1]
    assert not [m for s, m in leg.log if s == 1], leg.log
