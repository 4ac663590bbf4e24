"""VariableLoad through FMI: the mass-spring-damper against its analytic solution, the load law's
static balance, the end-stop warning, and the same piston/load law as VariableLoadHDU's."""
import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from helpers import table_defaults

P = table_defaults("VariableLoad")
OUT = ("x_F", "v_piston", "x_piston", "F_out", "K_load", "B_load", "F_friction", "F_endstop")
LINEAR = {"variable_load": False, "F_coulomb": 0.0, "b_viscous": 0.0}


def analytic(F, K, B, m, t):
    """x(t), v(t) of m x'' + B x' + K x = F from rest (matrix exponential of the linear system)."""
    A = np.array([[0.0, 1.0], [-K / m, -B / m]])
    b = np.array([0.0, F / m])
    x_inf = np.linalg.solve(A, -b)
    return np.array([x_inf + expm(A * tk) @ (-x_inf) for tk in t])


@pytest.mark.parametrize("K0,Bp0", [(1e6, 5e4), (1e6, 200.0)])   # overdamped (paper 002), underdamped
def test_linear_load_follows_the_analytic_step_response(raw_fmu, K0, Bp0):
    load = raw_fmu("VariableLoad", {**LINEAR, "K0": K0, "Bp0": Bp0})
    F = 1000.0
    r = load.run({"F_piston": F}, 0.05, 1e-4, record=OUT)
    exact = analytic(F, K0, Bp0, P["m_t"], r[:, 0])
    scale = F / K0
    assert np.max(np.abs(r[:, 1] - exact[:, 0])) < 1e-5 * scale
    assert np.max(np.abs(r[:, 2] - exact[:, 1])) < 1e-4 * scale * math.sqrt(K0 / P["m_t"])
    assert r[:, 3] == pytest.approx(P["L0"] + r[:, 1], abs=1e-15)        # extension = L0 + x_F
    assert r[:, 4] == pytest.approx(K0 * r[:, 1] + Bp0 * r[:, 2], rel=1e-12, abs=1e-9)


def test_variable_load_settles_where_the_load_law_balances_the_force(raw_fmu):
    load = raw_fmu("VariableLoad", {"variable_load": True})
    F = 1500.0
    r = load.run({"F_piston": F}, 1.0, 1e-3, record=OUT)     # B/K about 0.05 s: settled to 1e-8
    x = brentq(lambda x: (P["K0"] + P["M"] * abs(x) ** 3) * x - F, 0.0, 0.01)
    assert r[-1, 1] == pytest.approx(x, rel=1e-6)
    assert r[-1, 4] == pytest.approx(F, rel=1e-6)                          # the sensor sees the force
    assert r[-1, 5] == pytest.approx(P["K0"] + P["M"] * x ** 3, rel=1e-5)
    assert r[-1, 6] == pytest.approx(P["Bp0"] + P["N"] * x ** 2, rel=1e-5)
    assert x < 0.9 * F / P["K0"]                                           # stiffer than K0: less travel


def test_friction_opposes_the_motion(raw_fmu):
    load = raw_fmu("VariableLoad", {"variable_load": False, "Bp0": 1e3})
    r = load.run({"F_piston": 500.0}, 0.002, 1e-4, record=OUT)
    v, Ff = r[:, 2], r[:, 7]
    assert np.all(np.sign(Ff[v > 1e-3]) == 1.0)
    assert Ff[-1] == pytest.approx(P["F_coulomb"] * math.tanh(v[-1] / P["v_coulomb"]) + P["b_viscous"] * v[-1],
                                   rel=1e-12)


def test_pulled_past_the_retracted_end_warns_once_and_the_stop_pushes_back(raw_fmu):
    load = raw_fmu("VariableLoad", {"variable_load": False, "K0": 0.0, "Bp0": 1e3})
    load.run({"F_piston": -2000.0}, 0.2, 1e-3)
    x_F, F_stop, pos = load.get("x_F", "F_endstop", "x_piston")
    assert pos < 0.0 and F_stop > 1900.0                       # held by the stop, just beyond it
    warnings = [m for s, m in load.log if s == 1]
    assert len(warnings) == 1 and "end stop" in warnings[0] and "[0, 0.05]" in warnings[0]


def test_same_mechanics_as_the_hdu_piston(raw_fmu):
    """With the HDU's own rod force Ap (p1 - p2) fed in at every 1 us step, VariableLoad follows
    VariableLoadHDU's piston: the two cores share hl_load.c; the difference is the zero-order
    hold of the force over 1 us (second order in h, well below 1e-4 of the travel)."""
    hdu = raw_fmu("VariableLoadHDU", {"variable_load": True})
    load = raw_fmu("VariableLoad", {"variable_load": True})
    Ap = table_defaults("VariableLoadHDU")["Ap"]
    h, xs = 1e-6, []
    hdu.set("u", 2.0)
    for _ in range(20000):
        p1, p2 = hdu.get("p1", "p2")
        load.set("F_piston", Ap * (p1 - p2))
        assert hdu.step(h) == 0 and load.step(h) == 0
        xs.append((hdu.get("x_piston"), load.get("x_F"), hdu.get("F_out"), load.get("F_out")))
    a = np.array(xs)
    assert np.ptp(a[:, 0]) > 2e-4                                # it really moved
    assert np.max(np.abs(a[:, 0] - a[:, 1])) < 1e-4 * np.ptp(a[:, 0])
    assert np.max(np.abs(a[:, 2] - a[:, 3])) < 1e-3 * np.ptp(a[:, 2])


def _sine_drive(load, h=1e-4, n=3000):
    for k in range(n):
        load.set("F_piston", 1000.0 + 1000.0 * math.sin(2 * math.pi * 20 * k * h))
        assert load.step(h) in (0, 1)


def test_energy_balance_closes_and_its_terms_are_the_physical_ones(raw_fmu):
    load = raw_fmu("VariableLoad", {"variable_load": True})
    _sine_drive(load)
    E, W_in, W_diss, bal, x, v = load.get("E_total", "W_in", "W_diss", "E_balance", "x_F", "v_piston")
    assert E == pytest.approx(0.5 * P["m_t"] * v * v + 0.5 * P["K0"] * x * x + 0.2 * P["M"] * abs(x) ** 5,
                              rel=1e-12)
    assert bal == pytest.approx(E - W_in + W_diss, abs=1e-15)
    assert W_diss > 0.5 * W_in > 0.0                      # the load damper takes most of the work
    assert abs(bal) < 1e-6 * (abs(W_in) + W_diss)         # 2.8e-7 J of 5 J measured
    assert [m for s, m in load.log if s == 1] == []


def test_energy_balance_that_does_not_close_is_one_fmi2Warning(raw_fmu):
    """The explicit scheme at rtol 0.1 with 10 ms sub-steps on the stiff load: 0.046 J of 5 J."""
    load = raw_fmu("VariableLoad", {"variable_load": True, "solver_rtol": 0.1, "solver_h_max": 0.01,
                                    "solver_stiff": False})
    _sine_drive(load)
    warnings = [m for s, m in load.log if s == 1]
    assert len(warnings) == 1 and "energy balance does not close" in warnings[0] and "solver_rtol = 0.1" in warnings[0]
    assert abs(load.get("E_balance")) > 1e-3 * load.get("W_in")
