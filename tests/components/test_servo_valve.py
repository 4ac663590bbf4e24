"""ServoValve FMU through FMI: steady flows against the orifice equation, limits, laminar region."""
import math

import pytest

from helpers import table_defaults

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


# ---- proportional valve of paper 001: overlap (asymmetric dead band), solenoid lag ----

OV_POS, OV_NEG = 1.0e-4, 1.1e-4  # the paper's 10 % asymmetry
PS_FILE = __import__("pathlib").Path(__file__).resolve().parents[2] / "ssp" / "parameter_sets" / "servo_valve_proportional.ssv"


def edge_flows(xv, pA, pB, ov_pos, ov_neg, p=P):
    """The four metering edges, written independently: (P->A, B->T, P->B, A->T), each >= 0 at these pressures."""
    a_pos = max(xv - ov_pos, 0.0)    # opening of P->A and B->T
    a_neg = max(-xv - ov_neg, 0.0)   # opening of P->B and A->T
    sq = lambda dp: dp / (dp * dp + p["dp_lam"] ** 2) ** 0.25  # noqa: E731
    return (p["Kd"] * a_pos * sq(p["ps"] - pA), p["Kd"] * a_pos * sq(pB - p["p0"]),
            p["Kd"] * a_neg * sq(p["ps"] - pB), p["Kd"] * a_neg * sq(pA - p["p0"]))


@pytest.mark.parametrize("xv_target,open_side", [
    (0.5e-4, None), (-0.5e-4, None),             # inside the dead band on both sides
    (0.99e-4, None), (-1.05e-4, None),           # inside: the negative band is 10 % wider
    (1.05e-4, "pos"),                            # same |xv| as -1.05e-4 but outside the positive band
    (-1.15e-4, "neg"), (1.15e-4, "pos"),         # just outside each band
    (3.0e-4, "pos"), (-3.0e-4, "neg"),
])
@pytest.mark.parametrize("pA,pB", [(2e6, 5e6), (5.5e6, 1.5e6)])
def test_overlap_edges_follow_the_orifice_law_with_asymmetric_dead_band(raw_fmu, xv_target, open_side, pA, pB):
    v = raw_fmu("ServoValve", {"overlap_pos": OV_POS, "overlap_neg": OV_NEG})
    v.run({"u": xv_target / KU, "pA": pA, "pB": pB}, 0.05, 1e-3)
    xv, qA, qB = v.get("xv", "qA", "qB")
    assert xv == pytest.approx(xv_target, rel=1e-6)
    PA, BT, PB, AT = edge_flows(xv, pA, pB, OV_POS, OV_NEG)
    assert qA == pytest.approx(PA - AT, rel=1e-12, abs=0.0)
    assert qB == pytest.approx(PB - BT, rel=1e-12, abs=0.0)
    sq = lambda dp: dp / (dp * dp + P["dp_lam"] ** 2) ** 0.25  # noqa: E731
    if open_side is None:
        assert qA == 0.0 and qB == 0.0
    elif open_side == "pos":   # P->A and B->T conduct, opened by xv - overlap_pos
        assert qA > 0 and qB < 0
        assert qA / (P["Kd"] * sq(P["ps"] - pA)) == pytest.approx(xv - OV_POS, rel=1e-9)
        assert -qB / (P["Kd"] * sq(pB - P["p0"])) == pytest.approx(xv - OV_POS, rel=1e-9)
    else:                      # P->B and A->T conduct, opened by |xv| - overlap_neg
        assert qA < 0 and qB > 0
        assert -qA / (P["Kd"] * sq(pA - P["p0"])) == pytest.approx(-xv - OV_NEG, rel=1e-9)
        assert qB / (P["Kd"] * sq(P["ps"] - pB)) == pytest.approx(-xv - OV_NEG, rel=1e-9)


def test_overlap_must_be_below_the_spool_limit(raw_fmu):
    v = raw_fmu("ServoValve", {"overlap_neg": 2e-3})
    assert v.status == 3
    assert any("overlap_neg" in m and "xv_max" in m for s, m in v.log if s == 3), v.log


