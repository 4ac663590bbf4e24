"""LQR: the design (ssp/tools/design_lqr.py) against its table and its specs, its
linear model against the plant FMUs, and the FMU's sampled control law against numpy."""
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import fmpy
import numpy as np
import pytest
from lxml import etree
from scipy.integrate import solve_ivp

from helpers import ROOT, table_defaults
from tolerances import REL_FORMULA, assert_normwise
from hydroleg.ssp.reader import read_ssv

FMI_ERROR = 3
LQR_DIR = ROOT / "components" / "lqr"
P = table_defaults("LQR")


from hydroleg.ssp.tools import design_lqr as D  # noqa: E402


@pytest.fixture(scope="module")
def design():
    return D.design()


def _table_gains(p=P):
    Ks = np.array([[p[f"Ks_{i}_{j}"] for j in range(1, 7)] for i in (1, 2)])
    Ki = np.array([[p[f"Ki_{i}_{j}"] for j in (1, 2)] for i in (1, 2)])
    return Ks, Ki


# ---- the design ---------------------------------------------------------------
def test_design_reproduces_the_table_defaults_the_json_and_the_full_state_set(design):
    """The stored gains (table defaults, lqr_design.json, lqr_full_state.ssv) are what the script
    computes now. The gains come from LAPACK's Riccati solver: compared normwise (tolerances.py),
    because their small cross terms change in the 8th digit between numpy/scipy builds."""
    K = np.array(design["K"])
    Ks, Ki = _table_gains()
    assert_normwise(np.hstack([Ks, Ki]), K, what="table defaults vs design K")
    F_hold = design["operating_point"]["F_hold"]
    assert [P["F_ref_hip"], P["F_ref_knee"]] == pytest.approx(F_hold, rel=REL_FORMULA)
    assert P["Ts"] == D.Ts and P["u_max"] == D.U_MAX
    stored = json.loads((LQR_DIR / "lqr_design.json").read_text())
    for key in ("A", "B", "K", "closed_loop_poles"):
        assert_normwise(np.array(stored[key]), np.array(design[key]), what=key)
    for key in ("A", "B", "Q", "R", "K"):
        assert_normwise(np.array(stored["design_model"][key]), np.array(design["design_model"][key]),
                        what=f"design_model.{key}")
    for key in ("Q", "R", "K"):
        assert_normwise(np.array(stored["full_state"][key]), np.array(design["full_state"][key]),
                        what=f"full_state.{key}")
    for key in ("pole_radius_max", "gain_margin", "least_damped_oscillatory_pole"):
        np.testing.assert_allclose(stored["full_loop"][key], design["full_loop"][key], rtol=1e-6)
    assert stored["operating_point"]["q_deg"] == pytest.approx([30.0, -60.0])
    # lqr_full_state.ssv holds the full-state design in the script's format, and the FMU takes it
    path = LQR_DIR / "lqr_full_state.ssv"
    schema = etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "ssp" / "schema" /
                                             "SystemStructureParameterValues.xsd")))
    assert schema.validate(etree.parse(str(path))), schema.error_log
    values = read_ssv(path)
    K_file = np.hstack(_table_gains(values))
    assert path.read_text() == D.full_state_ssv(K_file.tolist())     # written by the script, bit for bit
    assert_normwise(K_file, np.array(design["full_state"]["K"]), what="lqr_full_state.ssv vs design")


def test_design_is_the_lqr_optimum(design):
    """K = R^-1 B' P with P the stabilising solution of the Riccati equation (eq. 6), for the slow
    design (the FMU's gains: no dq, no F gain) and for the full-state design."""
    from scipy.linalg import solve_continuous_are
    dm = design["design_model"]
    Aa, Ba, Q, R = (np.array(dm[k]) for k in ("A_aug", "B_aug", "Q", "R"))
    Kd = np.linalg.solve(R, Ba.T @ solve_continuous_are(Aa, Ba, Q, R))
    np.testing.assert_allclose(Kd, np.array(dm["K"]), rtol=1e-6, atol=1e-12)
    K = np.array(design["K"])
    np.testing.assert_array_equal(K[:, 2:6], 0.0)
    np.testing.assert_allclose(K[:, [0, 1, 6, 7]], Kd, rtol=0, atol=0)
    fs = design["full_state"]
    Aa, Ba, Q, R = (np.array(fs[k]) for k in ("A_aug", "B_aug", "Q", "R"))
    np.testing.assert_allclose(np.linalg.solve(R, Ba.T @ solve_continuous_are(Aa, Ba, Q, R)), np.array(fs["K"]),
                               rtol=1e-6, atol=1e-12)


