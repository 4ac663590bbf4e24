"""AsymmetricCylinder through FMI: force balance, chamber mass balance, p_min, end stops, Stribeck, bad input."""
import math

import numpy as np
import pytest

from helpers import table_defaults

P = table_defaults("AsymmetricCylinder")
AP = math.pi / 4 * P["D_bore"] ** 2
ALPHA = (P["D_bore"] ** 2 - P["d_rod"] ** 2) / P["D_bore"] ** 2
OUT = ("pA", "pB", "F_piston", "F_hydraulic", "F_friction", "F_endstop", "QL", "VA", "VB")
FMI_ERROR = 3


def stribeck(v, p=P):
    """Stribeck friction, written independently of the core."""
    return ((p["F_c"] + (p["F_s"] - p["F_c"]) * math.exp(-(v / p["v_s"]) ** 2)) * math.tanh(v / p["v_tanh"])
            + p["b_v"] * v)


def test_geometry_of_the_LB6_1610_0070(raw_fmu):
    c = raw_fmu("AsymmetricCylinder")
    Ap, alpha = c.get("Ap", "alpha")
    assert Ap == pytest.approx(AP, rel=1e-15) and alpha == pytest.approx(ALPHA, rel=1e-15)
    assert Ap == pytest.approx(2.0106e-4, rel=1e-4) and alpha == pytest.approx(0.609375, rel=1e-12)
    assert P["stroke"] == 0.07


@pytest.mark.parametrize("pA,pB", [(None, None), (12e6, 3e6), (1e5, 15e6)])
def test_static_force_balance(raw_fmu, pA, pB):
    """No flow, no motion: pressures stay, F_piston = Ap pA - alpha Ap pB exactly, no friction."""
    params = {"C_leak": 0.0} if pA is None else {"C_leak": 0.0, "pA_start": pA, "pB_start": pB}
    c = raw_fmu("AsymmetricCylinder", params)
    r = c.run({"qA": 0.0, "qB": 0.0, "x_piston": 0.03, "v_piston": 0.0}, 0.05, 1e-3, record=OUT)
    Ap, alpha = c.get("Ap", "alpha")
    pa, pb, F, F_hyd, F_fr, F_end = (r[:, i] for i in range(1, 7))
    assert np.all(F_fr == 0.0) and np.all(F_end == 0.0)
    assert np.all(F == Ap * pa - (alpha * Ap) * pb)            # same arithmetic as the core: exact
    assert np.all(F == F_hyd)
    p0a, p0b = (P["pA_start"], P["pB_start"]) if pA is None else (pA, pB)
    assert np.all(pa == p0a) and np.all(pb == p0b)              # no leakage, no flow: pressures held
    if pA is None:
        assert abs(F[0]) < 1e-9 * Ap * P["pB_start"]  # the default start is force-balanced


def test_leakage_only_with_no_flow(raw_fmu):
    """Closed ports, rod held: the chambers exchange oil only through C_leak (A -> B)."""
    c = raw_fmu("AsymmetricCylinder", {"C_leak": 1e-13, "pA_start": 12e6, "pB_start": 2e6, "x_piston": 0.02})
    h = 1e-4
    rows = [[0.0] + list(c.get(*OUT))]
    for _ in range(500):
        c.run({"qA": 0.0, "qB": 0.0, "x_piston": 0.02, "v_piston": 0.0}, h, h)
        rows.append([c.t] + list(c.get(*OUT)))
    r = np.array(rows)
    t, pa, pb, QL, VA, VB = r[:, 0], r[:, 1], r[:, 2], r[:, 7], r[:, 8], r[:, 9]
    out_of_A = -np.trapezoid(VA / P["beta_eff"], pa)
    into_B = np.trapezoid(VB / P["beta_eff"], pb)
    leaked = np.trapezoid(QL, t)
    assert leaked > 0
    assert out_of_A == pytest.approx(leaked, rel=1e-5)
    assert into_B == pytest.approx(leaked, rel=1e-5)


