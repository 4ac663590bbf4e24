"""LegMechanics on paper 000's rig (support_rig = true) through FMI: statics on the ground,
a contact that never pulls, lift-off, energy, the three equivalent actuator loads of
paper 000 section 2 (swing: inertia, rigid and elastic support: a spring), the 3-DOF
dynamics against an independent Lagrangian model, integrator cost on the stiff
contact, bad input, and the fixed hip (support_rig = false) unchanged bit for bit.

Independent computations here use only the geometry of the table: COM positions,
the foot position and the law of cosines; nothing is copied from the C core."""
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import ROOT, table_defaults
from hydroleg.ssp.reader import read_ssv

HERE = Path(__file__).resolve().parent
COMP = ROOT / "components" / "leg_mechanics"
RIGID = read_ssv(COMP / "support_rigid.ssv")
ELASTIC = read_ssv(COMP / "support_elastic.ssv")
P = table_defaults("LegMechanics")
M = "LegMechanics"
FMI_ERROR = 3
G_ACC = P["g"]
L1, L2 = P["l_femur"], P["l_tibia"]
D1, D2 = P["c_femur"] * L1, P["c_tibia"] * L2
M1, M2 = P["m_femur"], P["m_tibia"]
I1, I2 = P["I_femur"], P["I_tibia"]
M_BODY = RIGID["m_body"]
M_TOT = M_BODY + M1 + M2
WEIGHT = M_TOT * G_ACC                      # 230.535 N with the sets' 20 kg body
STAND = (math.radians(30), math.radians(-60))   # foot straight below the hip
TILT = (math.radians(60), math.radians(-60))    # tibia vertical, foot 0.26 m ahead of the hip


# -- independent geometry -------------------------------------------------------------
def foot_rel(q1, q2):
    """Foot relative to the hip (x forward, y up)."""
    return np.array([L1 * math.sin(q1) + L2 * math.sin(q1 + q2), -L1 * math.cos(q1) - L2 * math.cos(q1 + q2)])


def coms_rel(q1, q2):
    c1 = np.array([D1 * math.sin(q1), -D1 * math.cos(q1)])
    knee = np.array([L1 * math.sin(q1), -L1 * math.cos(q1)])
    c2 = knee + np.array([D2 * math.sin(q1 + q2), -D2 * math.cos(q1 + q2)])
    return c1, c2


def cyl_length(j, q):
    a, b, t0 = P[f"a_{j}"], P[f"b_{j}"], P[f"theta0_{j}"]
    return math.sqrt(a * a + b * b - 2 * a * b * math.cos(q + t0))


def lever(j, q, h=1e-6):
    return (cyl_length(j, q + h) - cyl_length(j, q - h)) / (2 * h)


def holding_forces(q1, q2, Fn, Ft=0.0):
    """Cylinder forces that hold the pose against gravity and the foot force (Ft, Fn), by
    virtual work: tau = dV/dq - J^T F with V the links' potential and J the foot Jacobian,
    all by central differences of the geometry above."""
    h = 1e-6

    def V(a, b):
        c1, c2 = coms_rel(a, b)
        return G_ACC * (M1 * c1[1] + M2 * c2[1])

    G = [(V(q1 + h, q2) - V(q1 - h, q2)) / (2 * h), (V(q1, q2 + h) - V(q1, q2 - h)) / (2 * h)]
    J = [(foot_rel(q1 + h, q2) - foot_rel(q1 - h, q2)) / (2 * h), (foot_rel(q1, q2 + h) - foot_rel(q1, q2 - h)) / (2 * h)]
    tau = [G[i] - (J[i][0] * Ft + J[i][1] * Fn) for i in range(2)]
    return tau[0] / lever("hip", q1), tau[1] / lever("knee", q2)


def clamped_knee(q2, k=1e7, d=2e3):
    """Both knee limits 1 nrad either side of q2: the knee held fixed by a stiff spring."""
    return {"q_knee_min": q2 - 1e-9, "q_knee_max": q2 + 1e-9, "q_knee_start": q2, "k_limit": k, "d_limit": d}


def clamped_leg(q, k=1e6, d=100.0):
    """Both joints clamped at the pose (the position-controlled leg as a stiff strut)."""
    return {"q_hip_min": q[0] - 1e-9, "q_hip_max": q[0] + 1e-9, "q_knee_min": q[1] - 1e-9,
            "q_knee_max": q[1] + 1e-9, "k_limit": k, "d_limit": d}