def test_slow_model_is_the_velocity_source_limit_of_the_reduced_model(design):
    """The design model: under a constant command the 6-state reduced model's joints settle to the
    constant speed B_s u (a velocity source, Ku u = Kv r dq), checked by integrating the reduced model."""
    A, B = np.array(design["A"]), np.array(design["B"])
    Bs = np.array(design["design_model"]["B"])
    np.testing.assert_allclose(np.array(design["design_model"]["A"]), 0.0, atol=1e-9)
    parts, lever = design["model_parts"], design["operating_point"]["lever"]
    np.testing.assert_allclose(np.diag(Bs), np.array(parts["Ku"]) / (np.array(parts["Kv"]) * np.array(lever)),
                               rtol=1e-9)
    assert abs(Bs[0, 1]) < 1e-9 * Bs[0, 0] and abs(Bs[1, 0]) < 1e-9 * Bs[1, 1]
    u = np.array([0.1, -0.05])
    sol = solve_ivp(lambda t, x: A @ x + B @ u, (0.0, 4.0), np.zeros(6), method="LSODA",
                    rtol=1e-10, atol=1e-12, dense_output=True)
    t = np.linspace(3.0, 4.0, 20001)       # the hydraulic modes (decay 2 and 34 1/s) have died out
    dq = sol.sol(t)[2:4].mean(axis=1)
    np.testing.assert_allclose(dq, Bs @ u, rtol=2e-3)


def test_weight_rule_picks_the_largest_weight_that_meets_the_specs_on_the_check_model(design):
    dm = design["design_model"]
    scan = dm["weight_scan"]
    chosen = dm["Q"][0][0]
    assert [r["Q_q"] for r in scan] == pytest.approx([1.0 / e ** 2 for e in D.E_Q_LADDER])
    meets = [r for r in scan if r["meets"]]
    assert chosen == pytest.approx(max(r["Q_q"] for r in meets))
    heavier = [r for r in scan if r["Q_q"] > chosen]
    assert heavier and not any(r["meets"] for r in heavier)        # the ladder goes past the limit
    assert any(max(r["overshoot"]) > 10.0 for r in heavier)          # what the next weight breaks
    assert dm["Q"][2][2] == D.Q_Z_SLOW


def test_design_model_loop_meets_the_specs_and_the_reduced_model_loop_needs_the_lags(design):
    """The slow design's own loop is stable and meets the specs; on the continuous 6-state reduced
    model (no valve lag, no filter, no sampling) the same gains are unstable: the position gain
    exceeds Merritt's limit 2 zeta_h omega_h of the barely damped hip mode; the check model (next
    test) is the loop that runs."""
    import control
    dm = design["design_model"]
    Aa, Ba, Kd = (np.array(dm[k]) for k in ("A_aug", "B_aug", "K"))
    Bs = Ba[:2]
    E = np.vstack([np.zeros((2, 2)), -np.eye(2)])
    Acl = Aa - Ba @ Kd
    sys_cl = control.ss(Acl, Ba @ Kd[:, :2] + E, np.hstack([np.eye(2), np.zeros((2, 2))]), np.zeros((2, 2)))
    assert np.all(np.linalg.eigvals(Acl).real < 0)
    for joint, s in D.step_specs(sys_cl, t_end=40.0).items():
        assert s["rise_80"] <= 0.3 and s["settling_5"] <= 0.5 and s["overshoot"] <= 10.0, (joint, s)
    poles = np.array([complex(*p) for p in design["closed_loop_poles"]])
    assert poles.real.max() > 0
    ol = np.array([complex(*p) for p in design["open_loop_poles"]])
    hip = ol[np.argmin(np.abs(np.abs(ol.imag) - 184.0))]
    assert Kd[0, 0] * Bs[0, 0] > 2.0 * -hip.real      # 2 zeta omega = -2 Re(pole)