def test_chamber_mass_balance_while_moving(raw_fmu):
    """int V/beta dp = int (q - QL -+ A v) dt, chamber by chamber, rod moving sinusoidally."""
    c = raw_fmu("AsymmetricCylinder", {"C_leak": 1e-12})
    h, n = 2e-5, 5000
    amp, f = 0.02, 5.0
    rows = [[0.0] + list(c.get(*OUT))]
    held = []
    for k in range(n):
        t = k * h
        x = 0.035 + amp * math.sin(2 * math.pi * f * t)
        v = amp * 2 * math.pi * f * math.cos(2 * math.pi * f * t)
        # flows that nearly follow the rod (a valve with a small mismatch) plus a pressure-building term
        qA = AP * v + 2e-6 * math.sin(2 * math.pi * 13 * t)
        qB = -ALPHA * AP * v + 1.5e-6 * math.cos(2 * math.pi * 7 * t)
        for name, val in (("qA", qA), ("qB", qB), ("x_piston", x), ("v_piston", v)):
            c.set(name, val)
        assert c.step(h) == 0
        held.append((qA, qB, v))
        rows.append([c.t] + list(c.get(*OUT)))
    r, u = np.array(rows), np.array(held)
    t, pa, pb, QL, VA, VB = r[:, 0], r[:, 1], r[:, 2], r[:, 7], r[:, 8], r[:, 9]
    qA, qB, v = u.T
    lhsA = np.trapezoid(VA / P["beta_eff"], pa)
    lhsB = np.trapezoid(VB / P["beta_eff"], pb)
    leak = np.trapezoid(QL, t)
    rhsA = np.sum((qA - AP * v) * h) - leak          # inputs are held over each step: exact sums
    rhsB = np.sum((qB + ALPHA * AP * v) * h) + leak
    swept = np.sum(np.abs(AP * v) * h)
    assert np.ptp(pa) > 1e6 and np.ptp(pb) > 1e6      # the pressures really moved
    assert min(pa.min(), pb.min()) > 1e6              # far from p_min: plain continuity
    assert abs(lhsA - rhsA) < 1e-6 * swept            # measured: 5e-9
    assert abs(lhsB - rhsB) < 1e-6 * swept
    # and the volume outputs are the geometry
    x_end = 0.035 + amp * np.sin(2 * math.pi * f * t[1:] - 0.0)  # position at the end of each step (predicted)
    assert VA[1:] == pytest.approx(P["V_hoseA"] + P["V_deadA"] + AP * x_end, rel=1e-4)


@pytest.mark.parametrize("p_min", [0.0, 0.5e5])
def test_emptied_chamber_never_falls_below_p_min(raw_fmu, p_min):
    """Extend with no flow into A (A cavitates) while B is pushed out: pA -> p_min from above, never below."""
    c = raw_fmu("AsymmetricCylinder", {"p_min": p_min})
    r = c.run({"qA": 0.0, "qB": -ALPHA * AP * 0.05, "x_piston": 0.02, "v_piston": 0.0}, 0.001, 1e-4, record=OUT)
    rows = []
    h = 1e-4
    for k in range(300):   # 30 ms at 50 mm/s: 1.5 mm, A would need 0.3 cm3 more oil than it has
        x = 0.02 + 0.05 * k * h
        rows.append(c.run({"x_piston": x, "v_piston": 0.05}, h, h, record=OUT)[0])
    r = np.array(rows)
    pa, pb = r[:, 1], r[:, 2]
    assert np.all(pa >= p_min) and np.all(pb >= p_min)
    assert pa[-1] < p_min + 2 * P["dp_cav"]           # it really emptied down to p_min
    assert pa[0] > pa[-1]
    # an inflow refills it at once
    r2 = c.run({"qA": 1e-5, "v_piston": 0.0}, 0.002, 1e-4, record=("pA",))
    assert r2[-1, 1] > p_min + 1e5


def test_nan_input_is_fmi2Error_naming_it(raw_fmu):
    c = raw_fmu("AsymmetricCylinder")
    assert c.step(1e-3) == 0
    c.set("v_piston", math.nan)
    assert c.step(1e-3) == FMI_ERROR
    msg = [m for s, m in c.log if s == FMI_ERROR][-1]
    assert "input v_piston" in msg and "not finite" in msg


@pytest.mark.parametrize("x,sign", [(P["stroke"] + 1e-3, -1), (-1e-3, +1), (0.5 * P["stroke"], 0)])
def test_end_stop_force_beyond_the_stroke(raw_fmu, x, sign):
    c = raw_fmu("AsymmetricCylinder")
    r = c.run({"x_piston": x, "v_piston": 0.0}, 0.002, 1e-3, record=OUT)
    F, F_hyd, F_end = r[-1, 3], r[-1, 4], r[-1, 6]
    assert F_end == pytest.approx(sign * P["k_endstop"] * 1e-3 if sign else 0.0, rel=1e-12, abs=0.0)
    assert F == pytest.approx(F_hyd + F_end, rel=1e-12)
    if sign:   # a damper that only pushes: leaving the stop fast (d v > k depth) does not pull the rod back
        h = 1e-5
        r = c.run({"x_piston": x, "v_piston": sign * 20.0}, h, h, record=OUT)
        depth = 1e-3 - 20.0 * h    # the rod position at t + h is x + v h
        assert P["d_endstop"] * 20.0 > P["k_endstop"] * depth
        assert r[-1, 6] == 0.0


