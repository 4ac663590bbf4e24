"""The monolithic reference of leg-position (ssp/references/leg_system.py): its pieces
against the FMUs, rest, and the co-simulation against it."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hydroleg.ssp.references.leg_system import (Cylinder, Leg, Valve, parameters, simulate_monolithic)

PRM = parameters()


def _fmu_params(p: dict, skip=()) -> dict:
    return {k: (bool(v) if k in ("tlm", "init_steady") else v) for k, v in p.items() if k not in skip}


@pytest.mark.parametrize("u", [3.0, -2.5, 0.9, 8.0])
def test_valve_spool_and_flows_match_fmu(raw_fmu, u):
    p = PRM["valve_hip"]
    assert p["tlm"] == 0.0
    f = raw_fmu("ServoValve", _fmu_params(p))
    v = Valve(p)
    h, n = 2e-4, 10
    f.run({"u": u, "pA": 5e6, "pB": 8e6}, n * h, h)
    sol = solve_ivp(lambda t, s: v.derivs(u, s), (0, n * h), np.zeros(4), method="Radau", rtol=1e-10,
                    atol=[1e-12, 1e-12, 1e-10, 1e-10])
    xv = f.get("xv")
    assert xv == pytest.approx(v.limit(sol.y[1, -1]), rel=1e-4, abs=1e-9)
    for pA, pB in ((5e6, 8e6), (1.2e7, 2e6), (15.99e6, 0.11e6), (0.5e6, 15e6)):
        f.set("pA", pA)
        f.set("pB", pB)
        assert f.step(1e-9) == 0     # outputs at the new pressures; the spool does not move in 1 ns
        qA, qB = v.flows(f.get("xv"), pA, pB)
        assert f.get("qA") == pytest.approx(qA, rel=1e-6, abs=1e-12)
        assert f.get("qB") == pytest.approx(qB, rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("qA,qB,x,v", [(1e-5, -8e-6, 0.03, 0.02), (-4e-6, 3e-6, 0.01, -0.05),
                                       (0.0, 0.0, 0.0295, 0.0), (2e-6, -1e-6, 0.069, 0.1)])
def test_cylinder_pressures_and_force_match_fmu(raw_fmu, qA, qB, x, v):
    p = PRM["cyl_hip"]
    assert p["tlm"] == 0.0 and p["V_hoseA"] == p["V_hoseB"] == 2e-6
    f = raw_fmu("AsymmetricCylinder", {**_fmu_params(p), "init_steady": False})   # the stored start
    c = Cylinder(p)
    h = 1e-4
    f.run({"qA": qA, "qB": qB, "x_piston": x, "v_piston": v}, h, h)
    sol = solve_ivp(lambda t, s: c.derivs(s[0], s[1], qA, qB, x + v * t, v), (0, h),
                    [p["pA_start"], p["pB_start"]], method="Radau", rtol=1e-12, atol=1e-4)
    pA, pB = sol.y[:, -1]
    dA, dB = pA - p["pA_start"], pB - p["pB_start"]
    assert f.get("pA") - p["pA_start"] == pytest.approx(dA, rel=1e-4, abs=1e-2)
    assert f.get("pB") - p["pB_start"] == pytest.approx(dB, rel=1e-4, abs=1e-2)
    F = c.force(f.get("pA"), f.get("pB"), x + v * h, v)
    assert f.get("F_piston") == pytest.approx(F, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("q1,q2,w1,w2,F1,F2", [(0.5236, -1.0472, 0.0, 0.0, 73.39, -14.36),
                                               (0.9, -1.4, 1.5, -2.0, 500.0, -300.0),
                                               (-0.34, 0.17, -0.5, 0.5, -100.0, 200.0)])
def test_leg_acceleration_matches_fmu(raw_fmu, q1, q2, w1, w2, F1, F2):
    p = dict(PRM["leg"], q_hip_start=q1, q_knee_start=q2, dq_hip_start=w1, dq_knee_start=w2)
    f = raw_fmu("LegMechanics", p)
    leg = Leg(p)
    h = 1e-6
    f.run({"F_hip": F1, "F_knee": F2}, h, h)

    def rhs(t, s):
        return [s[2], s[3], *leg.accel(*s, F1, F2)]
    sol = solve_ivp(rhs, (0, h), [q1, q2, w1, w2], method="Radau", rtol=1e-12, atol=1e-14)
    a_ref = leg.accel(q1, q2, w1, w2, F1, F2)
    a_fmu = ((f.get("dq_hip") - w1) / h, (f.get("dq_knee") - w2) / h)
    a_mono = ((sol.y[2, -1] - w1) / h, (sol.y[3, -1] - w2) / h)
    for i in range(2):
        assert a_fmu[i] == pytest.approx(a_mono[i], rel=1e-6, abs=1e-6)
        assert a_mono[i] == pytest.approx(a_ref[i], rel=1e-3, abs=1e-3)
    x, vp = leg.piston(0, q1, w1)
    assert f.get("x_hip") == pytest.approx(leg.piston(0, f.get("q_hip"), f.get("dq_hip"))[0], rel=1e-12)
    assert f.get("v_hip") == pytest.approx(leg.piston(0, f.get("q_hip"), f.get("dq_hip"))[1], rel=1e-12, abs=1e-15)
    assert abs(f.get("x_hip") - x) < 1e-5


def test_reference_at_rest_stays_at_rest():
    # without the piston-seal leakage the SSP's start is an exact equilibrium: nothing moves
    r = simulate_monolithic(0.099, {"cyl_hip.C_leak": 0.0, "cyl_knee.C_leak": 0.0})
    for j in ("hip", "knee"):
        assert np.max(np.abs(r[f"leg.q_{j}"] - r[f"leg.q_{j}"][0])) < 1e-10
        assert np.max(np.abs(r[f"pid_{j}.u"])) < 1e-6
        assert np.max(np.abs(r[f"cyl_{j}.pA"] - r[f"cyl_{j}.pA"][0])) < 1.0
    # with the default leakage (a few MPa/s into chamber A while the valve is closed in its overlap)
    # the PID holds the pose: drift below 0.05 deg before the step
    r = simulate_monolithic(0.099)
    for j in ("hip", "knee"):
        assert np.max(np.abs(r[f"leg.q_{j}"] - r[f"leg.q_{j}"][0])) < np.radians(0.05)


def test_cosim_jacobi_within_one_percent_of_reference(tmp_path):
    from hydroleg.ssp.experiments import RunContext
    from hydroleg.ssp.experiments.leg_accuracy import leg_cosim_accuracy
    o = leg_cosim_accuracy(RunContext(tmp_path))
    assert o.failures() == []
    m = o.metrics
    # measured: Jacobi 0.41 % (0.25 ms), 0.38 % (0.125 ms); Gauss-Seidel 0.16 %, 0.12 %
    assert 0.0 < m["nrmse_pct_jacobi"] < 1.0
    assert 0.0 < m["nrmse_pct_gauss_seidel"] < m["nrmse_pct_jacobi"]
    for master in ("jacobi", "gauss_seidel"):
        assert m[f"nrmse_pct_{master}_0p000125"] <= m[f"nrmse_pct_{master}_0p00025"] * 1.01
    assert (tmp_path / "results.csv").exists() and (tmp_path / "leg_cosim_accuracy.png").exists()


@pytest.mark.parametrize("system,ctrl", [("leg-position-lqr", "lqr"), ("leg-position-fl", "fl")])
def test_lqr_and_fl_references_and_their_cosim_at_the_default(system, ctrl):
    """The same plant under the LQR / FL core: at rest (no leakage, references held) nothing moves
    and the commands stay constant inside the valve's overlap (LQR at the null, FL at -0.11 V: its
    model's holding term); the default co-simulation (Jacobi, 0.25 ms, leg-step
    references) is within 1 % of the reference (measured 0.44 / 0.35 %), Gauss-Seidel closer."""
    from hydroleg.ssp.experiments.common import simulate
    rest = simulate_monolithic(0.05, {"cyl_hip.C_leak": 0.0, "cyl_knee.C_leak": 0.0}, system=system)
    for j in ("hip", "knee"):
        assert np.max(np.abs(rest[f"leg.q_{j}"] - rest[f"leg.q_{j}"][0])) < 1e-8
        assert np.ptp(rest[f"{ctrl}.u_{j}"]) < 1e-6 and np.max(np.abs(rest[f"{ctrl}.u_{j}"])) < 0.5
    ref = simulate_monolithic(0.6, system=system)
    e = {}
    for m in ("jacobi", "gauss-seidel"):
        r = simulate(system, {}, 0.6, 2.5e-4, m).result
        idx = np.searchsorted(r.time, ref["time"] - 1e-12)
        e[m] = max(np.sqrt(np.mean((r[q][idx] - ref[q]) ** 2)) / np.ptp(ref[q]) * 100
                   for q in ("leg.q_hip", "leg.q_knee"))
    assert 0.0 < e["gauss-seidel"] < e["jacobi"] < 1.0, e


# ---------------------------------------------------------------- the support rig (support_rig = true)

RIG = parameters(system_dir=__import__("hydroleg.ssp.references.leg_system", fromlist=["SYSTEM_DIR"]).SYSTEM_DIR.parent
                 / "leg-support-phases")["leg"]


@pytest.mark.parametrize("hunt_crossley", [0.0, 1.0])
@pytest.mark.parametrize("q1,q2,w1,w2,yb,vb,F1,F2,Fb", [
    (0.5236, -1.0472, 0.0, 0.0, -0.012, -0.3, 500.0, -300.0, 0.0),      # in the air
    (0.5236, -1.0472, 0.0, 0.0, -0.0205, -0.3, 500.0, -300.0, 0.0),     # landing, 0.5 mm penetration
    (0.5236, -1.0472, 0.3, -0.5, -0.0215, 0.1, -100.0, 200.0, 150.0),   # in contact, foot sliding
    (0.7, -1.3, 1.0, -2.0, -0.05, 0.2, -100.0, 200.0, 150.0)])
def test_rig_port_matches_leg_core(q1, q2, w1, w2, yb, vb, F1, F2, Fb, hunt_crossley):
    """Leg.rig_forces / rig_accel against the LegMechanics core with support_rig: the foot, the
    contact forces and the accelerations of one tiny step (Radau of the port over the same step)."""
    from hydroleg.ssp.references.leg_system import NamedCore
    p = dict(RIG, q_hip_start=q1, q_knee_start=q2, dq_hip_start=w1, dq_knee_start=w2, y_body_start=yb,
             v_body_start=vb, hunt_crossley=hunt_crossley)
    c = NamedCore("LegMechanics", p)
    leg = Leg(p)
    h = 1e-9
    c.step(0.0, h, F_hip=F1, F_knee=F2, F_body=Fb)

    def rhs(t, s):
        a1, a2, a0, zd = leg.rig_accel(*s, F1, F2, Fb)
        return [s[2], s[3], a1, a2, s[5], a0, zd]
    sol = solve_ivp(rhs, (0, h), [q1, q2, w1, w2, yb, vb, 0.0], method="Radau", rtol=1e-12, atol=1e-16)
    x = sol.y[:, -1]
    a_core = ((c["dq_hip"] - w1) / h, (c["dq_knee"] - w2) / h, (c["v_body"] - vb) / h)
    a_mono = ((x[2] - w1) / h, (x[3] - w2) / h, (x[5] - vb) / h)
    for i in range(3):
        assert a_core[i] == pytest.approx(a_mono[i], rel=1e-5, abs=1e-4)
    r = leg.rig_forces(*x)
    assert c["F_ground"] == pytest.approx(r["Fn"], rel=1e-6, abs=1e-6)
    assert c["F_ground_t"] == pytest.approx(r["Ft"], rel=1e-5, abs=1e-6)
    assert c["contact"] == (1.0 if r["Fn"] > 0 else 0.0)
    assert c["penetration"] == pytest.approx(r["d"], rel=1e-9, abs=1e-12)
    assert c["foot_x_world"] == pytest.approx(r["xf"], rel=1e-9, abs=1e-12)
    assert c["foot_y_world"] == pytest.approx(r["yf"], rel=1e-9, abs=1e-12)


def test_support_reference_falls_and_stands():
    """leg-support: the body falls 10 mm onto the (linear) ground, bounces and stands: at 0.5 s the
    ground carries the weight of the rig and the body rests at its static penetration."""
    r = simulate_monolithic(0.5, system="leg-support")
    p = RIG
    W = (p["m_body"] + p["m_femur"] + p["m_tibia"]) * p["g"]
    assert r["leg.contact"][0] == 0.0 and r["leg.F_ground"].max() > 2 * W
    assert r["leg.F_ground"][-1] == pytest.approx(W, rel=2e-3)
    assert abs(r["leg.v_body"][-1]) < 1e-3
    assert np.min(r["leg.F_ground"]) >= 0.0


def test_support_pid_default_cosim_within_one_percent():
    """leg-support-pid at its default (Gauss-Seidel, 0.25 ms), 0.3 s: within 1 % of the rig-aware
    reference on the joint angles and the hip force (measured 0.37 / 0.30 % over 0.5 s), and
    Gauss-Seidel with plain exchange and lumped hoses at 10 us agrees with it to 0.02 %.  Before
    Gauss-Seidel fed the transmission lines their start-of-step value the TLM figure was 3.5 %."""
    from hydroleg.ssp.experiments.common import simulate, nrmse_pct
    from hydroleg.ssp.experiments.leg_accuracy import plain_overrides, tlm_overrides
    ref = simulate_monolithic(0.3, system="leg-support-pid")
    r = simulate("leg-support-pid", tlm_overrides(2.5e-4), 0.3, 2.5e-4, "gauss-seidel").result
    idx = np.searchsorted(r.time, ref["time"] - 1e-9)
    e = max(nrmse_pct(np.asarray(r[q])[idx], ref[q]) for q in ("leg.q_hip", "leg.q_knee", "cyl_hip.F_hydraulic"))
    assert e < 1.0, e
    r = simulate("leg-support-pid", plain_overrides(), 0.3, 1e-5, "gauss-seidel").result
    idx = np.searchsorted(r.time, ref["time"] - 1e-9)
    e = max(nrmse_pct(np.asarray(r[q])[idx], ref[q]) for q in ("leg.q_hip", "leg.q_knee", "cyl_hip.F_hydraulic"))
    assert e < 0.05, e
