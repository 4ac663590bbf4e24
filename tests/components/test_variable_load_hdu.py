"""VariableLoadHDU through FMI: conservation laws, load law, independent solutions, state."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import table_defaults
from hydroleg.ssp.references.hdu import PythonHDU

P = table_defaults("VariableLoadHDU")
OUT = ("F_out", "x_piston", "v_piston", "p1", "p2", "Q1", "Q2", "xv", "K_load", "B_load")


def volumes(x):
    V1 = P["Vg1"] + P["Ap"] * (P["L0"] + x)
    V2 = P["Vg2"] + P["Ap"] * (P["L"] - P["L0"] - x)
    return V1, V2


def test_chamber_mass_balance_while_moving(raw_fmu):
    """int V/beta dp = int (Q - Ap v - leakage) dt, chamber by chamber (trapezoid, 5 us samples)."""
    hdu = raw_fmu("VariableLoadHDU", {"variable_load": True})
    h = 5e-6
    rows = [[0.0] + hdu.get(*OUT)]
    for k in range(4000):
        hdu.set("u", 1.5 * math.sin(2 * math.pi * 40 * k * h))
        assert hdu.step(h) == 0
        rows.append([hdu.t] + hdu.get(*OUT))
    r = np.array(rows)
    t, x, v, p1, p2, Q1, Q2 = r[:, 0], r[:, 2], r[:, 3], r[:, 4], r[:, 5], r[:, 6], r[:, 7]
    V1, V2 = volumes(x)
    qi = P["Cip"] * (p1 - p2)
    lhs1 = np.trapezoid(V1 / P["beta_e"], p1)
    rhs1 = np.trapezoid(Q1 - P["Ap"] * v - qi, t)
    lhs2 = np.trapezoid(V2 / P["beta_e"], p2)
    rhs2 = np.trapezoid(P["Ap"] * v + qi - Q2, t)
    swept = np.trapezoid(np.abs(Q1), t)
    assert abs(lhs1 - rhs1) < 2e-3 * swept
    assert abs(lhs2 - rhs2) < 2e-3 * swept
    assert np.ptp(x) > 1e-4  # the piston really moved


def _push_then_close(hdu, h=1e-4):
    hdu.run({"u": 1.0}, 0.03, h)
    hdu.run({"u": 0.0}, 0.05, h)          # spool back to centre
    return hdu.run({}, 0.1, h, record=OUT)


def test_closed_valve_holds_the_chambers_without_leakage(raw_fmu):
    hdu = raw_fmu("VariableLoadHDU", {"variable_load": False, "K0": 1e7, "Bp0": 1e3, "Cip": 0.0})
    r = _push_then_close(hdu)
    F, Q1, Q2 = r[:, 1], r[:, 6], r[:, 7]
    assert F[0] > 500.0                          # it holds a real force
    assert np.max(np.abs(Q1)) < 1e-12 and np.max(np.abs(Q2)) < 1e-12
    assert np.ptp(F) < 1e-6 * F[0]               # and keeps it


def test_closed_valve_loses_pressure_only_through_leakage(raw_fmu):
    hdu = raw_fmu("VariableLoadHDU", {"variable_load": False, "K0": 1e7, "Bp0": 1e3})
    r = _push_then_close(hdu)
    t, F, x, p1, p2, Q1 = r[:, 0], r[:, 1], r[:, 2], r[:, 4], r[:, 5], r[:, 6]
    leak_flow = P["Cip"] * (p1[0] - p2[0])
    assert leak_flow > 1e-7
    assert np.max(np.abs(Q1)) < 1e-3 * leak_flow                 # valve closed: flow far below leakage
    assert F[-1] < F[0]                                            # the load relaxes ...
    V1, _ = volumes(x)
    leak = np.trapezoid(P["Cip"] * (p1 - p2), t)                   # ... by the internal leakage only
    stored = np.trapezoid(V1 / P["beta_e"], p1) + P["Ap"] * (x[-1] - x[0])
    assert stored == pytest.approx(-leak, rel=2e-3)


def test_load_law_outputs(raw_fmu):
    hdu = raw_fmu("VariableLoadHDU", {"variable_load": True})
    r = hdu.run({"u": 0.8}, 0.02, 1e-3, record=OUT)
    x, v, F, K, B = r[:, 2], r[:, 3], r[:, 1], r[:, 9], r[:, 10]
    assert K == pytest.approx(P["K0"] + P["M"] * np.abs(x) ** 3, rel=1e-12)
    assert B == pytest.approx(P["Bp0"] + P["N"] * x ** 2, rel=1e-12)
    assert F == pytest.approx(K * x + B * v, rel=1e-12)
    const = raw_fmu("VariableLoadHDU", {"variable_load": False}, instance="c")
    rc = const.run({"u": 0.8}, 0.02, 1e-3, record=OUT)
    assert np.all(rc[:, 9] == P["K0"]) and np.all(rc[:, 10] == P["Bp0"])


def test_calculated_parameters(raw_fmu):
    hdu = raw_fmu("VariableLoadHDU")
    V1, V2 = volumes(0.0)
    wh = math.sqrt(P["beta_e"] * P["Ap"] ** 2 * (1 / V1 + 1 / V2) / P["m_t"])
    assert hdu.get("omega_h", "CdW") == pytest.approx([wh, P["Kd"] * math.sqrt(P["rho"] / 2)], rel=1e-12)
    assert 3000 < wh < 6000  # the fast hydraulic mode the integrator must handle


def _command(k, h):
    return 1.2 * math.sin(2 * math.pi * 8 * k * h) + 0.3


def _fmu_forces(raw_fmu, n, h, **params):
    hdu = raw_fmu("VariableLoadHDU", {"variable_load": True, **params})
    F, steps = [], 0.0
    for k in range(n):
        hdu.set("u", _command(k, h))
        assert hdu.step(h) == 0
        F.append(hdu.get("F_out"))
    return np.array(F), hdu.get("solver_steps")


def test_c_core_matches_python_port_and_stiff_reference(raw_fmu):
    """Same equations three ways: C core via FMI under both of its schemes (explicit BS23,
    the Rosenbrock-W default), the Python port (BS23), scipy Radau (tight tolerance)."""
    h, n = 1e-3, 60
    F_bs23, steps_bs23 = _fmu_forces(raw_fmu, n, h, solver_stiff=False, solver_h_max=5e-5)
    F_rosw, steps_rosw = _fmu_forces(raw_fmu, n, h)
    py = PythonHDU({**P, "variable_load": 1.0, "solver_h_max": 5e-5})
    F_py = np.array([py.step(k * h, h, _command(k, h)) for k in range(n)])
    ref = PythonHDU({**P, "variable_load": 1.0})
    x = ref.x.copy()
    F_rad = []
    for k in range(n):
        ref.u = _command(k, h)
        sol = solve_ivp(ref.rhs, (k * h, (k + 1) * h), x, method="Radau", rtol=1e-10,
                        atol=np.array(ref.ode.atol) * 1e-3)
        x = sol.y[:, -1]
        K, B = ref._load(x[5])
        F_rad.append(K * x[5] + B * x[6])
    F_rad = np.array(F_rad)
    scale = np.max(np.abs(F_rad))
    assert scale > 500
    assert np.max(np.abs(F_bs23 - F_py)) < 1e-4 * scale
    assert np.max(np.abs(F_bs23 - F_rad)) < 1e-3 * scale
    assert np.max(np.abs(F_rosw - F_rad)) < 1e-3 * scale
    # the explicit scheme sits at its stability limit / h_max; the L-stable one does not
    assert steps_bs23 >= 20 * n and steps_rosw < 5 * n


def test_fmu_state_restores_the_full_core_state(raw_fmu):
    hdu = raw_fmu("VariableLoadHDU")
    f = hdu.inst
    hdu.run({"u": 0.7}, 0.03, 1e-3)
    import ctypes
    state = ctypes.c_void_p()
    assert f.get_state(state) == 0
    t0 = hdu.t
    first = hdu.run({"u": -0.4}, 0.02, 1e-3, record=OUT)
    assert f.set_state(state) == 0
    hdu.t = t0
    hdu.set("u", -0.4)
    second = hdu.run({}, 0.02, 1e-3, record=OUT)
    assert np.array_equal(first, second)  # bitwise: integrator memory is part of the state
    # serialised state round trip
    st, blob = f.serialize_state(state)
    assert st == 0 and blob
    state2 = ctypes.c_void_p()
    assert f.deserialize_state(blob, state2) == 0
    assert f.set_state(state2) == 0
    hdu.t = t0
    hdu.set("u", -0.4)
    third = hdu.run({}, 0.02, 1e-3, record=OUT)
    assert np.array_equal(first, third)
    f.free_state(state)
    f.free_state(state2)


def test_step_series_equals_single_steps():
    """The batch entry point of the C API (used by C drivers and the benchmark) is the same stepping."""
    from hydroleg.fmus.ccompile import load_core
    cores = [load_core("VariableLoadHDU")[0] for _ in range(2)]
    u = np.array([[_command(k, 1e-3)] for k in range(50)])
    for k in range(50):
        cores[0].u[0] = u[k, 0]
        assert cores[0].step(k * 1e-3, 1e-3) == 0
    assert cores[1].step_series(0.0, 1e-3, u) == 0
    assert list(cores[0].y) == list(cores[1].y)
    assert cores[0].get_state() == cores[1].get_state()


# ---------------------------------------------------------------- emulated rig
EMU_OUT = ("F_out", "x_piston", "v_piston", "x_sim", "x_F_ref", "p1_sim", "p2_sim", "u_sim", "p1", "p2")


def _emulated_push_and_hold(raw_fmu, variable, h=1e-4, **params):
    """Tested HDU pushes (u = 0.2 V for 20 ms), then its valve closes and the rig settles
    (no internal leakage, so that the closed tested HDU holds its force)."""
    hdu = raw_fmu("VariableLoadHDU", {"emulated_load": True, "variable_load": variable, "Cip": 0.0, **params})
    hdu.run({"u": 0.2}, 0.02, h)
    hdu.run({"u": 0.0}, 0.6, h)
    return hdu.run({}, 0.1, h, record=EMU_OUT)


@pytest.mark.parametrize("variable", [True, False])
def test_emulated_rig_settles_on_the_static_root_of_eq6(raw_fmu, variable):
    """dx_F/dt = 0 in eq. 6: the sensor force equals K(x_F) x_F, and the loading
    piston holds x_F (position loop) with the tested piston one sensor deflection ahead."""
    r = _emulated_push_and_hold(raw_fmu, variable)
    F, x, xs, xF = r[-1, 1], r[-1, 2], r[-1, 4], r[-1, 5]
    assert F > 200.0                                       # a real load is held
    K = P["K0"] + (P["M"] * abs(xF) ** 3 if variable else 0.0)
    assert K * xF == pytest.approx(F, rel=2e-3)
    if variable:   # the root of K0 x + M x^4 = F, found independently
        from hydroleg.ssp.experiments.hdu import static_displacement
        assert xF == pytest.approx(static_displacement(F), rel=2e-3)
    assert abs(xs - xF) < 0.02 * xF                        # position loop tracks x_F
    assert (x - xs) * 1e8 == pytest.approx(F, rel=1e-3)    # sensor law, k_sensor = 1e8 N/m, at rest
    assert np.ptp(r[:, 1]) < 5e-3 * F                      # and holds still: no limit cycle
    # the loading HDU carries the force with its own chamber pressures
    assert P["Ap"] * (r[-1, 6] - r[-1, 7]) == pytest.approx(F, rel=0.02)


def _drive_force(raw_fmu, params, f=3.0, a=0.3, h=1e-4, n=3000):
    """F_out under the valve command 0.1 + a sin(2 pi f t) V."""
    hdu = raw_fmu("VariableLoadHDU", params)
    out = []
    for k in range(n):
        hdu.set("u", a * math.sin(2 * math.pi * f * k * h) + 0.1)
        assert hdu.step(h) == 0
        out.append(hdu.get("F_out"))
    return np.array(out)


def test_emulated_rig_reproduces_the_ideal_impedance_dynamically(raw_fmu):
    """The same valve command history against the ideal load and against the
    emulated rig: forces agree to a few percent of their range (the emulation's
    purpose), and the ideal mode is unaffected by the rig's parameters."""
    ideal = _drive_force(raw_fmu, {"variable_load": True})
    emu = _drive_force(raw_fmu, {"variable_load": True, "emulated_load": True})
    ideal_other = _drive_force(raw_fmu, {"variable_load": True, "Kp_sim": 5.0, "K_xs": 1.0, "ps_sim": 3e6})
    assert list(ideal) == list(ideal_other)                # rig parameters unused by the ideal load
    assert np.ptp(ideal) > 500.0
    rms = np.sqrt(np.mean((emu - ideal) ** 2))
    assert rms < 0.05 * np.ptp(ideal), rms / np.ptp(ideal)