@pytest.mark.parametrize("v", [-0.2, -0.01, -0.004, -1e-4, 1e-4, 5e-4, 0.002, 0.005, 0.02, 0.3])
def test_stribeck_friction_at_steady_velocity(raw_fmu, v):
    """The friction part of F_piston equals the Stribeck law; it opposes the motion."""
    c = raw_fmu("AsymmetricCylinder", {"C_leak": 0.0})
    x0 = 0.035
    # flows that keep the pressures constant at this velocity
    inputs = {"qA": AP * v, "qB": -ALPHA * AP * v, "v_piston": v}
    h = 1e-3
    for k in range(10):
        r = c.run({**inputs, "x_piston": x0 + v * k * h}, h, h, record=OUT)
    F, F_hyd, F_fr = r[-1, 3], r[-1, 4], r[-1, 5]
    assert F_fr == pytest.approx(stribeck(v), rel=1e-12)
    assert F_hyd - F == pytest.approx(stribeck(v), rel=1e-9, abs=1e-9)
    assert np.sign(F_fr) == np.sign(v)
    assert r[-1, 1] == pytest.approx(P["pA_start"], rel=1e-9)   # steady: the pressures hold


def test_stribeck_curve_shape():
    """Static peak near v_s, Coulomb level beyond, viscous growth: the law's shape with the defaults."""
    assert stribeck(0.0) == 0.0
    v = np.linspace(1e-5, P["v_s"], 500)
    peak = max(stribeck(x) for x in v)
    assert 0.95 * P["F_s"] < peak <= P["F_s"] + P["b_v"] * P["v_s"]
    assert stribeck(4 * P["v_s"]) == pytest.approx(P["F_c"] + P["b_v"] * 4 * P["v_s"], rel=1e-5)


@pytest.mark.parametrize("name,value,rng", [
    ("D_bore", 0.0, "(0, 1]"), ("stroke", -0.07, "(0, 10]"), ("V_deadA", 0.0, "(0, inf)"),
    ("V_deadB", -1e-6, "(0, inf)"), ("beta_eff", -8e8, "(0, inf)"), ("beta_eff", 0.0, "(0, inf)"),
    ("d_rod", math.nan, "[0, 1]"), ("dp_cav", 0.0, "(0, inf)"),
])
def test_bad_parameter_is_fmi2Error_naming_it(raw_fmu, name, value, rng):
    c = raw_fmu("AsymmetricCylinder", init=False)
    assert c.set(name, value) == FMI_ERROR
    msgs = [m for s, m in c.log if s == FMI_ERROR]
    assert msgs and name in msgs[-1] and rng in msgs[-1], c.log
    assert c.inst.exit_initialization_mode() == FMI_ERROR
    assert c.step(1e-3) == FMI_ERROR


@pytest.mark.parametrize("params,needles", [
    ({"d_rod": 0.016}, ("d_rod", "D_bore")),
    ({"d_rod": 0.02}, ("d_rod", "D_bore")),
    ({"p_min": 1e5, "pA_start": 5e4}, ("pA_start", "p_min")),
])
def test_bad_geometry_fails_at_initialisation(raw_fmu, params, needles):
    c = raw_fmu("AsymmetricCylinder", params)
    assert c.status == FMI_ERROR
    msg = [m for s, m in c.log if s == FMI_ERROR][-1]
    assert all(n in msg for n in needles), msg


def test_valve_and_cylinder_connected(raw_fmu):
    """ServoValve.qA/qB straight into the cylinder (rod held): the chambers go to ps and p0."""
    from test_servo_valve import proportional_set
    ps = proportional_set()
    v = raw_fmu("ServoValve", ps, instance="valve")
    c = raw_fmu("AsymmetricCylinder", instance="cyl")
    h = 2e-5   # the explicit valve-cylinder loop needs h < ~30-70 us near ps (see the cylinder README)
    for _ in range(1000):
        pA, pB = c.get("pA", "pB")
        v.set("u", 5.0); v.set("pA", pA); v.set("pB", pB)
        assert v.step(h) == 0
        qA, qB = v.get("qA", "qB")
        c.set("qA", qA); c.set("qB", qB)
        assert c.step(h) == 0
    pA, pB = c.get("pA", "pB")
    assert pA == pytest.approx(ps["ps"], rel=1e-3)
    assert pB < ps["p0"] + 1e5
