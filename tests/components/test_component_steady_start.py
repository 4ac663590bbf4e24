"""The components' steady start (init_steady, issue 25 item 2), through their FMUs: the start is
computed in initialization mode from the inputs set there (components/*/README.md, "Steady
start")."""
from __future__ import annotations

import math

import pytest

PROPORTIONAL = {"Ka": 0.1, "Kxv": 1e-3, "T_sol": 1.6e-3, "Kvf": 1e4, "omega_mf": 231.5, "zeta_mf": 0.7,
                "xv_max": 1e-3, "overlap_pos": 1e-4, "overlap_neg": 1.1e-4, "Kd": 1.12e-4, "ps": 16e6, "p0": 1e5}


def _initialised(raw_fmu, model, params, inputs):
    f = raw_fmu(model, params, init=False)
    for k, v in inputs.items():
        assert f.set(k, v) == 0
    return f, f.inst.exit_initialization_mode()


@pytest.mark.parametrize("d_rod,F,x,v", [(0.010, 73.39, 0.03, 0.0), (0.010, -900.0, 0.05, 0.0),
                                         (0.010, 400.0, 0.02, 2e-3), (0.0, 1000.0, 0.03, 0.0)])
def test_cylinder_starts_with_the_force_it_must_hold(raw_fmu, d_rod, F, x, v):
    f, st = _initialised(raw_fmu, "AsymmetricCylinder", {"init_steady": True, "d_rod": d_rod, "p0": 1e5},
                         {"F_hold": F, "x_piston": x, "v_piston": v})
    assert st == 0, f.log
    pA, pB, Fp, Ff = f.get("pA", "pB", "F_piston", "F_friction")
    assert pA + pB == pytest.approx(16e6 + 1e5, rel=1e-14)
    assert Fp == pytest.approx(F, abs=1e-9 * max(1.0, abs(F)))       # friction at v included (v != 0)
    Ap, alpha = 0.25 * math.pi * 0.016 ** 2, (0.016 ** 2 - d_rod ** 2) / 0.016 ** 2
    assert pA == pytest.approx((F + Ff) / Ap / (1 + alpha) + alpha * 16.1e6 / (1 + alpha), rel=1e-12)


def test_cylinder_keeps_the_stored_start_by_default(raw_fmu):
    f, st = _initialised(raw_fmu, "AsymmetricCylinder", {"pA_start": 5e6, "pB_start": 8e6}, {"F_hold": 500.0})
    assert st == 0
    assert f.get("pA", "pB") == [5e6, 8e6]


def test_cylinder_that_cannot_hold_is_an_error_at_exit_initialization(raw_fmu):
    f, st = _initialised(raw_fmu, "AsymmetricCylinder", {"init_steady": True}, {"F_hold": 4000.0})
    assert st == 3   # fmi2Error
    msg = " ".join(m for s, m in f.log if s == 3)
    assert "steady start impossible: F_hold = 4000 N needs pA = 1.84577e+07 Pa, pB = -2.35767e+06 Pa" in msg and "outside [max(p_min, p0), ps]" in msg


def test_cylinder_pressures_do_not_move_at_rest_with_the_valve_feeding_the_leak(raw_fmu):
    """The cylinder at its steady start, fed the flows of the ServoValve at its steady opening:
    both chambers balance (dp/dt = 0 up to rounding) over 50 ms."""
    cyl, st = _initialised(raw_fmu, "AsymmetricCylinder", {"init_steady": True}, {"F_hold": -14.36, "x_piston": 0.03})
    assert st == 0
    pA, pB, QL = cyl.get("pA", "pB", "QL")
    valve, st = _initialised(raw_fmu, "ServoValve", {**PROPORTIONAL, "init_steady": True},
                             {"pA": pA, "pB": pB, "q_hold": QL})
    assert st == 0
    qA, qB, xv, u_hold = valve.get("qA", "qB", "xv", "u_hold")
    assert qA == pytest.approx(QL, rel=1e-12) and qB == pytest.approx(-QL, rel=1e-12)
    assert xv < -1.1e-4 and u_hold == pytest.approx(xv / (0.1 * 1e-3), rel=1e-14)
    assert valve.set("u", u_hold) == 0            # the controller's steady command
    for _ in range(200):
        assert valve.set("pA", cyl.get("pA")) == 0 and valve.set("pB", cyl.get("pB")) == 0
        assert valve.step(2.5e-4) == 0
        assert cyl.set("qA", valve.get("qA")) == 0 and cyl.set("qB", valve.get("qB")) == 0
        assert cyl.step(2.5e-4) == 0
    assert cyl.get("pA") == pytest.approx(pA, abs=1.0) and cyl.get("pB") == pytest.approx(pB, abs=1.0)