def clamped_body(k=1e10, d=4e5):
    """Both slider stops at the start height: the body held by a stiff spring."""
    return {"y_body_min": 0.0, "y_body_max": 0.0, "y_body_start": 0.0, "k_slider_stop": k, "d_slider_stop": d}


def rig(raw_fmu, q, ground_set=RIGID, instance="rig", **extra):
    return raw_fmu(M, {**ground_set, "q_hip_start": q[0], "q_knee_start": q[1], **extra}, instance=instance)


# -- (a) statics on rigid ground -------------------------------------------------------
def test_standing_on_rigid_ground_the_ground_carries_the_whole_weight(raw_fmu):
    """Foot below the hip, pressed in by the static depth W / k_g, cylinder forces that hold
    the pose with F_n = (m_body + m_femur + m_tibia) g: nothing moves and F_ground = W."""
    q = STAND
    y_ground = foot_rel(*q)[1] + WEIGHT / RIGID["k_ground"]
    leg = rig(raw_fmu, q, y_ground=y_ground)
    F_hip, F_knee = holding_forces(*q, WEIGHT)
    r = leg.run({"F_hip": F_hip, "F_knee": F_knee}, 0.3, 1e-3,
                record=("F_ground", "F_ground_t", "contact", "q_hip", "q_knee", "y_body", "penetration",
                        "foot_x_world", "foot_y_world"))
    # 230.535 N to 1e-6 (measured 6e-7: the stiff contact mode rings at the integrator's
    # tolerance level, 5e-12 m of penetration; the same at rtol 1e-10 and at h_max 0.1 ms)
    assert np.max(np.abs(r[:, 1] / WEIGHT - 1.0)) < 1e-6
    assert np.max(np.abs(r[:, 2])) < 1e-4 and np.all(r[:, 3] == 1.0)
    assert np.max(np.abs(r[:, 4] - q[0])) < 1e-9 and np.max(np.abs(r[:, 5] - q[1])) < 1e-9
    assert np.max(np.abs(r[:, 6])) < 1e-10
    assert r[-1, 7] == pytest.approx(WEIGHT / RIGID["k_ground"], rel=1e-6)   # 11.5 um
    assert r[-1, 8:10] == pytest.approx(foot_rel(*q) + [0.0, r[-1, 6]], abs=1e-9)


def test_after_a_drop_the_leg_settles_with_the_ground_carrying_the_weight(raw_fmu):
    """Both joints clamped at the pose (a stiff strut), dropped from 20 mm: it lands, bounces,
    and at rest the ground carries W again."""
    leg = rig(raw_fmu, STAND, y_ground=foot_rel(*STAND)[1] - 0.02, **clamped_leg(STAND))
    r = leg.run({}, 1.0, 1e-3, record=("F_ground", "contact", "v_body"))
    assert r[0, 2] == 0.0 and r[-1, 2] == 1.0
    assert r[-1, 1] == pytest.approx(WEIGHT, rel=1e-6) and abs(r[-1, 3]) < 1e-6


# -- (b) the contact never pulls; lift-off ------------------------------------------------
@pytest.mark.parametrize("name,ground", [("rigid", RIGID), ("elastic", ELASTIC),
                                         ("rigid-hunt-crossley", {**RIGID, "hunt_crossley": True})])
def test_contact_never_pulls_and_the_leg_lifts_off_when_pulled_up(raw_fmu, name, ground):
    """Swing -> support -> swing in one run: the clamped leg dropped 30 mm, standing 1.5 s,
    then the hoist pulls the body up with 2 W. F_ground >= 0 throughout, exactly 0 in the air;
    while the foot comes out of the ground the linear law's k d + c d' goes negative (it would
    pull): the force is 0 there."""
    leg = rig(raw_fmu, STAND, ground, instance=name, y_ground=foot_rel(*STAND)[1] - 0.03, **clamped_leg(STAND))
    rec = ("F_ground", "contact", "penetration", "y_body", "F_ground_t")
    a = leg.run({}, 1.5, 2.5e-4, record=rec)
    b = leg.run({"F_body": 2.0 * WEIGHT}, 0.3, 2.5e-4, record=rec)
    r = np.vstack([a, b])
    F, contact, pen = r[:, 1], r[:, 2], r[:, 3]
    assert np.all(F >= 0.0)
    assert np.all(F[pen <= 0.0] == 0.0) and np.all((F > 0.0) == (contact == 1.0))
    assert np.all(np.abs(r[:, 5]) <= ground["mu_ground"] * F + 1e-9)      # Coulomb limit
    # swing first, then support (touch-down), standing at the end of a, swing again after the pull
    first = np.argmax(contact == 1.0)
    assert first > 0 and np.all(contact[:first] == 0.0)
    assert np.all(a[-400:, 2] == 1.0) and a[-1, 1] == pytest.approx(WEIGHT, rel=1e-3)
    assert np.all(b[-200:, 2] == 0.0) and b[-1, 3] < -0.05 and b[-1, 4] > a[-1, 4] + 0.05
    if not ground.get("hunt_crossley"):
        # lift-off: k d + c d' < 0 while d > 0 (d' from the recorded penetration)
        dpen = np.gradient(pen, r[:, 0])
        raw = ground["k_ground"] * pen + ground["c_ground"] * dpen
        pulling = (pen > 0.0) & (raw < 0.0)
        assert np.any(pulling[len(a):]) and np.all(F[pulling] == 0.0)


