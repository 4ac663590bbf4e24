"""Paper 000's force-loop controllers through FMI: FlowCompensator, VelocityCompensator, IMC,
ImprovedIMC, and the least-squares identification of the IMC's model."""
import math

import numpy as np
import pytest
from scipy.signal import lfilter

from helpers import table_defaults

from hydroleg.ssp.tools.identify_imc import fit_first_order

FLC = table_defaults("FlowCompensator")
KQ0 = FLC["Kd"] * FLC["Ka"] * FLC["Kxv"] * math.sqrt(FLC["dp_ref"])
N, PS, P0 = FLC["n"], FLC["ps"], FLC["p0"]


def steady_pressures(pL, extending):
    """Chamber pressures of the asymmetric cylinder moving steadily at load pressure pL = pA - n pB
    (Q_B = n Q_A through matched edges): the state the compensator's formula assumes."""
    if extending:
        dp = (PS - pL - N * P0) / (1 + N ** 3)
        return PS - dp, P0 + N * N * dp
    dp = (N * PS + pL - P0) / (1 + N ** 3)
    return P0 + dp, PS - N * N * dp


@pytest.mark.parametrize("u_c", [2.0, 0.7, -0.7, -2.0])
@pytest.mark.parametrize("pL", [-3e6, 0.0, 4e6, 9e6])
def test_flow_compensator_makes_the_valve_a_constant_flow_gain(raw_fmu, u_c, pL):
    """FlowCompensator -> proportional ServoValve (dead band, solenoid, spool): the steady flow into
    A is Kq0 u_c at every load pressure and in both directions, and B carries n times it."""
    from test_servo_valve import proportional_set
    pA, pB = steady_pressures(pL, u_c > 0)
    flc = raw_fmu("FlowCompensator")
    for k, v in (("u_c", u_c), ("pA", pA), ("pB", pB)):
        flc.set(k, v)
    assert flc.step(1e-3) == 0
    u = flc.get("u")
    valve = raw_fmu("ServoValve", proportional_set())
    valve.run({"u": u, "pA": pA, "pB": pB}, 0.08, 1e-3)          # spool settled
    qA, qB = valve.get("qA", "qB")
    assert qA == pytest.approx(KQ0 * u_c, rel=2e-3)
    assert -qB == pytest.approx(N * qA, rel=2e-3)
    assert flc.get("pL") == pytest.approx(pL, abs=1.0)


def test_without_compensation_the_flow_gain_depends_on_the_load(raw_fmu):
    """The same command without the compensator (dead band only): flow falls with the load pressure."""
    from test_servo_valve import proportional_set
    flows = []
    for pL in (0.0, 9e6):
        pA, pB = steady_pressures(pL, True)
        valve = raw_fmu("ServoValve", proportional_set())
        valve.run({"u": 2.0 + FLC["u_db_pos"], "pA": pA, "pB": pB}, 0.08, 1e-3)
        flows.append(valve.get("qA"))
    assert flows[1] < 0.75 * flows[0]


def test_velocity_compensator_adds_the_motion_flow(raw_fmu):
    vc = raw_fmu("VelocityCompensator")
    A1 = table_defaults("VelocityCompensator")["A1"]
    for u_in, v in ((0.0, 0.05), (1.5, -0.02), (-0.3, 0.0)):
        vc.set("u_in", u_in)
        vc.set("v_piston", v)
        assert vc.step(1e-3) == 0
        u_out, u_v, kq0 = vc.get("u_out", "u_v", "Kq0")
        assert kq0 == pytest.approx(KQ0, rel=1e-12)        # the same compensated gain as the FLC
        assert u_v * kq0 == pytest.approx(A1 * v, rel=1e-12, abs=1e-18)   # the flow A1 v
        assert u_out == pytest.approx(u_in + u_v, rel=1e-12, abs=1e-15)


# ------------------------------------------------------------------------ IMC
IMC = table_defaults("IMC")


def _run_imc(raw_fmu, model, r, plant_K, plant_tau, d=0.0, params=None):
    """Close the loop around an exact discrete first-order plant y_{k+1} = a y_k + K (1-a) u_k (+ d)."""
    f = raw_fmu(model, params or {})
    Ts = IMC["Ts"]
    a = math.exp(-Ts / plant_tau)
    x, ys, us = 0.0, [], []
    for rk in r:
        y = x + d
        f.set("F_ref", rk)
        f.set("F_meas", y)
        assert f.step(Ts) == 0
        u = f.get("u")
        ys.append(y)
        us.append(u)
        x = a * x + plant_K * (1 - a) * u
    return np.array(ys), np.array(us)


def test_imc_with_a_perfect_model_tracks_with_the_filter_dynamics_only(raw_fmu):
    r = np.r_[np.zeros(20), 300.0 * np.ones(200)]
    y, u = _run_imc(raw_fmu, "IMC", r, IMC["K_m"], IMC["tau_m"])
    a_l = math.exp(-IMC["Ts"] / IMC["lambda"])
    w = lfilter([1 - a_l], [1, -a_l], r)            # F(z) on the reference, from rest
    assert np.max(np.abs(y[1:] - w[:-1])) < 1e-9 * 300.0   # y_{k+1} = w_k
    assert np.max(np.abs(u)) < IMC["u_max"]             # not saturated: the linear law


