"""Valve <-> cylinder coupling: transmission-line (TLM) ports stay stable and accurate at
communication steps where plain exchange of pressures and flows fails.

Reference: plain exchange at 20 us (the lumped model, converged).  Scenario: the
proportional valve (paper 001 set) driven by an 8 V, 3 Hz sine into a cylinder whose
rod is moved sinusoidally (2 mm, 1 Hz), 0.2 s."""
import math

import numpy as np
import pytest

from conftest import RawFMU
from ssp.reader import read_ssv

VALVE = read_ssv("ssp/parameter_sets/servo_valve_proportional.ssv")
V_HOSE, BETA = 2e-6, 8e8     # the cylinder's default hose volume and bulk modulus


def run(mode, h, stop=0.2, u_amp=8.0, x_amp=0.002):
    cyl_p, vp = {}, dict(VALVE)
    if mode == "tlm":
        Zc = BETA * h / V_HOSE           # the line carries the hose volume; delay = h
        cyl_p = {"tlm": True, "Zc_A": Zc, "Zc_B": Zc, "V_hoseA": 0.0, "V_hoseB": 0.0}
        vp.update(tlm=True, Zc_A=Zc, Zc_B=Zc)
    cyl = RawFMU("AsymmetricCylinder", cyl_p, instance="cyl")
    pA0, pB0 = cyl.get("pA", "pB")
    vp.update(pA=pA0, pB=pB0)            # the valve's start values: the line at rest
    val = RawFMU("ServoValve", vp, instance="valve")
    assert cyl.status == 0 and val.status == 0
    rows = []
    try:
        for k in range(int(round(stop / h))):
            t = k * h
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
            assert val.step(h) == 0 and cyl.step(h) == 0
            val.t = cyl.t
            rows.append([t + h] + cyl.get("pA", "pB", "F_hydraulic"))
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