# -- (c) energy -------------------------------------------------------------------------------
NO_LOSS = {"damp_hip": 0.0, "damp_knee": 0.0, "d_limit": 0.0, "c_slider": 0.0, "d_slider_stop": 0.0}


def test_free_fall_and_swing_conserve_energy_and_the_centre_of_mass_falls_at_g(raw_fmu):
    """No damping, no contact (ground 10 m below), no stops: 1 s of free fall with the leg
    swinging. E_total constant; the system's COM (from y_body and the angles) falls at g."""
    leg = rig(raw_fmu, (0.9, -1.2), **NO_LOSS, k_limit=0.0, y_ground=-10.0, k_slider_stop=0.0, y_body_min=-10.0,
              dq_hip_start=4.0, dq_knee_start=-6.0, v_body_start=0.5)
    E0 = leg.get("E_total")
    r = leg.run({}, 1.0, 1e-3, record=("E_total", "y_body", "q_hip", "q_knee", "F_ground", "v_body"))
    assert np.all(r[:, 5] == 0.0) and np.ptp(r[:, 3]) > 1.0 and np.ptp(r[:, 4]) > 1.0
    scale = M_TOT * G_ACC * np.ptp(r[:, 2])                      # energy turned over: 0.9 kJ
    assert np.max(np.abs(r[:, 1] - E0)) < 1e-8 * scale
    ycom = [(M_BODY * yb + M1 * (yb + coms_rel(a, b)[0][1]) + M2 * (yb + coms_rel(a, b)[1][1])) / M_TOT
            for yb, a, b in r[:, 2:5]]
    c1, c2 = coms_rel(0.9, -1.2)
    y0 = (M1 * c1[1] + M2 * c2[1]) / M_TOT
    # initial COM velocity: body 0.5 m/s plus the links' vertical COM velocity
    h = 1e-7
    c1h, c2h = coms_rel(0.9 + 4.0 * h, -1.2 - 6.0 * h)
    v0 = 0.5 + (M1 * (c1h[1] - c1[1]) + M2 * (c2h[1] - c2[1])) / h / M_TOT
    t = r[:, 0]
    assert np.max(np.abs(np.array(ycom) - (y0 + v0 * t - 0.5 * G_ACC * t * t))) < 1e-7


@pytest.mark.parametrize("name,ground", [("rigid", RIGID), ("elastic", ELASTIC),
                                         ("rigid-hunt-crossley", {**RIGID, "hunt_crossley": True})])
def test_a_lossless_contact_returns_the_energy_and_damping_only_removes_it(raw_fmu, name, ground):
    """The clamped leg dropped 30 mm with every loss off (undamped joint clamps too) and a
    frictionless, undamped ground: it bounces and E_total (contact and clamp spring energy
    included) stays constant; with the set's damping and friction, the joints' and the
    slider's, E only falls."""
    lossless = {**ground, **NO_LOSS, "c_ground": 0.0, "alpha_ground": 0.0, "mu_ground": 0.0}
    y_g = foot_rel(*STAND)[1] - 0.03
    leg = rig(raw_fmu, STAND, lossless, instance=name + "-lossless", y_ground=y_g, **clamped_leg(STAND, d=0.0))
    E0 = leg.get("E_total")
    r = leg.run({}, 0.5, 2.5e-4, record=("E_total", "contact", "F_ground"))
    assert np.any(r[:, 2] == 1.0) and r[:, 3].max() > 0.5 * WEIGHT           # it really hit the ground
    assert np.max(np.abs(r[:, 1] - E0)) < 1e-5 * WEIGHT * 0.03               # of the 6.9 J dropped (measured 5e-6)
    lossy = rig(raw_fmu, STAND, ground, instance=name + "-lossy", y_ground=y_g, **clamped_leg(STAND))
    E0 = lossy.get("E_total")
    r = lossy.run({}, 0.5, 2.5e-4, record=("E_total", "contact"))
    assert np.any(r[:, 2] == 1.0)
    assert np.all(np.diff(np.concatenate([[E0], r[:, 1]])) < 1e-9) and r[-1, 1] < E0 - 0.5