def test_solenoid_lag_step_response_is_analytic(raw_fmu):
    """With T_sol > 0: xv/(Ka Kxv u) = 1/((T_sol s + 1)(s/Kvf + 1)(s^2/w^2 + 2 z s/w + 1))."""
    import control
    import numpy as np
    T = 5e-3
    v = raw_fmu("ServoValve", {"T_sol": T})
    h = 1e-4
    rec = v.run({"u": 1.0, "pA": 3e6, "pB": 3e6}, 0.04, h, record=("xv",))
    w, z, k = P["omega_mf"], P["zeta_mf"], P["Kvf"]
    den = np.polymul(np.polymul([T, 1], [1, k]), [1, 2 * z * w, w * w])
    sys = control.tf([k * w * w * KU], den)
    t = np.concatenate([[0.0], rec[:, 0]])
    _, y = control.step_response(sys, t)
    assert np.max(np.abs(rec[:, 1] - y[1:])) < 1e-4 * KU
    # the lag is really there: slower than without it
    t_half = t[1:][np.argmax(rec[:, 1] > 0.5 * KU)]
    assert t_half > 0.6 * T


def proportional_set():
    from hydroleg.ssp.reader import read_ssv
    return read_ssv(PS_FILE)


def _analytic_gain(p, f):
    s = 2j * math.pi * f
    H = 1.0 / ((p["T_sol"] * s + 1) * (s / p["Kvf"] + 1)
               * (s * s / p["omega_mf"] ** 2 + 2 * p["zeta_mf"] * s / p["omega_mf"] + 1))
    return abs(H)


def test_proportional_set_has_a_35_Hz_spool_bandwidth(raw_fmu):
    """Sine input through the FMU with paper 001's set: -3 dB of xv/u at 35 +/- 5 Hz, = the analytic figure."""
    import numpy as np
    from scipy.optimize import brentq
    ps = proportional_set()
    assert ps["ps"] == 160e5 and ps["p0"] == 1.0e5
    assert ps["overlap_neg"] == pytest.approx(1.1 * ps["overlap_pos"], rel=1e-12)
    ku = ps["Ka"] * ps["Kxv"]
    amp, h = 2.0, 1e-4                       # 0.2 mm: well inside xv_max
    gains = []
    freqs = (30.0, 35.0, 40.0)
    for i, f in enumerate(freqs):
        v = raw_fmu("ServoValve", ps, instance=f"f{i}")
        n_settle, n_fit = int(0.06 / h), int(round(4 / f / h))
        rows = []
        for k in range(n_settle + n_fit):
            v.set("u", amp * math.sin(2 * math.pi * f * (k + 0.5) * h))  # held value at mid-step
            assert v.step(h) == 0
            if k >= n_settle:
                rows.append((v.t, v.get("xv")))
        t, x = np.array(rows).T
        M = np.column_stack([np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t), np.ones_like(t)])
        a, b, _ = np.linalg.lstsq(M, x, rcond=None)[0]
        g = math.hypot(a, b) / (amp * ku)
        assert g == pytest.approx(_analytic_gain(ps, f), rel=2e-3)
        gains.append(20 * math.log10(g))
    # -3 dB crossing of the simulated gain (quadratic through the three points)
    c = np.polyfit(freqs, np.array(gains) + 10 * math.log10(2), 2)
    f3_sim = next(r.real for r in np.roots(c) if abs(r.imag) < 1e-9 and 30 <= r.real <= 40)
    f3_ana = brentq(lambda f: _analytic_gain(ps, f) - 2 ** -0.5, 1.0, 200.0)
    print(f"proportional valve: -3 dB of xv/u simulated {f3_sim:.2f} Hz, analytic {f3_ana:.2f} Hz")
    assert abs(f3_sim - 35.0) < 5.0
    assert abs(f3_sim - f3_ana) < 0.2


