"""PID (one joint's position controller) through FMI: against python-control's ZOH
discretisation, the valve dead-band inverse, saturation and anti-windup, bad input."""
import math
import warnings

import control
import numpy as np
import pytest

from helpers import table_defaults

P = table_defaults("PID")
FMI_ERROR = 3
WIDE = {"u_max": 1e9, "u_min": -1e9}


def drive(fmu, q_ref, q_meas, dq_meas, h, out="u_pid"):
    ys = []
    for r, q, dq in zip(q_ref, q_meas, dq_meas):
        fmu.set("q_ref", r)
        fmu.set("q_meas", q)
        fmu.set("dq_meas", dq)
        assert fmu.step(h) == 0, fmu.log
        ys.append(fmu.get(out))
    return np.array(ys)


def zoh_response(sys_d, u, Ts):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's "badly conditioned" note on the exact zero of the PI
        return control.forced_response(sys_d, T=np.arange(len(u)) * Ts, U=u)[1]


def signals(n, seed=3):
    rng = np.random.default_rng(seed)
    q_ref = 0.35 * np.sin(2 * np.pi * 1.0 * np.arange(n) * 1e-3)        # 20 deg, 1 Hz as in the paper
    q_meas = q_ref + np.cumsum(rng.normal(0, 2e-3, n))                   # a rough signal
    dq_meas = rng.normal(0, 0.5, n)
    return q_ref, q_meas, dq_meas


def test_defaults_are_table_I_hip_gains_read_per_degree():
    deg = 180.0 / math.pi
    assert P["Kp"] == pytest.approx(0.2 * deg, rel=1e-15)
    assert P["Ki"] == pytest.approx(0.1 * deg, rel=1e-15)
    assert P["Kd"] == pytest.approx(0.001 * deg, rel=1e-15)
    assert P["u_max"] == 10.0 and P["u_min"] == -10.0 and P["Ts"] == 1e-3


def test_derivative_on_measurement_equals_python_control(raw_fmu):
    Ts, n = P["Ts"], 500
    c = raw_fmu("PID", WIDE)
    q_ref, q_meas, dq = signals(n)
    u = drive(c, q_ref, q_meas, dq, Ts)
    pi = control.c2d(control.tf([P["Kp"], P["Ki"]], [1, 0]), Ts, "zoh")
    ref = zoh_response(pi, q_ref - q_meas, Ts) - P["Kd"] * dq
    assert np.max(np.abs(u - ref)) < 1e-9 * np.max(np.abs(ref))


@pytest.mark.parametrize("Kd", [0.0, 0.05729577951308232])
def test_derivative_on_error_equals_python_control(raw_fmu, Kd):
    Ts, n = P["Ts"], 500
    c = raw_fmu("PID", {**WIDE, "Kd": Kd, "derivative_on_measurement": False})
    q_ref, q_meas, dq = signals(n, seed=11)
    u = drive(c, q_ref, q_meas, 100.0 * dq, Ts)       # dq_meas must be ignored in this mode
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Kd = 0: scipy's "badly conditioned" note on the zero numerator
        pi = control.c2d(control.tf([P["Kp"], P["Ki"]], [1, 0]), Ts, "zoh")
        d = control.c2d(control.tf([Kd, 0], [P["Td_f"], 1]), Ts, "zoh")
    ref = zoh_response(pi + d, q_ref - q_meas, Ts)
    assert np.max(np.abs(u - ref)) < 1e-9 * np.max(np.abs(ref))


def test_zero_dead_band_passes_u_pid_unchanged(raw_fmu):
    c = raw_fmu("PID")
    q_ref, q_meas, dq = signals(300, seed=5)
    for r, q, d in zip(q_ref, q_meas, dq):
        c.run({"q_ref": r, "q_meas": q, "dq_meas": d}, 1e-3, 1e-3)
        u, u_pid = c.get("u", "u_pid")
        assert u == u_pid


def test_dead_band_inverse_both_sides_and_linear_band(raw_fmu):
    pos, neg, eps = 0.8, 0.5, 0.1
    c = raw_fmu("PID", {"Kp": 1.0, "Ki": 0.0, "Kd": 0.0, "u_db_pos": pos, "u_db_neg": neg, "u_eps": eps})
    for e in (3.0, 0.2, 0.1 + 1e-9, 0.05, 0.0, -0.03, -0.1 - 1e-9, -0.4, -6.0):
        c.run({"q_ref": e, "q_meas": 0.0, "dq_meas": 0.0}, 1e-3, 1e-3)
        u, u_pid = c.get("u", "u_pid")
        assert u_pid == pytest.approx(e, abs=1e-15)
        if e > eps:
            expect = e + pos
        elif e < -eps:
            expect = e - neg
        else:
            expect = e * (1 + (pos if e >= 0 else neg) / eps)
        assert u == pytest.approx(expect, rel=1e-12, abs=1e-15), e
    # continuous at both band edges, zero at zero
    for edge, off in ((eps, pos), (-eps, -neg)):
        c.run({"q_ref": edge}, 1e-3, 1e-3)
        assert c.get("u") == pytest.approx(edge + off, rel=1e-12)