@pytest.mark.parametrize("model,params,inputs", [
    ("PID", {"u_db_pos": 1.0, "u_db_neg": 1.1, "Kp": 5.5, "Ki": 2.0}, {}),
    ("ForceController", {}, {}),
])
@pytest.mark.parametrize("u_hold", [-1.1015, 1.0004, 0.004, 3.0])
def test_controller_starts_at_the_holding_command(raw_fmu, model, params, inputs, u_hold):
    f, st = _initialised(raw_fmu, model, {**params, "init_steady": True}, {**inputs, "u_hold": u_hold})
    assert st == 0
    assert f.get("u") == pytest.approx(u_hold, rel=1e-12)
    for _ in range(5):                 # zero error, at rest: the samples repeat it
        assert f.step(1e-3) == 0
        assert f.get("u") == pytest.approx(u_hold, rel=1e-12)


def test_leg_holding_forces_hold_the_pose(raw_fmu):
    """F_hold_* give q'' = 0: with them held the leg stays (fixed hip and the rig standing on the
    ground at its static penetration, the weight on the knee)."""
    cases = [({"q_hip_start": 0.5236, "q_knee_start": -1.0472}, 1e-9),
             ({"q_hip_start": 0.5235987755982988, "q_knee_start": -1.0471975511965976, "support_rig": True,
               "y_ground": -0.5196037155206632}, 2e-6)]
    for params, tol in cases:
        leg = raw_fmu("LegMechanics", params)
        F1, F2 = leg.get("F_hold_hip", "F_hold_knee")
        assert leg.set("F_hip", F1) == 0 and leg.set("F_knee", F2) == 0
        q0 = leg.get("q_hip", "q_knee")
        for _ in range(20):
            assert leg.step(1e-3) == 0
        q = leg.get("q_hip", "q_knee")
        assert max(abs(a - b) for a, b in zip(q, q0)) < tol, (params, q, q0)
        tau = leg.get("tau_gravity_hip", "lever_hip")
        if not params.get("support_rig"):
            assert F1 == pytest.approx(tau[0] / tau[1], rel=1e-12)


def test_leg_in_free_fall_needs_no_holding_force(raw_fmu):
    leg = raw_fmu("LegMechanics", {"q_hip_start": 0.5, "q_knee_start": -1.0, "support_rig": True, "y_ground": -2.0})
    assert leg.get("F_hold_hip", "F_hold_knee") == pytest.approx([0.0, 0.0], abs=1e-9)


def test_variable_load_holding_force_and_energy_balance_from_a_preload(raw_fmu):
    f = raw_fmu("VariableLoad", {"x_start": 1e-3, "variable_load": True})
    assert f.get("F_hold") == pytest.approx(1e6 * 1e-3 + 1e15 * 1e-12, rel=1e-12)
    assert f.set("F_piston", f.get("F_hold")) == 0
    for _ in range(20):
        assert f.step(1e-3) == 0
    assert f.get("x_F") == pytest.approx(1e-3, abs=1e-12)
    assert abs(f.get("E_balance")) < 1e-9


def test_hdu_that_cannot_hold_its_load_is_an_error(raw_fmu):
    f = raw_fmu("VariableLoadHDU", {"x_start": 5e-3, "variable_load": False})   # 5 kN > Ap (ps - p0) = 2.2 kN
    assert f.status == 3
    assert any("steady start impossible: the load force 5000 N" in m for s, m in f.log if s == 3)