# -- (d) the three equivalent actuator loads of paper 000 section 2 ----------------------------
def _rigid_leg_inertia(q1, q2):
    """Femur + tibia with the knee fixed: one rigid body about the hip (parallel axes), and
    the vertical COM lever sum m_i dy_ci/dq1 that couples it to the body."""
    c1, c2 = coms_rel(q1, q2)
    I_hip = I1 + M1 * c1 @ c1 + I2 + M2 * c2 @ c2
    coupling = M1 * c1[0] + M2 * c2[0]          # d(y_ci)/dq1 = x_ci for a rotation about the hip
    return I_hip, coupling


@pytest.mark.parametrize("body", ["free", "clamped"])
def test_swing_the_hip_cylinder_sees_an_inertia_and_no_stiffness(raw_fmu, body):
    """Knee clamped, no gravity, foot in the air: a constant hip force accelerates the piston
    at F / m_eq from rest, m_eq = I / r^2 with I the leg's inertia about the hip (body
    clamped) or I - (sum m x_c)^2 / M (body free on the slider); the displacement grows as
    t^2 (no equilibrium) and without the force the displaced leg stays where it is."""
    q = TILT
    extra = clamped_body() if body == "clamped" else {}
    leg = rig(raw_fmu, q, instance=body, g=0.0, y_ground=-10.0, damp_hip=0.0, **clamped_knee(q[1]), **extra)
    I_hip, cpl = _rigid_leg_inertia(*q)
    I_eff = I_hip if body == "clamped" else I_hip - cpl * cpl / M_TOT
    r1 = lever("hip", q[0])
    m_eq = I_eff / r1 ** 2                                        # 173 kg free, 185 kg clamped
    x0 = leg.get("x_hip")
    F = 40.0
    r = leg.run({"F_hip": F}, 0.01, 1e-3, record=("x_hip",))
    dx5, dx10 = r[4, 1] - x0, r[9, 1] - x0
    assert F * 0.005 ** 2 / (2.0 * dx5) == pytest.approx(m_eq, rel=2e-3)
    assert dx10 / dx5 == pytest.approx(4.0, rel=2e-3)
    # the body-free and clamped masses differ by 7 %: the body coupling is in the mechanics
    assert (I_hip - cpl * cpl / M_TOT) / I_hip < 0.95
    # no static stiffness: at rest, displaced, with no force, the leg stays put
    still = rig(raw_fmu, (q[0] + 0.05, q[1]), instance=body + "-still", g=0.0, y_ground=-10.0, damp_hip=0.0,
                **clamped_knee(q[1]), **extra)
    x_s = still.get("x_hip")
    s = still.run({}, 0.5, 1e-2, record=("x_hip",))
    assert np.max(np.abs(s[:, 1] - x_s)) < 1e-12


def _kinematic_ratio(q1, q2, h=1e-6):
    """d y_foot / d x_cyl at the hip with the knee fixed, by central differences of the foot
    height and of the law-of-cosines cylinder length."""
    dy = foot_rel(q1 + h, q2)[1] - foot_rel(q1 - h, q2)[1]
    dx = cyl_length("hip", q1 + h) - cyl_length("hip", q1 - h)
    return dy / dx


def _static_x(leg, F, settle, tol=1e-13):
    leg.run({"F_hip": F}, settle, 1e-3)
    a = leg.get("x_hip")
    leg.run({}, 0.02, 1e-3)
    assert leg.get("x_hip") == pytest.approx(a, abs=tol)        # settled
    return a, leg.get("F_ground"), leg.get("q_hip", "q_knee")


