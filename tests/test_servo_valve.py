"""ServoValve FMU through FMI: steady flows against the orifice equation, limits, laminar region."""
import math

import pytest

from conftest import table_defaults

P = table_defaults("ServoValve")
KU = P["Ka"] * P["Kxv"]  # m per V


def orifice(dp):
    """Sliding-valve (orifice) law with the laminar regularisation, written independently."""
    return dp / (dp * dp + P["dp_lam"] ** 2) ** 0.25


def expected(xv, pA, pB):
    if xv >= 0:
        return (P["Kd"] * xv * orifice(P["ps"] - pA), -P["Kd"] * xv * orifice(pB - P["p0"]))
    return (-P["Kd"] * -xv * orifice(pA - P["p0"]), P["Kd"] * -xv * orifice(P["ps"] - pB))


@pytest.mark.parametrize("u", [0.5, 1.5, -1.0, -2.0])
@pytest.mark.parametrize("pA,pB", [(2e6, 5e6), (5e6, 1e6), (3.75e6, 3.75e6), (6.5e6, 0.8e6)])
def test_steady_flow_is_the_orifice_equation(raw_fmu, u, pA, pB):
    v = raw_fmu("ServoValve")
    v.run({"u": u, "pA": pA, "pB": pB}, 0.05, 1e-3)
    xv, qA, qB = v.get("xv", "qA", "qB")
    assert xv == pytest.approx(KU * u, rel=1e-6)
    eA, eB = expected(xv, pA, pB)
    assert qA == pytest.approx(eA, rel=1e-6)
    assert qB == pytest.approx(eB, rel=1e-6)
    # far from the laminar region the regularised law is the plain square-root law
    plain = P["Kd"] * abs(xv) * math.sqrt(P["ps"] - pA if u > 0 else pA - P["p0"])
    assert abs(qA) == pytest.approx(plain, rel=3e-3)


def test_spool_limit(raw_fmu):
    v = raw_fmu("ServoValve")
    v.run({"u": 10.0, "pA": 3e6, "pB": 3e6}, 0.05, 1e-3)
    xv, qA = v.get("xv", "qA")
    assert xv == pytest.approx(P["xv_max"], rel=1e-9)
    assert qA == pytest.approx(P["Kd"] * P["xv_max"] * orifice(P["ps"] - 3e6), rel=1e-6)


def test_laminar_region_is_linear_and_smooth(raw_fmu):
    v = raw_fmu("ServoValve")
    v.run({"u": 1.0}, 0.05, 1e-3)
    flows = []
    for dp in (-200.0, -100.0, 100.0, 200.0):
        v.set("pA", P["ps"] - dp)
        assert v.step(1e-3) == 0
        flows.append(v.get("qA"))
    xv = v.get("xv")
    lin = P["Kd"] * xv / math.sqrt(P["dp_lam"])
    for dp, q in zip((-200.0, -100.0, 100.0, 200.0), flows):
        assert q == pytest.approx(lin * dp, rel=1e-3)  # laminar: flow proportional to the drop


def test_closed_valve_passes_no_flow(raw_fmu):
    v = raw_fmu("ServoValve")
    v.run({"u": 0.0, "pA": 1e6, "pB": 6e6}, 0.02, 1e-3)
    assert v.get("qA", "qB") == [0.0, 0.0]


def test_first_and_second_order_spool_dynamics(raw_fmu):
    """Spool step response equals the analytic response of Kvf/(s+Kvf) * w^2/(s^2+2zws+w^2)."""
    import control
    import numpy as np
    v = raw_fmu("ServoValve")
    h = 1e-4
    rec = v.run({"u": 1.0, "pA": 3e6, "pB": 3e6}, 0.02, h, record=("xv",))
    w, z, k = P["omega_mf"], P["zeta_mf"], P["Kvf"]
    sys = control.tf([k * w * w * KU], np.polymul([1, k], [1, 2 * z * w, w * w]))
    t = np.concatenate([[0.0], rec[:, 0]])
    _, y = control.step_response(sys, t)
    assert np.max(np.abs(rec[:, 1] - y[1:])) < 1e-4 * KU
