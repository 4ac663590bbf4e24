"""LoadCompensator through FMI against eq. 1-2 discretised with python-control."""
import math
import warnings

import control
import numpy as np
import pytest

from helpers import table_defaults

P = table_defaults("LoadCompensator")


def gc_continuous(K, Bp, KD, BpD, full):
    s = control.tf("s")
    g = P["Ap"] * s * (1 / (Bp * s + K) - 1 / (BpD * s + KD))
    if full:
        w, z = P["omega_mf"], P["zeta_mf"]
        g = g * (s / P["Kvf"] + 1) * (s * s / w ** 2 + 2 * z * s / w + 1) / (P["tau_f"] * s + 1) ** 3
    return control.minreal(g, verbose=False)


def drive(c, F, u_in=0.0):
    c.set("u_in", u_in)
    rows = []
    for f in F:
        c.set("F_meas", f)
        assert c.step(P["Ts"]) == 0
        rows.append(c.get("q_c", "u_c", "u_out", "Kq"))
    return np.array(rows)


@pytest.mark.parametrize("full", [False, True])
@pytest.mark.parametrize("load", [(5e5, 2.5e4), (2e6, 1e5)])
def test_compensation_flow_equals_tustin_discretised_eq2(raw_fmu, full, load):
    K, Bp = load
    c = raw_fmu("LoadCompensator", {"K": K, "Bp": Bp, "full_form": full})
    n = 300
    t = np.arange(n) * P["Ts"]
    F = 1000.0 + 500.0 * np.sin(2 * math.pi * 5 * t)
    r = drive(c, F)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gd = control.c2d(gc_continuous(K, Bp, P["K_D"], P["B_pD"], full), P["Ts"], "tustin")
        _, q = control.forced_response(gd, T=t, U=F)
    assert np.max(np.abs(r[:, 0] - q)) < 1e-7 * np.max(np.abs(q))
    # voltage = flow / (Ka Kxv Kq) with the flow gain of the edge the command opens
    pL = F / P["Ap"]
    ext = P["Kd"] * np.sqrt((P["ps"] - P["p0"] - pL) / 2)
    ret = P["Kd"] * np.sqrt((P["ps"] - P["p0"] + pL) / 2)
    kq = np.where(q / (P["Ka"] * P["Kxv"] * ext) >= 0, ext, ret)
    assert r[:, 3] == pytest.approx(kq, rel=1e-12)
    assert r[:, 1] == pytest.approx(r[:, 0] / (P["Ka"] * P["Kxv"] * kq), rel=1e-12)
    assert r[:, 2] == pytest.approx(r[:, 1], rel=1e-12)  # u_in = 0


@pytest.mark.parametrize("full", [False, True])
def test_rigid_load_is_dynamic_pressure_feedback(raw_fmu, full):
    """rigid_load: G3 = 0, q_c = -Ap s Gd F (times the valve inverse in the full form); Bp, K unused."""
    KD, BpD = 5e5, 5e4
    c = raw_fmu("LoadCompensator", {"rigid_load": True, "K_D": KD, "B_pD": BpD, "K": 1.0, "Bp": 1.0,
                                    "full_form": full})
    t = np.arange(300) * P["Ts"]
    F = 1000.0 + 500.0 * np.sin(2 * math.pi * 5 * t)
    r = drive(c, F)
    s = control.tf("s")
    g = -P["Ap"] * s / (BpD * s + KD)
    if full:
        w, z = P["omega_mf"], P["zeta_mf"]
        g = g * (s / P["Kvf"] + 1) * (s * s / w ** 2 + 2 * z * s / w + 1) / (P["tau_f"] * s + 1) ** 3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, q = control.forced_response(control.c2d(g, P["Ts"], "tustin"), T=t, U=F)
    assert np.max(np.abs(r[:, 0] - q)) < 1e-7 * np.max(np.abs(q))
    if not full:   # a rising force makes the piston yield: negative flow (retraction)
        assert r[5, 0] < 0.0


def test_desired_load_needs_no_compensation(raw_fmu):
    c = raw_fmu("LoadCompensator", {"K": P["K_D"], "Bp": P["B_pD"]})
    r = drive(c, np.linspace(0, 2000, 50), u_in=0.3)
    assert np.all(r[:, 1] == 0.0) and np.all(r[:, 2] == 0.3)


def test_disabled_passes_the_command_through(raw_fmu):
    c = raw_fmu("LoadCompensator", {"enabled": False})
    r = drive(c, np.linspace(0, 2000, 50), u_in=-0.7)
    assert np.all(r[:, 1] == 0.0) and np.all(r[:, 2] == -0.7)
    assert np.any(r[:, 0] != 0.0)  # the filter still runs (q_c is observable)


def test_softer_load_asks_for_more_flow_on_a_rising_force(raw_fmu):
    """Soft practical load: the piston must travel further than the desired load needs -> q_c > 0."""
    c = raw_fmu("LoadCompensator", {"K": 5e5, "Bp": 2.5e4})
    r = drive(c, np.linspace(0, 1000, 20))
    assert np.all(r[1:, 0] > 0)