@pytest.mark.parametrize("name,ground,settle", [("rigid", RIGID, 0.2), ("elastic", ELASTIC, 0.8)])
def test_support_the_hip_cylinder_sees_the_ground_stiffness_times_the_squared_ratio(raw_fmu, name, ground, settle):
    """Body and knee clamped, frictionless ground (the foot may slide), foot ahead of the hip
    so that the hip moves it vertically: the quasi-static stiffness at the hip cylinder is
    dF/dx = k_g (dy_foot/dx_cyl)^2 (rigid: 1.19e9 N/m, elastic: 5.89e6 N/m), with the body clamp
    in series for the rigid ground (1e10 N/m: 0.2 %). The ratio is taken at the pressed-in
    pose (elastic: 0.5 mm lower, 2 mrad of hip, 0.9 % on the ratio squared); what remains is
    the preload's geometric stiffness (about -0.3 % on the pad)."""
    q = TILT
    leg = rig(raw_fmu, q, ground, instance=name, y_ground=foot_rel(*q)[1], mu_ground=0.0,
              **clamped_knee(q[1], k=1e8, d=1e4), **clamped_body())
    k_g = ground["k_ground"]
    k_series = 1.0 / (1.0 / k_g + 1.0 / clamped_body()["k_slider_stop"])
    F0, dF = -300.0, 100.0
    x_lo, Fn_lo, q_lo = _static_x(leg, F0 - dF, settle)
    x_hi, Fn_hi, q_hi = _static_x(leg, F0 + dF, settle)
    assert Fn_lo > Fn_hi > 0.0                                    # pressed in, more so at F0 - dF
    ratio = _kinematic_ratio(0.5 * (q_lo[0] + q_hi[0]), 0.5 * (q_lo[1] + q_hi[1]))   # about 7.7
    assert abs(_kinematic_ratio(*q) / ratio - 1.0) < 1e-2          # near the start pose's
    k_meas = (2 * dF) / (x_hi - x_lo)
    assert k_meas == pytest.approx(k_series * ratio ** 2, rel=5e-3)
    assert k_meas == pytest.approx(k_g * ratio ** 2, rel=5e-3)
    # and the ground force change is the cylinder's through the same ratio (virtual work)
    assert (Fn_lo - Fn_hi) == pytest.approx(2 * dF / abs(ratio), rel=1e-2)


def test_rigid_and_elastic_support_differ_by_the_stiffness_ratio(raw_fmu):
    """The same measurement on both sets: the cylinder stiffness scales with k_g (200x),
    the swing case has none."""
    q = TILT
    ks = []
    for name, ground, settle in (("r", RIGID, 0.2), ("e", ELASTIC, 0.8)):
        leg = rig(raw_fmu, q, ground, instance=name, y_ground=foot_rel(*q)[1], mu_ground=0.0,
                  **clamped_knee(q[1], k=1e8, d=1e4), **clamped_body())
        x1 = _static_x(leg, -400.0, settle)[0]
        x2 = _static_x(leg, -200.0, settle)[0]
        ks.append(200.0 / (x2 - x1))
    assert ks[0] / ks[1] == pytest.approx(RIGID["k_ground"] / ELASTIC["k_ground"], rel=1.5e-2)


def test_with_the_body_free_on_the_slider_the_normal_stiffness_cancels(raw_fmu):
    """Paper 000's rig as it is: the body free on its slider (only the knee clamped), foot
    sticking. The ground must carry W in every static state, so moving the hip piston lifts
    the body instead of pressing the ground: the normal stiffness k_g drops out and the
    cylinder sees the tangential stick spring, k_t (dx_foot/dx_cyl)^2 = 1.79e8 N/m, the
    same on rigid and elastic ground (the difference of the two supports is dynamic only:
    the body mass against k_g)."""
    q = TILT
    F_hip, _ = holding_forces(*q, WEIGHT)
    h = 1e-6
    ratio_x = ((foot_rel(q[0] + h, q[1])[0] - foot_rel(q[0] - h, q[1])[0])
               / (cyl_length("hip", q[0] + h) - cyl_length("hip", q[0] - h)))
    ks = []
    for name, ground, settle in (("r", RIGID, 0.5), ("e", ELASTIC, 1.5)):
        leg = rig(raw_fmu, q, ground, instance=name, y_ground=foot_rel(*q)[1] + WEIGHT / ground["k_ground"],
                  **clamped_knee(q[1], k=1e8, d=1e4))
        x1, Fn1, _ = _static_x(leg, F_hip - 50.0, settle, tol=1e-12)      # of 5.6e-7 m
        x2, Fn2, _ = _static_x(leg, F_hip + 50.0, settle, tol=1e-12)
        assert Fn1 == pytest.approx(WEIGHT, rel=1e-6) and Fn2 == pytest.approx(WEIGHT, rel=1e-6)
        ks.append(100.0 / (x2 - x1))
        assert ks[-1] == pytest.approx(ground["k_ground_t"] * ratio_x ** 2, rel=5e-3)   # measured -0.16 %
    assert ks[0] == pytest.approx(ks[1], rel=1e-5)