def test_saturation_leaves_room_for_the_dead_band_offset(raw_fmu):
    c = raw_fmu("PID", {"u_db_pos": 1.0, "u_db_neg": 0.5})
    c.run({"q_ref": 5.0, "q_meas": 0.0}, 0.01, 1e-3)
    u, u_pid = c.get("u", "u_pid")
    assert u_pid == pytest.approx(9.0) and u == pytest.approx(10.0)
    c.run({"q_ref": -5.0}, 0.01, 1e-3)
    u, u_pid = c.get("u", "u_pid")
    assert u_pid == pytest.approx(-9.5) and u == pytest.approx(-10.0)


def test_saturation_and_anti_windup(raw_fmu):
    base = {"Kp": 1.0, "Ki": 50.0, "Kd": 0.0, "u_max": 2.0, "u_min": -2.0}
    a = raw_fmu("PID", {**base, "anti_windup": True}, instance="aw")
    b = raw_fmu("PID", {**base, "anti_windup": False}, instance="naw")
    n = 300
    q = np.concatenate([np.zeros(n), np.full(n, 2.0)])
    ref, zero = np.ones(2 * n), np.zeros(2 * n)
    ua1, ub1 = drive(a, ref[:n], q[:n], zero[:n], 1e-3, "u"), drive(b, ref[:n], q[:n], zero[:n], 1e-3, "u")
    assert a.get("u_int") <= 2.0
    assert b.get("u_int") == pytest.approx(50.0 * 1e-3 * 1.0 * n, rel=1e-9)
    ua = np.concatenate([ua1, drive(a, ref[n:], q[n:], zero[n:], 1e-3, "u")])
    ub = np.concatenate([ub1, drive(b, ref[n:], q[n:], zero[n:], 1e-3, "u")])
    assert np.max(ua) == pytest.approx(2.0) and np.min(ua) == pytest.approx(-2.0)
    assert np.all(np.abs(ub) <= 2.0)
    assert np.argmax(ua[n:] < 2.0) <= 2          # leaves saturation at once
    assert np.argmax(ub[n:] < 2.0) > 100         # the wound-up integrator holds it there


def test_output_held_between_samples(raw_fmu):
    c = raw_fmu("PID", {"Ts": 1e-3})
    outs = []
    for k in range(40):
        c.set("q_ref", 0.01 * k)
        assert c.step(2.5e-4) == 0
        outs.append(c.get("u"))
    outs = np.array(outs).reshape(10, 4)
    assert np.all(outs == outs[:, :1]) and len(np.unique(outs[:, 0])) == 10


@pytest.mark.parametrize("name,value,rng", [("Ts", 0.0, "[1e-09, 1]"), ("Kp", -1.0, "[0, inf)"),
                                            ("u_eps", 0.0, "(0, inf)"), ("u_db_pos", -0.1, "[0, inf)")])
def test_bad_parameter_is_fmi2Error_naming_it(raw_fmu, name, value, rng):
    f = raw_fmu("PID", init=False)
    assert f.set(name, value) == FMI_ERROR
    msg = [m for s, m in f.log if s == FMI_ERROR][-1]
    assert name in msg and rng in msg


def test_dead_band_wider_than_the_range_fails_at_initialisation(raw_fmu):
    f = raw_fmu("PID", {"u_db_pos": 10.0})
    assert f.status == FMI_ERROR
    assert any("u_db_pos" in m for s, m in f.log if s == FMI_ERROR), f.log


@pytest.mark.parametrize("inp", ["q_ref", "q_meas", "dq_meas"])
def test_non_finite_input_is_fmi2Error_naming_it(raw_fmu, inp):
    f = raw_fmu("PID")
    assert f.step(1e-3) == 0
    f.set(inp, math.nan)
    assert f.step(1e-3) == FMI_ERROR
    msg = [m for s, m in f.log if s == FMI_ERROR][-1]
    assert f"input {inp}" in msg and "not finite" in msg
