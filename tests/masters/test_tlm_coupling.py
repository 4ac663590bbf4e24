"""Valve <-> cylinder coupling: transmission-line (TLM) ports stay stable and accurate at
communication steps where plain exchange of pressures and flows fails.

Reference: plain exchange at 20 us (the lumped model, converged).  Scenario: the
proportional valve (paper 001 set) driven by an 8 V, 3 Hz sine into a cylinder whose
rod is moved sinusoidally (2 mm, 1 Hz), 0.2 s."""
import math

import numpy as np
import pytest

from helpers import RawFMU
from hydroleg.ssp.reader import read_ssv

VALVE = read_ssv("ssp/parameter_sets/servo_valve_proportional.ssv")
V_HOSE, BETA = 2e-6, 8e8     # the cylinder's default hose volume and bulk modulus


def run(mode, h, stop=0.2, u_amp=8.0, x_amp=0.002, T_line=0.0, steps=None):
    """Jacobi exchange at the step h, or over the step sizes `steps` (cycled) when given; TLM lines
    of delay h (T_line = 0: the step is the delay) or of the fixed delay T_line."""
    cyl_p, vp = {}, dict(VALVE)
    if mode == "tlm":
        Zc = BETA * (T_line or h) / V_HOSE    # the line carries the hose volume
        cyl_p = {"tlm": True, "Zc_A": Zc, "Zc_B": Zc, "V_hoseA": 0.0, "V_hoseB": 0.0, "T_line": T_line}
        vp.update(tlm=True, Zc_A=Zc, Zc_B=Zc, T_line=T_line)
    cyl = RawFMU("AsymmetricCylinder", cyl_p, instance="cyl")
    pA0, pB0 = cyl.get("pA", "pB")
    vp.update(pA=pA0, pB=pB0)            # the valve's start values: the line at rest
    val = RawFMU("ServoValve", vp, instance="valve")
    assert cyl.status == 0 and val.status == 0
    rows = []
    seq = steps or [h]
    t, k = 0.0, 0
    try:
        while t < stop - 1e-12:
            h = seq[k % len(seq)]
            k += 1
            x = 0.035 + x_amp * math.sin(2 * math.pi * t)
            v = x_amp * 2 * math.pi * math.cos(2 * math.pi * t)
            qA, qB, pAp, pBp = val.get("qA", "qB", "pA_port", "pB_port")   # Jacobi: both at t
            pA, pB, qAl, qBl = cyl.get("pA", "pB", "qA_line", "qB_line")
            for n, value in (("u", u_amp * math.sin(2 * math.pi * 3 * t)), ("pA", pA), ("pB", pB),
                             ("qA_line", qAl), ("qB_line", qBl)):
                val.set(n, value)
            for n, value in (("qA", qA), ("qB", qB), ("pA_port", pAp), ("pB_port", pBp),
                             ("x_piston", x), ("v_piston", v)):
                cyl.set(n, value)
            # 1 = fmi2Warning: the step was taken with a plausibility warning (docs/energy.md)
            assert val.step(h) in (0, 1) and cyl.step(h) in (0, 1), (val.log, cyl.log)
            val.t = cyl.t
            t = cyl.t
            rows.append([t] + cyl.get("pA", "pB", "F_hydraulic"))
    finally:
        val.close()
        cyl.close()
    return np.array(rows)


@pytest.fixture(scope="module")
def reference():
    return run("plain", 2e-5)


def nrmse(r, ref):
    F = np.interp(r[:, 0], ref[:, 0], ref[:, 3])
    return float(np.sqrt(np.mean((r[:, 3] - F) ** 2)) / np.ptp(F) * 100)


def test_tlm_converges_to_the_lumped_model(reference):
    e = [nrmse(run("tlm", h), reference) for h in (1e-4, 5e-4)]
    assert e[0] < 0.3 and e[1] < 1.5
    assert e[0] < e[1]


def test_plain_exchange_fails_where_tlm_holds(reference):
    plain = run("plain", 1e-3)
    tlm = run("tlm", 1e-3)
    assert nrmse(plain, reference) > 20.0 and plain[:, 1].max() > 2 * VALVE["ps"]   # unphysical
    assert nrmse(tlm, reference) < 5.0 and tlm[:, 1].max() < 1.2 * VALVE["ps"]


def test_tlm_with_the_valve_closed_equals_the_lumped_model():
    """Valve closed (inside its overlap), rod still: only the internal leakage moves the
    pressures, and the line (which now holds the hose oil) must not change that."""
    tlm = run("tlm", 5e-4, stop=0.05, u_amp=0.0, x_amp=0.0)
    lumped = run("plain", 5e-4, stop=0.05, u_amp=0.0, x_amp=0.0)
    assert np.ptp(lumped[:, 1]) > 1e4                              # leakage really acts
    # the lossless line rings a little (0.6 % of the swing here)
    assert np.max(np.abs(tlm[:, 1:3] - lumped[:, 1:3])) < 1e-2 * np.ptp(lumped[:, 1])