def test_full_sampled_loop_with_valve_and_filter_is_stable_and_meets_the_specs(design):
    """The loop as leg-position-lqr runs it: valve dynamics (solenoid, first stage, spool), the
    30 Hz Butterworth on q and its difference quotient for dq, Ts = 1 ms, co-simulation latencies."""
    fl = design["full_loop"]
    assert fl["pole_radius_max"] < 1.0
    assert fl["gain_margin"] >= D.GAIN_MARGIN_MIN     # 6 dB
    sigma, omega = fl["least_damped_oscillatory_pole"]
    assert sigma < 0.0 and 150.0 < omega < 250.0     # the hip's hydraulic mode, damped
    for joint, s in fl["step_specs"].items():
        assert s["rise_80"] <= 0.3 and s["settling_5"] <= 0.5 and s["overshoot"] <= 10.0, (joint, s)
        assert s["y_end"] == pytest.approx(1.0, abs=0.01) and s["coupling_peak"] < 0.02
    # not conditionally stable: every smaller gain is stable too
    par = D.parameters()
    A, B, parts = D.linear_model(par)
    K = np.array(design["K"])
    for c in (0.05, 0.2, 0.5, 0.8):
        assert max(abs(np.linalg.eigvals(D.full_loop(c * K, par, A, B, parts)[0]))) < 1.0, c


def test_full_state_design_is_stable_and_meets_the_specs(design):
    """The full-state design (lqr_full_state.ssv): its velocity and force gains, small as they are,
    cut the check model's gain margin to about 1.6; heavier weights are unstable there."""
    fs = design["full_state"]
    poles = np.array([complex(*p) for p in fs["lqr_poles"]])
    assert np.all(poles.real < 0)
    A, B, K = np.array(design["A"]), np.array(design["B"]), np.array(fs["K"])
    cl_poles = np.linalg.eigvals(D.closed_loop(A, B, K).A)      # the tracking loop has the same poles
    np.testing.assert_allclose(np.sort_complex(cl_poles), np.sort_complex(poles), rtol=1e-6)
    assert fs["sampled_closed_loop_pole_radius_max"] < 1.0      # sampled at Ts = 1 ms too
    for joint, s in fs["step_specs"].items():
        assert s["rise_80"] <= 0.3 and s["settling_5"] <= 0.5 and s["overshoot"] <= 10.0, (joint, s)
        assert s["final"] == pytest.approx(1.0, abs=1e-3)          # the integrators remove the error
        assert s["coupling_peak"] < 0.02
    fl = fs["full_loop"]
    assert fl["pole_radius_max"] < 1.0 and 1.4 < fl["gain_margin"] < design["full_loop"]["gain_margin"]
    for joint, s in fl["step_specs"].items():
        assert s["rise_80"] <= 0.3 and s["settling_5"] <= 0.5 and s["overshoot"] <= 10.0, (joint, s)
    slow = poles[np.abs(poles) < 100.0]
    assert len(slow) == 4 and np.all(np.abs(slow) < 30.0)
    # the full loop of the old design (Q = diag(8, 8, 0.1, 0.1, 1e-7, 1e-7, 1, 1), poles at -550 +- 887j)
    # is unstable: the check model sees what the reduced model does not
    par = D.parameters()
    A, B, parts = D.linear_model(par)
    import control
    Aa, Ba = D.augment(A, B)
    K_old = np.asarray(control.lqr(Aa, Ba, np.diag([8, 8, 0.1, 0.1, 1e-7, 1e-7, 1, 1]), np.eye(2))[0])
    assert max(abs(np.linalg.eigvals(D.full_loop(K_old, par, A, B, parts)[0]))) > 1.0
    assert max(abs(D.sampled_poles(A, B, K_old))) < 1.0


def test_cosimulated_step_meets_the_paper_specs():
    """leg-position-lqr (nonlinear plant FMUs, dead band compensated 1.0 / 1.1 V), the table gains:
    +20 deg hip / -20 deg knee at 0.1 s from (30, -60) deg, 1.5 s at 0.25 ms (Jacobi)."""
    from hydroleg.ssp.experiments.common import simulate
    from hydroleg.ssp.experiments.leg import step_specs
    r = simulate("leg-position-lqr", {}, 1.5, 2.5e-4, "jacobi").result
    for j in ("hip", "knee"):
        ref = r[f"ref_{j}.y"]
        s = step_specs(r.time, r[f"leg.q_{j}"], 0.1, ref[0], ref[-1])
        assert s["rise_time_s"] <= 0.3 and s["settling_time_s"] <= 0.5 and s["overshoot_pct"] <= 10.0, (j, s)
        assert abs(r[f"leg.q_{j}"][-1] - ref[-1]) < math.radians(0.5), j
        assert np.max(np.abs(r[f"lqr.u_{j}"])) < P["u_max"]          # not saturated: the linear regime