def test_proportional_set_flow_gain_is_the_nominal_flow(raw_fmu):
    """8 L/min at 35 bar per edge pair (17.5 bar per edge) at full positive opening."""
    ps = proportional_set()
    v = raw_fmu("ServoValve", ps)
    pA, pB = ps["ps"] - 17.5e5, ps["p0"] + 17.5e5
    v.run({"u": 10.0, "pA": pA, "pB": pB}, 0.1, 1e-3)
    xv, qA, qB = v.get("xv", "qA", "qB")
    assert xv == pytest.approx(ps["xv_max"], rel=1e-9)
    assert qA * 60e3 == pytest.approx(8.0, rel=2e-3)   # L/min
    assert -qB * 60e3 == pytest.approx(8.0, rel=2e-3)


def test_proportional_set_is_a_valid_ssp_parameter_set():
    from pathlib import Path

    import fmpy
    from lxml import etree
    xsd = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureParameterValues.xsd"
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    doc = etree.parse(str(PS_FILE))
    assert schema.validate(doc), schema.error_log
    assert doc.getroot().get("name") == "proportional"
    names = {v.name for v in __import__("hydroleg.fmus.table", fromlist=["load"]).load(
        PS_FILE.parent.parent.parent / "components" / "servo_valve" / "ServoValve.toml").parameters}
    assert set(proportional_set()) <= names


# ---- spool_exact: the linear spool dynamics solved exactly over each step ----

def _spool_run(raw_fmu, params, commands, steps, instance):
    v = raw_fmu("ServoValve", {**params}, instance=instance)
    v.set("pA", 3e6)
    v.set("pB", 3e6)
    xs = []
    for u, h in zip(commands, steps):
        v.set("u", u)
        assert v.step(h) == 0
        xs.append(v.get("xv"))
    return xs


@pytest.mark.parametrize("T_sol", [0.0, 5e-3])
def test_exact_spool_step_response_is_the_analytic_one_to_rounding(raw_fmu, T_sol):
    """The default (spool_exact) is the exact solution: it meets python-control's analytic step
    response of Kvf/(s+Kvf) w^2/(s^2+2zws+w^2) (and the solenoid lag) to 1e-9 of the command,
    where the integrator's answer is 1e-4 off (test_first_and_second_order_spool_dynamics)."""
    import control
    import numpy as np
    h = 1e-4
    v = raw_fmu("ServoValve", {"T_sol": T_sol})
    rec = v.run({"u": 1.0, "pA": 3e6, "pB": 3e6}, 0.04, h, record=("xv",))
    w, z, k = P["omega_mf"], P["zeta_mf"], P["Kvf"]
    den = np.polymul([1, k], [1, 2 * z * w, w * w])
    if T_sol:
        den = np.polymul([T_sol, 1], den)
    t = np.concatenate([[0.0], rec[:, 0]])
    _, y = control.step_response(control.tf([k * w * w * KU], den), t)
    assert np.max(np.abs(rec[:, 1] - y[1:])) < 1e-9 * KU