# ---- lines of a fixed delay T_line (communication steps that vary, adaptive master) ----------
T = 1e-4
VARYING = [T, T / 2, T / 2, T / 4, T / 4, T / 4, T / 4, 0.7 * T, 0.3 * T, T / 8, 7 * T / 8]


def test_fixed_delay_line_at_its_own_step_equals_the_one_step_form():
    one_step = run("tlm", T)
    fixed = run("tlm", T, T_line=T)
    np.testing.assert_array_equal(one_step[:, 0], fixed[:, 0])
    # the same but for the end point of the first step, where the first wave arrives (the one-step
    # form holds the line at rest through all of the first step): 1.5 Pa in 16 MPa, measured
    assert np.max(np.abs(fixed[:, 1:3] - one_step[:, 1:3])) < 1e-6 * VALVE["ps"]


def test_fixed_delay_line_keeps_its_delay_when_the_step_varies(reference):
    """Steps from T/8 to T: with T_line = T the line still delays by T and matches its Zc, so the
    result is as accurate as at the fixed step T; the one-step form (delay = whatever the step
    is, Zc sized for T) is not."""
    fixed_step = nrmse(run("tlm", T), reference)
    varying = nrmse(run("tlm", T, T_line=T, steps=VARYING), reference)
    one_step_varying = nrmse(run("tlm", T, steps=VARYING), reference)
    assert varying < 0.3 and varying < 1.5 * fixed_step
    assert one_step_varying > 2.0 * varying


def test_a_step_longer_than_the_line_delay_is_an_error():
    Zc = BETA * T / V_HOSE
    for model, extra in (("AsymmetricCylinder", {"V_hoseA": 0.0, "V_hoseB": 0.0}), ("ServoValve", dict(VALVE))):
        f = RawFMU(model, {**extra, "tlm": True, "Zc_A": Zc, "Zc_B": Zc, "T_line": T}, instance=model)
        try:
            assert f.step(T) == 0 and f.step(T / 2) == 0
            assert f.step(1.5 * T) == 3                               # fmi2Error
            msg = [m for st, m in f.log if st == 3][-1]
            assert "T_line" in msg and "exceeds the line delay" in msg and "(0, T_line]" in msg, msg
        finally:
            f.close()


def test_too_many_steps_within_the_line_delay_is_an_error():
    Zc = BETA * T / V_HOSE
    f = RawFMU("AsymmetricCylinder", {"tlm": True, "Zc_A": Zc, "Zc_B": Zc, "T_line": T,
                                      "V_hoseA": 0.0, "V_hoseB": 0.0}, instance="cyl")
    try:
        h = T / 200                                                  # 200 steps within T > 127 kept
        status = [f.step(h) for _ in range(200)]
        assert 3 in status
        msg = [m for st, m in f.log if st == 3][-1]
        assert "T_line" in msg and "too short for the line history" in msg, msg
    finally:
        f.close()


def test_gauss_seidel_tlm_converges_to_the_lumped_hoses_in_a_system():
    """leg-support-pid (standing, the hip force loop starting from zero force), 0.1 s under
    Gauss-Seidel: the transmission lines (Zc = beta h / V_hose at each step h) against the same
    system with plain exchange and the hoses lumped into the chambers at 5 us.  The lines get
    their start-of-step value, so they hold their whole hose volume and the difference falls
    with h (measured 0.26 / 0.070 / 0.017 % of the hip force's range at 250 / 62.5 / 15.6 us);
    fed without delay one way, a line held half its oil and the difference stayed at 6.8 %."""
    from hydroleg.ssp.experiments.common import simulate
    from hydroleg.ssp.experiments.leg_accuracy import plain_overrides, tlm_overrides
    ref = simulate("leg-support-pid", plain_overrides(), 0.1, 5e-6, "gauss-seidel").result
    e = []
    for h in (2.5e-4, 6.25e-5):
        r = simulate("leg-support-pid", tlm_overrides(h), 0.1, h, "gauss-seidel").result
        idx = np.searchsorted(r.time, ref.time[::200] - 1e-12)
        F, F_ref = r["cyl_hip.F_hydraulic"][idx], ref["cyl_hip.F_hydraulic"][::200]
        e.append(float(np.sqrt(np.mean((F - F_ref) ** 2)) / np.ptp(F_ref) * 100))
    assert e[0] < 0.5 and e[1] < 0.4 * e[0], e
