"""ForceController through FMI against the same controller discretised with python-control."""
import warnings

import control
import numpy as np
import pytest

from helpers import table_defaults

P = table_defaults("ForceController")


def reference_controller(Kp, Ki, Kd, Td_f, T_out, Ts):
    """C(s) = (Kp + Ki/s + Kd s/(Td_f s + 1)) / (T_out s + 1), each part ZOH-discretised by python-control.

    The FMU samples e_k and outputs u_k in the same step (the output filter
    has direct feedthrough), hence the extra z on the filter's ZOH model."""
    pi = control.c2d(control.tf([Kp, Ki], [1, 0]), Ts, "zoh")
    d = control.c2d(control.tf([Kd, 0], [Td_f, 1]), Ts, "zoh")
    lp = control.c2d(control.tf([1], [T_out, 1]), Ts, "zoh") * control.tf([1, 0], [1], Ts)
    return (pi + d) * lp


def drive(fmu, F_meas, h):
    out = []
    for f in F_meas:
        fmu.set("F_meas", f)
        assert fmu.step(h) == 0
        out.append(fmu.get("u"))
    return np.array(out)


@pytest.mark.parametrize("Kd", [0.0, 2e-3])
def test_controller_equals_python_control_discretisation(raw_fmu, Kd):
    Ts = P["Ts"]
    pars = {"Kd": Kd, "u_max": 1e9, "u_min": -1e9}
    c = raw_fmu("ForceController", pars)
    rng = np.random.default_rng(7)
    n = 400
    F = np.cumsum(rng.normal(0, 20, n))           # a rough signal, so every part matters
    u = drive(c, F, Ts)
    ref = reference_controller(P["Kp"], P["Ki"], Kd, P["Td_f"], P["T_out"], Ts)
    e = P["K_F"] * (0.0 - F)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's "badly conditioned" note on the exact zero of the PI
        _, y = control.forced_response(ref, T=np.arange(n) * Ts, U=e)
    assert np.max(np.abs(u - y)) < 1e-9 * np.max(np.abs(y))


def test_sample_time_holds_the_output_between_samples(raw_fmu):
    c = raw_fmu("ForceController", {"Ts": 1e-3})
    outs = []
    for k in range(40):
        c.set("F_meas", 100.0 * k)
        assert c.step(2.5e-4) == 0
        outs.append(c.get("u"))
    outs = np.array(outs).reshape(10, 4)
    assert np.all(outs == outs[:, :1])               # constant over the 4 steps of one sample
    assert len(np.unique(outs[:, 0])) == 10           # and new at every sample


def test_saturation_and_anti_windup(raw_fmu):
    base = {"Kp": 0.6, "Ki": 50.0, "T_out": 0.0, "u_max": 2.0, "u_min": -2.0}
    a = raw_fmu("ForceController", {**base, "anti_windup": True}, instance="aw")
    b = raw_fmu("ForceController", {**base, "anti_windup": False}, instance="naw")
    # 0.3 s of a large positive error, then the error reverses
    F = np.concatenate([np.zeros(300), np.full(300, 6000.0)])
    for c in (a, b):
        c.set("F_ref", 3000.0)
    ua1, ub1 = drive(a, F[:300], 1e-3), drive(b, F[:300], 1e-3)
    # with anti-windup the integrator stopped near the limit, without it wound up
    assert a.get("u_int") <= 2.0
    assert b.get("u_int") == pytest.approx(50.0 * 1e-3 * P["K_F"] * 3000.0 * 300, rel=1e-9)
    ua = np.concatenate([ua1, drive(a, F[300:], 1e-3)])
    ub = np.concatenate([ub1, drive(b, F[300:], 1e-3)])
    assert np.max(ua) == pytest.approx(2.0) and np.min(ua) == pytest.approx(-2.0)
    assert np.all(ub <= 2.0) and np.all(ub >= -2.0)
    leave_a = np.argmax(ua[300:] < 2.0)
    leave_b = np.argmax(ub[300:] < 2.0)
    assert leave_a <= 2            # so the output leaves saturation at once
    assert leave_b > 100           # while the wound-up integrator holds it there