def test_emulated_rig_without_velocity_feedforward_is_far_worse(raw_fmu):
    """The documented reason for ff_sim: without it the position-loop lag turns the
    eq.-6 admittance into an apparent mass B / K_v and the rig no longer looks
    like the ideal load near the force loop's crossover (40 Hz command)."""
    ideal = _drive_force(raw_fmu, {"variable_load": True}, f=40.0, a=0.1)
    err = {ff: np.sqrt(np.mean((_drive_force(raw_fmu, {"variable_load": True, "emulated_load": True,
                                                          "ff_sim": ff}, f=40.0, a=0.1) - ideal) ** 2))
           for ff in (0.0, 1.0)}
    assert err[0.0] > 3.0 * err[1.0], err


def test_hdu_solvers_tool_compares_both_schemes(capsys):
    """ssp/tools/hdu_solvers.py (the table in components/common/README.md): the Rosenbrock-W
    default takes far fewer sub-steps than the explicit scheme and both stay close to the
    tight reference."""
    from hydroleg.ssp.tools import hdu_solvers
    assert hdu_solvers.main(["--systems", "hdu-step", "--stop", "0.3"]) == 0
    rows = [r.split("|")[1:-1] for r in capsys.readouterr().out.splitlines()[2:]]
    assert [r[1].split(",")[0].strip() for r in rows] == ["BS23", "ROS34PW2"]
    steps = [float(r[2]) for r in rows]
    assert steps[0] > 10 * steps[1]
    assert all(float(r[4].replace("%", "")) < 0.01 for r in rows)