def test_operating_point_is_an_equilibrium(design):
    par = D.parameters()
    op = design["operating_point"]
    s = np.array([op["q_hip"], op["q_knee"], 0.0, 0.0])
    assert np.max(np.abs(D.leg_rhs(par["leg"], s, op["F_hold"]))) < 1e-12
    Ap, alpha = op["Ap"], op["alpha"]
    F = Ap * np.array(op["pA"]) - alpha * Ap * np.array(op["pB"])
    np.testing.assert_allclose(F, op["F_hold"], rtol=1e-9)


# ---- the linear model against the plant FMUs ---------------------------------------
@pytest.mark.parametrize("q", [(math.radians(30), math.radians(-60)), (1.1, -0.35)])
def test_python_leg_model_equals_LegMechanics(raw_fmu, q):
    leg = D.parameters()["leg"]
    f = raw_fmu("LegMechanics", {"q_hip_start": q[0], "q_knee_start": q[1]}, instance=f"leg{q[0]}")
    np.testing.assert_allclose(f.get("tau_gravity_hip", "tau_gravity_knee"), D.gravity(leg, q), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(f.get("lever_hip", "lever_knee"), [D.lever(leg, i, q[i]) for i in range(2)], rtol=1e-12)
    np.testing.assert_allclose(f.get("x_hip", "x_knee"), [D.piston_position(leg, i, q[i]) for i in range(2)], rtol=1e-12)
    # B(q), C(q, dq) and the damping: 20 ms of motion under forces that do not hold the pose,
    # against the Python model integrated by scipy
    F = np.array([150.0, -60.0])
    assert f.set("F_hip", F[0]) == 0 and f.set("F_knee", F[1]) == 0
    h, s0 = 2e-3, [q[0], q[1], 0.0, 0.0]
    ref = solve_ivp(lambda t, s: D.leg_rhs(leg, s, F), (0, 10 * h), s0, t_eval=h * np.arange(1, 11),
                    rtol=1e-12, atol=1e-14).y.T
    got = []
    for _ in range(10):
        assert f.step(h) == 0
        got.append(f.get("q_hip", "q_knee", "dq_hip", "dq_knee"))
    got = np.array(got)
    assert np.max(np.abs(got[:, 2:] - ref[:, 2:])) < 1e-6 * np.max(np.abs(ref[:, 2:]))
    assert np.max(np.abs(got[:, :2] - ref[:, :2])) < 1e-6 * np.max(np.abs(ref[:, :2] - np.array(q)))
    assert np.max(np.abs(ref[:, 2:])) > 1.0           # it moved


def test_force_rate_gains_equal_the_cylinder_and_valve_fmus(raw_fmu, design):
    """dF/dt = Ku u - Kv v of the linear model, measured on AsymmetricCylinder and ServoValve."""
    op, parts = design["operating_point"], design["model_parts"]
    i = 0                                          # hip
    pA, pB, x = op["pA"][i], op["pB"][i], op["x_piston"][i]
    # valve flows at 1 V, dead band compensated (overlaps 0), spool settled
    ssv = read_ssv(D.VALVE_SSV)
    valve = raw_fmu("ServoValve", {**ssv, "overlap_pos": 0.0, "overlap_neg": 0.0}, instance="valve")
    valve.run({"u": 1.0, "pA": pA, "pB": pB}, 0.3, 1e-3)
    qA, qB = valve.get("qA", "qB")
    assert qA == pytest.approx(parts["KqA"][i] * parts["k_x"], rel=1e-6)
    assert qB == pytest.approx(-parts["KqB"][i] * parts["k_x"], rel=1e-6)
    # cylinder: force rate for these flows, and for a piston velocity
    h = 1e-6
    for flows, v, expect in [((qA, qB), 0.0, parts["Ku"][i]), ((0.0, 0.0), 1e-3, -parts["Kv"][i] * 1e-3)]:
        cyl = raw_fmu("AsymmetricCylinder", {"pA_start": pA, "pB_start": pB, "C_leak": 0.0, "solver_rtol": 1e-10},
                      instance=f"cyl{v}")
        cyl.set("x_piston", x)
        F0 = cyl.get("F_hydraulic")
        assert F0 == pytest.approx(op["F_hold"][i], rel=1e-9)
        cyl.run({"qA": flows[0], "qB": flows[1], "x_piston": x, "v_piston": v}, h, h)
        assert (cyl.get("F_hydraulic") - F0) / h == pytest.approx(expect, rel=1e-4)


# ---- the FMU's control law ------------------------------------------------------
INPUTS = ["q_ref_hip", "q_ref_knee", "q_hip", "q_knee", "dq_hip", "dq_knee", "F_hip", "F_knee"]


def numpy_law(U, Ks, Ki, F_ref, Ts, u_max, anti_windup=True):
    """u_k = clamp(-Ks (X_k - X_ref,k) - Ki z_k), z_{k+1} = z_k + Ts (q_k - q_ref,k) unless frozen."""
    z = np.zeros(2)
    out, zs = [], []
    for row in U:
        qr, q, dq, F = row[0:2], row[2:4], row[4:6], row[6:8]
        e = q - qr
        v = -Ks @ np.concatenate([e, dq, F - F_ref]) - Ki @ z
        out.append(np.clip(v, -u_max, u_max))
        for j in range(2):
            push = -Ki[:, j] * e[j]
            freeze = anti_windup and np.any(((v > u_max) & (push > 0)) | ((v < -u_max) & (push < 0)))
            if not freeze:
                z[j] += Ts * e[j]
        zs.append(z.copy())
    return np.array(out), np.array(zs)


def _drive(fmu, U, h, record=("u_hip", "u_knee", "z_hip", "z_knee")):
    rows = []
    for row in U:
        for name, val in zip(INPUTS, row):
            assert fmu.set(name, val) == 0
        assert fmu.step(h) == 0, fmu.log
        rows.append(fmu.get(*record))
    return np.array(rows)


def _random_inputs(n, seed):
    rng = np.random.default_rng(seed)
    scale = np.array([3.0, 3.0, 3.0, 3.0, 10.0, 10.0, 2000.0, 2000.0])
    return np.cumsum(rng.normal(0, 0.05, (n, 8)), axis=0) * scale + rng.normal(0, 0.02, (n, 8)) * scale


def test_fmu_equals_the_control_law_at_1_ms(raw_fmu):
    Ks, Ki = _table_gains()
    F_ref = np.array([P["F_ref_hip"], P["F_ref_knee"]])
    U = _random_inputs(600, 3)
    f = raw_fmu("LQR")
    got = _drive(f, U, 1e-3)
    u, z = numpy_law(U, Ks, Ki, F_ref, 1e-3, P["u_max"])
    assert np.any(np.abs(u) == P["u_max"]) and np.any(np.abs(u) < 0.5 * P["u_max"])   # both regimes visited
    np.testing.assert_allclose(got[:, :2], u, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got[:, 2:], z, rtol=1e-12, atol=1e-15)


def test_fmu_samples_every_Ts_and_holds_between(raw_fmu):
    """Communication step 0.25 ms, Ts = 1 ms: inputs are sampled at t = k Ts only, output held."""
    Ks, Ki = _table_gains()
    F_ref = np.array([P["F_ref_hip"], P["F_ref_knee"]])
    U = _random_inputs(400, 11)
    f = raw_fmu("LQR", {"u_max": 1e6})
    got = _drive(f, U, 2.5e-4)
    u, _ = numpy_law(U[::4], Ks, Ki, F_ref, 1e-3, 1e6)
    held = got[:, :2].reshape(100, 4, 2)
    assert np.all(held == held[:, :1, :])
    np.testing.assert_allclose(held[:, 0, :], u, rtol=1e-12, atol=1e-12)


def test_parameters_set_the_gains(raw_fmu):
    rng = np.random.default_rng(5)
    Ks, Ki = rng.normal(0, 1, (2, 6)), rng.normal(0, 1, (2, 2))
    pars = {f"Ks_{i + 1}_{j + 1}": Ks[i, j] for i in range(2) for j in range(6)}
    pars.update({f"Ki_{i + 1}_{j + 1}": Ki[i, j] for i in range(2) for j in range(2)})
    pars.update(F_ref_hip=10.0, F_ref_knee=-5.0, Ts=2e-3, u_max=1e6)
    U = _random_inputs(200, 8)
    got = _drive(raw_fmu("LQR", pars), U, 2e-3)
    u, z = numpy_law(U, Ks, Ki, np.array([10.0, -5.0]), 2e-3, 1e6)
    np.testing.assert_allclose(got[:, :2], u, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got[:, 2:], z, rtol=1e-12, atol=1e-15)


def test_saturation_and_anti_windup(raw_fmu):
    a = raw_fmu("LQR", {"anti_windup": True}, instance="aw")
    b = raw_fmu("LQR", {"anti_windup": False}, instance="naw")
    F = [P["F_ref_hip"], P["F_ref_knee"]]
    big = np.tile([10.0, 0.0, 0.0, 0.0, 0.0, 0.0, *F], (3000, 1))   # 10 rad of hip error: u_hip saturates
    back = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *F], (300, 1))    # error gone
    ra, rb = _drive(a, big, 1e-3), _drive(b, big, 1e-3)
    assert np.all(ra[:, 0] == P["u_max"]) and np.all(rb[:, 0] == P["u_max"])
    assert np.all(ra[:, 2] == 0.0)                                  # z_hip frozen from the first sample
    assert rb[-1, 2] == pytest.approx(-10.0 * 1e-3 * 3000, rel=1e-12)  # wound up
    assert -P["Ki_1_1"] * rb[-1, 2] > P["u_max"]                    # far enough to hold u_hip saturated
    assert np.all(ra[:, 3] == 0.0)                                  # no knee error: z_knee untouched
    ra2, rb2 = _drive(a, back, 1e-3), _drive(b, back, 1e-3)
    assert np.all(np.abs(ra2[:, 0]) < 1e-9)                        # leaves saturation at once
    assert np.all(rb2[:, 0] == P["u_max"])                         # the wound-up integrator holds it