# -- the 3-DOF dynamics against an independent Lagrangian model -------------------------------
def test_matches_an_independent_lagrangian_model_with_the_body_and_the_pad(raw_fmu):
    """Body free on the slider, the leg swinging under cylinder forces, then landing on the
    elastic pad (frictionless): the FMU against Lagrange's equations built from the COM
    positions alone (mass matrix sum m J^T J + I Jw^T Jw with the COM Jacobians by central
    differences, Coriolis from its Christoffel symbols, gravity as dV/dx, the contact force
    through the foot Jacobian), integrated by scipy (RK45, rtol 1e-9)."""
    F = (60.0, -20.0)
    pad = {**ELASTIC, "mu_ground": 0.0}
    y_g = foot_rel(*STAND)[1] - 0.01
    mb, kg, cg, cs = pad["m_body"], pad["k_ground"], pad["c_ground"], pad["c_slider"]
    masses = np.array([mb, M1, M2])
    E3 = np.eye(3)

    def points(X):
        """X (n, 3) = (yb, q1, q2) -> (n, 4, 2): COMs of body, femur, tibia, then the foot."""
        yb, q1, q2 = X[:, 0], X[:, 1], X[:, 2]
        kx, ky = L1 * np.sin(q1), yb - L1 * np.cos(q1)
        return np.stack([np.stack([0.0 * yb, yb], -1),
                         np.stack([D1 * np.sin(q1), yb - D1 * np.cos(q1)], -1),
                         np.stack([kx + D2 * np.sin(q1 + q2), ky - D2 * np.cos(q1 + q2)], -1),
                         np.stack([kx + L2 * np.sin(q1 + q2), ky - L2 * np.cos(q1 + q2)], -1)], 1)

    def jacobians(X, h=1e-6):
        """(n, 4, 2, 3): d point / d x by central differences."""
        Xp = (X[:, None, :] + h * E3[None]).reshape(-1, 3)
        Xm = (X[:, None, :] - h * E3[None]).reshape(-1, 3)
        d = (points(Xp) - points(Xm)).reshape(len(X), 3, 4, 2) / (2 * h)
        return d.transpose(0, 2, 3, 1)

    def Bmat(X):
        J = jacobians(X)[:, :3]
        B = np.einsum("b,nbik,nbil->nkl", masses, J, J)
        B[:, 1:, 1:] += I1 * np.array([[1.0, 0.0], [0.0, 0.0]]) + I2 * np.ones((2, 2))
        return B

    def rhs(t, s):
        x, w = s[:3], s[3:]
        h = 1e-5
        Bs = Bmat(np.vstack([x, x + h * E3, x - h * E3]))
        dB = ((Bs[1:4] - Bs[4:7]) / (2 * h)).transpose(1, 2, 0)       # dB_ij / dx_k
        Cw = np.einsum("ijk,j,k->i", 0.5 * (dB + dB.transpose(0, 2, 1) - dB.transpose(2, 1, 0)), w, w)
        J = jacobians(x[None])[0]
        Gv = G_ACC * np.einsum("b,bk->k", masses, J[:3, 1, :])          # dV/dx, V = g sum m y
        Jf = J[3]
        d = y_g - points(x[None])[0, 3, 1]
        Fn = max(0.0, kg * d - cg * (Jf[1] @ w)) if d > 0 else 0.0
        Q = Jf[1] * Fn
        Q[0] -= cs * w[0]
        Q[1] += F[0] * lever("hip", x[1]) - P["damp_hip"] * w[1]
        Q[2] += F[1] * lever("knee", x[2]) - P["damp_knee"] * w[2]
        return np.concatenate([w, np.linalg.solve(Bs[0], Q - Cw - Gv)])

    s0 = [0.0, STAND[0], STAND[1], 0.0, 0.5, -0.8]
    leg = rig(raw_fmu, STAND, pad, y_ground=y_g, dq_hip_start=s0[4], dq_knee_start=s0[5])
    r = leg.run({"F_hip": F[0], "F_knee": F[1]}, 0.15, 5e-3, record=("y_body", "q_hip", "q_knee", "contact"))
    assert r[0, 4] == 0.0 and np.any(r[:, 4] == 1.0)                  # swing, then on the pad
    # RK45 at rtol 1e-9: tighter tolerances only chase the finite-difference noise of rhs (about 1e-10)
    ref = solve_ivp(rhs, (0, r[-1, 0]), s0, method="RK45", t_eval=r[:, 0], rtol=1e-9, atol=1e-12)
    assert ref.success
    assert np.max(np.abs(r[:, 1:4] - ref.y[:3].T)) < 1e-7          # measured 1e-8 (m, rad)