def test_exact_spool_agrees_with_a_tight_integrator_under_varying_steps_and_saturation(raw_fmu):
    """Paper 001's valve (solenoid lag, Kvf = 1e4 rad/s) under a command that reverses and drives
    the solenoid current beyond the spool limit (there the exact path hands over to the
    integrator), with seven step sizes in turn (more than the four kept): exact and a tight
    integrator (rtol 1e-11, 2 us sub-steps, for the hand-over too) agree to 1e-8 of the stroke;
    the default integrator (spool_exact = false) is 100 times further off."""
    import numpy as np
    ps = proportional_set()
    sizes = [1e-4, 2.5e-4, 3e-5, 5e-4, 1.7e-4, 7e-5, 2.5e-4]
    steps = [sizes[k % len(sizes)] for k in range(400)]
    t = np.cumsum(steps)
    commands = list(14.0 * np.sin(2 * math.pi * 6.0 * t))          # +-14 V: beyond +-10 V full stroke
    tight_solver = {"solver_rtol": 1e-11, "solver_h_max": 2e-6}   # also the exact path's hand-over
    exact = _spool_run(raw_fmu, {**ps, **tight_solver}, commands, steps, "exact")
    tight = _spool_run(raw_fmu, {**ps, "spool_exact": False, **tight_solver}, commands, steps, "tight")
    default = _spool_run(raw_fmu, {**ps, "spool_exact": False}, commands, steps, "int")
    assert max(abs(e) for e in exact) > 0.99 * ps["xv_max"]         # it did saturate
    err_exact = max(abs(a - b) for a, b in zip(exact, tight))
    err_int = max(abs(a - b) for a, b in zip(default, tight))
    print(f"xv error against the tight integrator: exact {err_exact:.3g} m, default integrator {err_int:.3g} m")
    assert err_exact < 1e-8 * ps["xv_max"]
    assert err_int > 1e2 * err_exact


@pytest.mark.parametrize("xv_cmd", [3e-4, -3e-4, 9e-4, -9e-4, 1.2e-4])
@pytest.mark.parametrize("c", [1.5e6, 8e6, 15.8e6, 17e6, 0.5e5])
def test_tlm_port_solves_the_line_and_orifice_equations(raw_fmu, xv_cmd, c):
    """tlm: the port pressure obeys p = c + Zc q (the line) and q is the orifice flow at p
    (edge_flows, written independently), to rounding, on both ports, for openings on either
    side and waves below tank, between, and above supply pressure."""
    ps = proportional_set()
    Zc = 4e11
    v = raw_fmu("ServoValve", {**ps, "tlm": True, "Zc_A": Zc, "Zc_B": Zc})
    ku = ps["Ka"] * ps["Kxv"]
    v.run({"u": xv_cmd / ku, "pA": c, "pB": c, "qA_line": 0.0, "qB_line": 0.0}, 0.05, 1e-3)
    xv, qA, qB, pA, pB = v.get("xv", "qA", "qB", "pA_port", "pB_port")
    assert pA == pytest.approx(c + Zc * qA, rel=1e-13, abs=1e-6)
    assert pB == pytest.approx(c + Zc * qB, rel=1e-13, abs=1e-6)
    PA, _, _, AT = edge_flows(xv, pA, pB, ps["overlap_pos"], ps["overlap_neg"], ps)
    _, BT, PB, _ = edge_flows(xv, pA, pB, ps["overlap_pos"], ps["overlap_neg"], ps)
    scale = ps["Kd"] * ps["xv_max"] * math.sqrt(ps["ps"])
    assert qA == pytest.approx(PA - AT, rel=1e-11, abs=1e-13 * scale)
    assert qB == pytest.approx(PB - BT, rel=1e-11, abs=1e-13 * scale)


def test_exact_spool_half_step_from_the_cache_is_the_one_computed_afresh(raw_fmu):
    """A step of H keeps the pair of H/2 it passed through (for the adaptive master's half
    steps): rolled back and stepped H/2, the valve gives the bits of a fresh valve stepping
    H/2 from the same state (same binary, same inputs)."""
    import ctypes
    ps = proportional_set()
    a = raw_fmu("ServoValve", ps, instance="a")
    b = raw_fmu("ServoValve", ps, instance="b")
    for v in (a, b):
        v.run({"u": 3.0, "pA": 5e6, "pB": 4e6}, 0.01, 1e-3)   # same history: same state
    H = 3.7e-4
    st = ctypes.c_void_p()
    assert a.inst.get_state(st) == 0
    assert a.step(H) == 0
    assert a.inst.set_state(st) == 0
    a.t -= H
    assert a.step(H / 2) == 0 and b.step(H / 2) == 0
    assert [float(x).hex() for x in a.get("xv", "qA", "qB")] == [float(x).hex() for x in b.get("xv", "qA", "qB")]
    assert a.inst.free_state(st) == 0