def test_anti_windup_keeps_integrating_what_pulls_back(raw_fmu):
    """Saturated high with an error whose integration lowers the output: z keeps integrating."""
    f = raw_fmu("LQR", {"Ks_1_3": 100.0})
    F = [P["F_ref_hip"], P["F_ref_knee"]]
    U = np.tile([0.0, 0.0, 0.5, 0.0, -1.0, 0.0, *F], (50, 1))      # v_hip = -Ks_1_1 * 0.5 + 100 = 99 V
    r = _drive(f, U, 1e-3)
    assert np.all(r[:, 0] == P["u_max"])
    assert r[-1, 2] == pytest.approx(0.5 * 1e-3 * 50, rel=1e-12)


# ---- bad input -------------------------------------------------------------------
@pytest.mark.parametrize("inp", ["q_ref_knee", "q_hip", "dq_knee", "F_hip"])
def test_non_finite_input_is_fmi2Error_naming_the_input(raw_fmu, inp):
    f = raw_fmu("LQR")
    assert f.step(1e-3) == 0
    assert f.set(inp, math.nan) == 0
    assert f.step(1e-3) == FMI_ERROR
    msg = [m for s, m in f.log if s == FMI_ERROR][-1]
    assert f"input {inp}" in msg and "not finite" in msg