# -- integrator on the stiff contact --------------------------------------------------------
def test_the_shared_integrator_stays_cheap_and_accurate_on_rigid_ground(raw_fmu):
    """Drop 20 mm onto the rigid set, joints free under constant forces (the lightest foot, so
    the stiffest contact): sub-steps per ms bounded (measured: 5-19 in the air, 630 in the
    impact ms of the linear law, whose c d' jumps to 1.3e4 N, 20-100 just after, 5-6 standing),
    and the force history the same at rtol 1e-8 (default) and 1e-10."""
    runs = {}
    for rtol in (1e-8, 1e-10):
        leg = rig(raw_fmu, STAND, instance=f"tol{rtol}", y_ground=foot_rel(*STAND)[1] - 0.02, solver_rtol=rtol)
        F_hip, F_knee = holding_forces(*STAND, WEIGHT)
        runs[rtol] = leg.run({"F_hip": F_hip, "F_knee": F_knee}, 0.6, 1e-3, record=("F_ground", "solver_steps"))
    r = runs[1e-8]
    per_ms = np.diff(np.concatenate([[0.0], r[:, 2]]))
    assert per_ms.max() < 1000 and np.mean(per_ms) < 40 and np.mean(per_ms[-100:]) < 15
    assert np.max(np.abs(r[:, 1] - runs[1e-10][:, 1])) < 1e-4 * r[:, 1].max()


# -- bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize("name,value,rng", [("m_body", 0.0, "(0, inf)"), ("m_body", -20.0, "(0, inf)"),
                                            ("k_ground", 0.0, "(0, inf)"), ("c_ground", -1.0, "[0, inf)"),
                                            ("c_ground_t", 0.0, "(0, inf)"), ("k_ground_t", -1.0, "(0, inf)"),
                                            ("mu_ground", -0.1, "[0, 10]"), ("n_ground", 0.5, "[1, 3]"),
                                            ("c_slider", -1.0, "[0, inf)"), ("d_ref_ground", 0.0, "(0, 1]"),
                                            ("y_ground", math.nan, "[-10, 10]")])
def test_bad_support_parameter_is_fmi2Error_naming_it(raw_fmu, name, value, rng):
    f = raw_fmu(M, {"support_rig": True}, init=False)
    assert f.set(name, value) == FMI_ERROR
    msgs = [m for s, m in f.log if s == FMI_ERROR]
    assert msgs and name in msgs[-1] and rng in msgs[-1], f.log


@pytest.mark.parametrize("params,needle", [
    ({"y_body_min": 0.2, "y_body_max": 0.1}, "y_body_min"),
    ({"y_body_start": 0.3}, "y_body_start"),
])
def test_inconsistent_slider_is_fmi2Error_at_initialisation(raw_fmu, params, needle):
    f = raw_fmu(M, {"support_rig": True, **params})
    assert f.status == FMI_ERROR
    assert any(needle in m for s, m in f.log if s == FMI_ERROR), f.log


@pytest.mark.parametrize("inp", ["F_body", "F_hip"])
def test_non_finite_input_is_fmi2Error_naming_it(raw_fmu, inp):
    f = rig(raw_fmu, STAND)
    assert f.step(1e-3) == 0
    assert f.set(inp, math.nan) == 0
    assert f.step(1e-3) == FMI_ERROR
    assert any(inp in m for s, m in f.log if s == FMI_ERROR), f.log


# -- (e) the fixed hip is unchanged ---------------------------------------------------------
BASELINE = json.loads((HERE / "leg_mechanics_fixed_hip.json").read_text())