def test_imc_rejects_a_constant_disturbance_and_model_error(raw_fmu):
    r = np.r_[np.zeros(20), 300.0 * np.ones(600)]
    y, _ = _run_imc(raw_fmu, "IMC", r, 1.25 * IMC["K_m"], 0.8 * IMC["tau_m"], d=80.0)
    assert y[-1] == pytest.approx(300.0, abs=0.05)      # IMC has integral action through d_hat


def test_improved_imc_with_epsilon_one_is_the_imc(raw_fmu):
    r = 200.0 * np.sin(2 * math.pi * 5 * np.arange(300) * IMC["Ts"])
    y1, u1 = _run_imc(raw_fmu, "IMC", r, IMC["K_m"], IMC["tau_m"])
    y2, u2 = _run_imc(raw_fmu, "ImprovedIMC", r, IMC["K_m"], IMC["tau_m"], params={"epsilon": 1.0})
    assert np.array_equal(u1, u2)


def _lag_deg(t, r, y, f):
    s, c = np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t)
    ph = lambda x: math.atan2(x @ c, x @ s)   # noqa: E731
    return math.degrees(ph(r) - ph(y))


@pytest.mark.parametrize("eps", [0.2, 0.5])
def test_improved_imc_lag_follows_the_prefilter(raw_fmu, eps):
    """Perfect model: the reference reaches the output through G_a2^-1 F (about 1/(eps lambda s + 1))
    plus one sample: the lag at 8 Hz is that of the documented discrete chain (hl_imc.h), computed
    here from its z-transfer function, and well below the IMC's."""
    Ts, lam, f = IMC["Ts"], IMC["lambda"], 8.0
    k = np.arange(1000)
    r = 200.0 * np.sin(2 * math.pi * f * k * Ts)
    y_imc, _ = _run_imc(raw_fmu, "IMC", r, IMC["K_m"], IMC["tau_m"])
    y, _ = _run_imc(raw_fmu, "ImprovedIMC", r, IMC["K_m"], IMC["tau_m"], params={"epsilon": eps})
    t, win = k * Ts, k >= 500
    z = np.exp(1j * 2 * math.pi * f * Ts)
    a_l, a_e = math.exp(-Ts / lam), math.exp(-Ts / (eps * lam))
    H = (1 / z) * (1 - a_l) / (1 - a_l / z) * (1 / eps + (1 - 1 / eps) * (1 - a_e) / (1 - a_e / z))
    expected = -math.degrees(np.angle(H))
    assert expected < math.degrees(math.atan(2 * math.pi * f * lam))   # the prefilter removes lag
    assert _lag_deg(t[win], r[win], y[win], f) == pytest.approx(expected, abs=0.05)
    assert _lag_deg(t[win], r[win], y[win], f) < _lag_deg(t[win], r[win], y_imc[win], f) - 5.0


def test_imc_bad_parameters_and_inputs_are_fmi2Error(raw_fmu):
    f = raw_fmu("IMC", {"tau_m": -1.0})
    assert f.status == 3 and any("tau_m" in m for s, m in f.log)
    g = raw_fmu("ImprovedIMC", {"epsilon": 1.5})
    assert g.status == 3 and any("epsilon" in m for s, m in g.log)
    h = raw_fmu("FlowCompensator")
    h.set("pA", math.nan)
    assert h.step(1e-3) == 3 and any("pA" in m for s, m in h.log)


# ------------------------------------------------------------- identification
def test_identification_recovers_a_known_first_order_plant():
    rng = np.random.default_rng(1)
    Ts, K, tau, off = 1e-3, 850.0, 0.015, 40.0
    n = 4000
    u = np.repeat(rng.choice([-1.0, 1.0], n // 50), 50) * 0.8        # PRBS-like steps of 50 ms
    a = math.exp(-Ts / tau)
    y = np.empty(n)
    y[0] = off
    for k in range(n - 1):
        y[k + 1] = a * (y[k] - off) + K * (1 - a) * u[k] + off
    y_noisy = y + rng.normal(0.0, 0.5, n)
    fit = fit_first_order(u, y_noisy, Ts)
    assert fit["K"] == pytest.approx(K, rel=0.01)
    assert fit["tau"] == pytest.approx(tau, rel=0.03)
    assert fit["offset"] == pytest.approx(off, abs=2.0)
    assert fit["simulation_nrmse_pct"] < 1.0


def test_identification_refuses_what_is_not_a_stable_lag():
    with pytest.raises(ValueError, match="stable"):
        fit_first_order(np.ones(100), np.arange(100.0) ** 2, 1e-3)


def test_mode_switch_blends_with_a_first_order_lag(raw_fmu):
    """w follows the contact through exp(-h / T_blend); u is the convex blend of the two commands."""
    p = table_defaults("ModeSwitch")
    f = raw_fmu("ModeSwitch")
    f.set("u_swing", 2.0)
    f.set("u_support", -1.0)
    h = 1e-3
    f.set("contact", 1.0)
    for k in range(1, 11):
        assert f.step(h) == 0
        w = 1.0 - math.exp(-k * h / p["T_blend"])
        assert f.get("w") == pytest.approx(w, rel=1e-12)
        assert f.get("u") == pytest.approx((1 - w) * 2.0 + w * -1.0, rel=1e-12)
    f.set("contact", 0.2)                                   # below contact_level: back to swing
    w0 = f.get("w")
    assert f.step(h) == 0
    assert f.get("w") == pytest.approx(w0 * math.exp(-h / p["T_blend"]), rel=1e-12)