@pytest.mark.parametrize("name,value,rng", [("Ts", 0.0, "[1e-09, 1]"), ("Ts", -1e-3, "[1e-09, 1]"),
                                            ("u_max", 0.0, "(0, inf)"), ("Ki_2_1", math.nan, "(-inf, inf)")])
def test_bad_parameter_is_fmi2Error_naming_it(raw_fmu, name, value, rng):
    f = raw_fmu("LQR", init=False)
    assert f.set(name, value) == FMI_ERROR
    msgs = [m for s, m in f.log if s == FMI_ERROR]
    assert msgs and name in msgs[-1] and rng in msgs[-1], f.log
    assert f.inst.exit_initialization_mode() == FMI_ERROR
    assert f.step(1e-3) == FMI_ERROR


# ---- the paper's set -------------------------------------------------------------
def test_paper_eq8_parameter_set(raw_fmu):
    path = LQR_DIR / "lqr_paper_eq8.ssv"
    schema = etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "ssp" / "schema" /
                                             "SystemStructureParameterValues.xsd")))
    assert schema.validate(etree.parse(str(path))), schema.error_log
    root = ET.parse(path).getroot()
    assert root.get("name") == "paper-eq8"
    values = read_ssv(path)
    Ks, Ki = _table_gains(values)
    np.testing.assert_allclose(Ks, D.PAPER_KS, rtol=1e-12, atol=0)
    np.testing.assert_allclose(Ki, D.PAPER_KI, rtol=1e-12, atol=0)
    f = raw_fmu("LQR", values)
    assert f.status == 0 and f.step(1e-3) == 0