def _scenarios(raw_fmu, extra):
    out = {}
    leg = raw_fmu(M, {"q_hip_start": 0.5, "q_knee_start": -0.8, "dq_hip_start": 0.3, **extra}, instance="A")
    rows = []
    for Fh, Fk, n in ((150.0, -40.0, 120), (3000.0, 3000.0, 60), (-3000.0, 200.0, 60)):
        leg.set("F_hip", Fh)
        leg.set("F_knee", Fk)
        for i in range(n):
            assert leg.step(1e-3) == 0
            if i % 20 == 19:
                rows.append([leg.t] + leg.get(*BASELINE["outputs"]))
    out["A"] = rows
    leg = raw_fmu(M, {"q_hip_start": 1.0472, "q_knee_start": -0.7854, **extra}, instance="B")
    rows = []
    for i in range(200):
        assert leg.step(1e-3) == 0
        if i % 40 == 39:
            rows.append([leg.t] + leg.get(*BASELINE["outputs"]))
    out["B"] = rows
    return out


@pytest.mark.parametrize("extra", [{}, {"m_body": 55.0, "k_ground": 1e3, "y_ground": 0.0, "F_body": 1e4}],
                         ids=["defaults", "rig-parameters-set-but-off"])
def test_fixed_hip_is_unchanged(raw_fmu, extra):
    """support_rig = false: every old output of two scenarios (a swing under forces into both
    joint limits, a damped free swing) equals what the FMU built from main before support_rig
    (commit da148b6) gave (tests/components/leg_mechanics_fixed_hip.json), to the integrator's
    tolerance (rtol 1e-8; atol 1e-8 rad/s, and 1e-8 in J for E_total): it was bit for bit until
    2026-12-21, when the trigonometry went to the addition theorems (two sin/cos pairs an
    evaluation), rounding-level changes that the error control may carry up to its tolerance
    (largest seen: 4e-9 J, 1e-9 rad/s, in a joint limit).  The rig's parameters and F_body
    change nothing, bit for bit (the same binary); the new outputs are 0 / the old foot."""
    got = _scenarios(raw_fmu, extra)
    for key, rows in BASELINE["runs"].items():
        assert len(got[key]) == len(rows)
        for g_row, b_row in zip(got[key], rows):
            assert g_row[0] == b_row[0]
            want = [float.fromhex(v) for v in b_row[1:]]
            assert g_row[1:] == pytest.approx(want, rel=1e-8, abs=1e-8), key
    if extra:
        plain = _scenarios(raw_fmu, {})
        assert {k: [[float(v).hex() for v in r] for r in rows] for k, rows in got.items()} == \
            {k: [[float(v).hex() for v in r] for r in rows] for k, rows in plain.items()}
    leg = raw_fmu(M, {"q_hip_start": 0.5, "q_knee_start": -0.8, **extra}, instance="new")
    leg.run({"F_hip": 100.0}, 0.05, 1e-3)
    assert leg.get("y_body", "v_body", "F_ground", "F_ground_t", "contact", "penetration") == [0.0] * 6
    assert leg.get("foot_x_world", "foot_y_world") == leg.get("foot_x", "foot_y")


# -- the leg-support system -------------------------------------------------------------------
def test_leg_support_system_lands_and_stands_on_its_pids():
    """ssp/systems/leg-support (Jacobi, 0.25 ms): dropped 10 mm, the leg lands (bounces 3
    times, F_ground up to about 4 kN), then stands: in the last 0.4 s of 1 s the ground carries
    W within 8 % (a slow hunting of the knee PID at its valve's dead band, +-7 %, measured), the
    joints hold 30 / -60 deg within 0.3 deg, the body moves less than 0.5 mm."""
    from hydroleg.ssp import packing
    from hydroleg.ssp.master import simulate_ssp
    from hydroleg.ssp.reader import read_ssd
    from hydroleg.ssp.archive import open_ssp
    with open_ssp(packing.ssp_path("leg-support")) as folder:
        leg = read_ssd(folder).component("leg").parameter_values
    for k, v in RIGID.items():                                   # the system uses the rigid set
        assert leg[k] == v, k
    r = simulate_ssp(str(packing.ssp_path("leg-support")), 1.0, 2.5e-4, "jacobi")
    t, F, contact = r.time, r["leg.F_ground"], r["leg.contact"]
    assert np.all(F >= 0.0) and contact[0] == 0.0 and np.any(contact == 1.0)
    late = t > 0.6
    assert np.all(contact[late] == 1.0)
    assert np.all(np.abs(F[late] / WEIGHT - 1.0) < 0.08) and abs(np.mean(F[late]) / WEIGHT - 1.0) < 0.01
    assert np.max(np.abs(np.degrees(r["leg.q_hip"][late]) - 30.0)) < 0.3
    assert np.max(np.abs(np.degrees(r["leg.q_knee"][late]) + 60.0)) < 0.3
    assert np.ptp(r["leg.y_body"][late]) < 5e-4
