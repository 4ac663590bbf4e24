"""FeedbackLinearisation (paper 001 sec. IV.C) through FMI: the model's joint
acceleration against the LegMechanics FMU, F_q and G_q against finite
differences of the model along its own trajectory, the modified law (eq. 16)
against an independent numpy implementation, theoretical (eq. 13) vs modified,
the Table II parameter sets and the tuned defaults, bad input, and the closed
loop in the co-simulated ssp/systems/leg-position-fl (step and 1 Hz sine)."""
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from helpers import ROOT, table_defaults

P = table_defaults("FeedbackLinearisation")
LEG = table_defaults("LegMechanics")
FMI_ERROR = 3
HERE = Path(__file__).resolve().parent
SSV = ROOT / "components" / "feedback_linearisation" / "fl_theoretical.ssv"
SSV_T2 = ROOT / "components" / "feedback_linearisation" / "fl_table2_modified.ssv"
OUT = ("u_hip", "u_knee", "ddq_hip", "ddq_knee", "F_hip", "F_knee", "U_hip", "U_knee", "Uff_hip", "Uff_knee",
       "Vlin_hip", "Vlin_knee", "Fq_hip", "Fq_knee", "Gq_11", "Gq_12", "Gq_21", "Gq_22", "branch_hip",
       "branch_knee")
THEORETICAL = {"modified": False, "k1a": 10.0, "k1d": 2e4, "k1p": 7e5, "k2a": 10.0, "k2d": 1e3, "k2p": 1e7,
               "k_jerk_ref": 1.0}
TABLE2_MODIFIED = {"modified": True, "k1a": 0.0, "k1d": 0.5, "k1p": 19.0, "k2a": 0.0, "k2d": 0.02, "k2p": 75.0,
                   "k_jerk_ref": 1.0}
TUNED = {"modified": True, "k1a": 0.0, "k1d": 0.2, "k1p": 3.0, "k2a": 0.0, "k2d": 0.2, "k2p": 3.0,
         "k_jerk_ref": 0.0}


# ---------------------------------------------------------------- numpy model (independent of the C core)
class Model:
    def __init__(self, p):
        self.p = p
        self.Ap = math.pi / 4 * p["D_bore"] ** 2
        self.al = 1 - (p["d_rod"] / p["D_bore"]) ** 2
        self.kv = p["Kd"] * p["Ka"] * p["Kxv"]

    def joint(self, i):
        s = ("hip", "knee")[i]
        p = self.p
        return p[f"a_{s}"], p[f"b_{s}"], p[f"theta0_{s}"], p[f"L_retracted_{s}"], p[f"stroke_{s}"], p[f"damp_{s}"]

    def length_lever(self, i, q):
        a, b, th, *_ = self.joint(i)
        L = math.sqrt(a * a + b * b - 2 * a * b * math.cos(q + th))
        return L, a * b * math.sin(q + th) / L

    def B(self, q):
        p = self.p
        l1, m1, m2 = p["l_femur"], p["m_femur"], p["m_tibia"]
        d1, d2 = p["c_femur"] * l1, p["c_tibia"] * p["l_tibia"]
        I1, I2, c2 = p["I_femur"], p["I_tibia"], math.cos(q[1])
        b11 = I1 + m1 * d1 ** 2 + I2 + m2 * (l1 ** 2 + d2 ** 2 + 2 * l1 * d2 * c2)
        b12 = I2 + m2 * (d2 ** 2 + l1 * d2 * c2)
        return np.array([[b11, b12], [b12, I2 + m2 * d2 ** 2]])

    def accel(self, q, w, F):
        p = self.p
        l1, m1, m2 = p["l_femur"], p["m_femur"], p["m_tibia"]
        d1, d2, g = p["c_femur"] * l1, p["c_tibia"] * p["l_tibia"], p["g"]
        h = m2 * l1 * d2 * math.sin(q[1])
        cq = np.array([-h * (2 * w[0] * w[1] + w[1] ** 2), h * w[0] ** 2])
        s12 = math.sin(q[0] + q[1])
        G = np.array([g * (m1 * d1 + m2 * l1) * math.sin(q[0]) + g * m2 * d2 * s12, g * m2 * d2 * s12])
        r = np.array([self.length_lever(i, q[i])[1] for i in range(2)])
        damp = np.array([self.joint(i)[5] for i in range(2)])
        return np.linalg.solve(self.B(q), r * F - cq - G - damp * w)

    def force(self, pA, pB):
        return self.Ap * np.asarray(pA) - self.al * self.Ap * np.asarray(pB)

    def sq(self, dp):
        return dp / (dp * dp + self.p["dp_lam"] ** 2) ** 0.25

    def chamber(self, i, q, w, pA, pB, sgn):
        """VA, VB, v, QL, KqA, KqB of joint i for branch sgn."""
        p = self.p
        L, r = self.length_lever(i, q)
        _, _, _, Lret, stroke, _ = self.joint(i)
        x = min(max(L - Lret, 0.0), stroke)
        VA = p["V_hoseA"] + p["V_deadA"] + self.Ap * x
        VB = p["V_hoseB"] + p["V_deadB"] + self.al * self.Ap * (stroke - x)
        if sgn > 0:
            KqA, KqB = self.kv * self.sq(p["ps"] - pA), self.kv * self.sq(pB - p["p0"])
        else:
            KqA, KqB = self.kv * self.sq(pA - p["p0"]), self.kv * self.sq(p["ps"] - pB)
        return VA, VB, r * w, p["C_leak"] * (pA - pB), KqA, KqB

    def pressure_rates(self, q, w, pA, pB, sgn, U):
        beta = self.p["beta_eff"]
        dpA, dpB = np.zeros(2), np.zeros(2)
        for i in range(2):
            VA, VB, v, QL, KqA, KqB = self.chamber(i, q[i], w[i], pA[i], pB[i], sgn[i])
            dpA[i] = beta / VA * (KqA * U[i] - QL - self.Ap * v)
            dpB[i] = beta / VB * (-KqB * U[i] + QL + self.al * self.Ap * v)
        return dpA, dpB

    def FqGq(self, q, w, pA, pB, sgn):
        F = self.force(pA, pB)
        qdd = self.accel(q, w, F)
        beta, Ap, al = self.p["beta_eff"], self.Ap, self.al
        # jerk at constant F: a directional central difference along (qd, qdd), step 1e-6 s
        e = 1e-6
        J = (self.accel(q + e * w, w + e * qdd, F) - self.accel(q - e * w, w - e * qdd, F)) / (2 * e)
        r, fF, gF = np.zeros(2), np.zeros(2), np.zeros(2)
        for i in range(2):
            VA, VB, v, QL, KqA, KqB = self.chamber(i, q[i], w[i], pA[i], pB[i], sgn[i])
            r[i] = self.length_lever(i, q[i])[1]
            gF[i] = beta * (Ap * KqA / VA + al * Ap * KqB / VB)
            fF[i] = -beta * (Ap * (QL + Ap * v) / VA + al * Ap * (QL + al * Ap * v) / VB)
        Binv = np.linalg.inv(self.B(q))
        return qdd, J + Binv @ (r * fF), Binv @ np.diag(r * gF)

    def command(self, U):
        p = self.p
        kx, eps = p["Ka"] * p["Kxv"], p["u_eps"]
        up, un = p["overlap_pos"] / kx, p["overlap_neg"] / kx
        if U > eps:
            u = U + up
        elif U < -eps:
            u = U - un
        elif U >= 0:
            u = U * (1 + up / eps)
        else:
            u = U * (1 + un / eps)
        return min(max(u, p["u_min"]), p["u_max"])


def state(q, w, pA, pB, ref=None):
    ref = q if ref is None else ref
    return {"q_ref_hip": ref[0], "q_ref_knee": ref[1], "q_hip": q[0], "q_knee": q[1], "dq_hip": w[0],
            "dq_knee": w[1], "pA_hip": pA[0], "pB_hip": pB[0], "pA_knee": pA[1], "pB_knee": pB[1]}


def one_sample(raw_fmu, inputs, params=None):
    f = raw_fmu("FeedbackLinearisation", params)
    assert f.status == 0, f.log
    for k, v in inputs.items():
        assert f.set(k, v) == 0
    assert f.step(P["Ts"]) == 0, f.log
    return dict(zip(OUT, f.get(*OUT)))


Q0, W0 = np.array([0.5, -1.0]), np.array([0.8, -1.2])
PA0, PB0 = np.array([9.0e6, 5.0e6]), np.array([7.0e6, 9.5e6])


# ---------------------------------------------------------------- (1) acceleration = LegMechanics
def test_model_acceleration_equals_leg_mechanics(raw_fmu):
    m = Model(P)
    F = m.force(PA0, PB0)
    h = 1e-5
    leg = raw_fmu("LegMechanics", {"q_hip_start": Q0[0], "q_knee_start": Q0[1], "dq_hip_start": W0[0],
                                   "dq_knee_start": W0[1], "solver_rtol": 1e-10})
    assert leg.status == 0, leg.log
    leg.set("F_hip", F[0])
    leg.set("F_knee", F[1])
    assert leg.step(h) == 0, leg.log
    acc_leg = (np.array(leg.get("dq_hip", "dq_knee")) - W0) / h
    y = one_sample(raw_fmu, state(Q0, W0, PA0, PB0))
    acc = np.array([y["ddq_hip"], y["ddq_knee"]])
    assert np.allclose([y["F_hip"], y["F_knee"]], F, rtol=1e-12)
    assert np.all(np.abs(acc - acc_leg) <= 0.01 * np.abs(acc_leg)), (acc, acc_leg)
    # the model's defaults are the plant's
    for k in ("l_femur", "m_femur", "m_tibia", "c_femur", "c_tibia", "I_femur", "I_tibia", "g", "damp_hip",
              "a_hip", "b_hip", "theta0_hip", "L_retracted_hip", "a_knee", "theta0_knee", "stroke_knee"):
        assert P[k] == LEG[k], k


# ---------------------------------------------------------------- (2) F_q, G_q consistent with the model
@pytest.mark.parametrize("ref_offset", [0.05, -0.05])
def test_Fq_Gq_predict_the_models_jerk(raw_fmu, ref_offset):
    m = Model(P)
    inp = state(Q0, W0, PA0, PB0, ref=Q0 + ref_offset)
    y = one_sample(raw_fmu, inp)
    sgn = np.array([y["branch_hip"], y["branch_knee"]])
    assert np.all(np.sign([y["U_hip"], y["U_knee"]]) == sgn)
    Fq = np.array([y["Fq_hip"], y["Fq_knee"]])
    Gq = np.array([[y["Gq_11"], y["Gq_12"]], [y["Gq_21"], y["Gq_22"]]])
    assert Gq[0, 0] > 0 and Gq[1, 1] > 0      # a positive U raises its own joint's jerk
    U = sgn * np.array([1.3, 0.7])             # a command on the branch the FMU used
    qdd = np.array([y["ddq_hip"], y["ddq_knee"]])
    dpA, dpB = m.pressure_rates(Q0, W0, PA0, PB0, sgn, U)
    dt = 1e-6

    def ddq_at(s):
        yy = one_sample(raw_fmu, state(Q0 + s * dt * W0, W0 + s * dt * qdd, PA0 + s * dt * dpA, PB0 + s * dt * dpB))
        return np.array([yy["ddq_hip"], yy["ddq_knee"]])

    jerk_fd = (ddq_at(1) - ddq_at(-1)) / (2 * dt)
    jerk = Fq + Gq @ U
    assert np.allclose(jerk, jerk_fd, rtol=1e-4, atol=1e-4 * np.max(np.abs(jerk_fd))), (jerk, jerk_fd)
    # and against the numpy model
    _, Fq_np, Gq_np = m.FqGq(Q0, W0, PA0, PB0, sgn)
    assert np.allclose(Fq, Fq_np, rtol=1e-6, atol=1e-6 * np.max(np.abs(Fq_np)))
    assert np.allclose(Gq, Gq_np, rtol=1e-12, atol=1e-12 * np.max(np.abs(Gq_np)))


# ---------------------------------------------------------------- (3) modified law = numpy
def run_samples(f, inputs_seq):
    ys = []
    for inp in inputs_seq:
        for k, v in inp.items():
            assert f.set(k, v) == 0
        assert f.step(P["Ts"]) == 0, f.log
        ys.append(dict(zip(OUT, f.get(*OUT))))
    return ys


def law_numpy(m, p, q, w, pA, pB, refs, prev_sgn, modified):
    Ts = p["Ts"]
    r0, r1, r2, r3 = refs          # newest first
    vr, ar = (r0 - r1) / Ts, (r0 - 2 * r1 + r2) / Ts ** 2
    jr = (r0 - 3 * r1 + 3 * r2 - r3) / Ts ** 3
    ka = np.array([p["k1a"], p["k2a"]])
    kd = np.array([p["k1d"], p["k2d"]])
    kp = np.array([p["k1p"], p["k2p"]])

    def U_for(sgn):
        qdd, Fq, Gq = m.FqGq(q, w, pA, pB, sgn)
        V = p["k_jerk_ref"] * jr + ka * (ar - qdd) + kd * (vr - w) + kp * (r0 - q)
        Uff = np.linalg.solve(Gq, -Fq)
        U = Uff + V if modified else np.linalg.solve(Gq, -Fq + V)
        return U, Uff, V

    U, Uff, V = U_for(prev_sgn)
    s2 = np.where(U > 0, 1.0, np.where(U < 0, -1.0, prev_sgn))
    if np.any(s2 != prev_sgn):
        U, Uff, V = U_for(s2)
    return U, Uff, V


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_modified_law_equals_numpy(raw_fmu, seed):
    rng = np.random.default_rng(seed)
    m = Model(P)
    q = np.array([rng.uniform(0.0, 1.2), rng.uniform(-1.5, -0.3)])
    w = rng.uniform(-1.5, 1.5, 2)
    pA = rng.uniform(2e6, 1.4e7, 2)
    pB = rng.uniform(2e6, 1.4e7, 2)
    t = np.arange(4) * P["Ts"]
    ref = [q + 0.05 * rng.normal(size=2) + 0.2 * np.sin(2 * np.pi * 0.2 * tk + rng.uniform(0, 6, 2)) for tk in t]
    f = raw_fmu("FeedbackLinearisation")
    ys = run_samples(f, [state(q, w, pA, pB, ref=r) for r in ref])
    y = ys[-1]
    prev = np.sign([ys[-2]["U_hip"], ys[-2]["U_knee"]])
    U, Uff, V = law_numpy(m, P, q, w, pA, pB, ref[::-1], prev, modified=True)
    assert np.allclose([y["Vlin_hip"], y["Vlin_knee"]], V, rtol=1e-9, atol=1e-9 * np.max(np.abs(V)))
    assert np.allclose([y["Uff_hip"], y["Uff_knee"]], Uff, rtol=1e-6, atol=1e-6 * np.max(np.abs(Uff)))
    assert np.allclose([y["U_hip"], y["U_knee"]], U, rtol=1e-6, atol=1e-6 * np.max(np.abs(U)))
    assert y["u_hip"] == pytest.approx(m.command(y["U_hip"]), rel=1e-14, abs=1e-14)
    assert y["u_knee"] == pytest.approx(m.command(y["U_knee"]), rel=1e-14, abs=1e-14)
    # the first samples: reference derivatives are zero (ddq still from the model, k_a = 0 here)
    y0 = ys[0]
    assert y0["Vlin_hip"] == pytest.approx(P["k1p"] * (ref[0][0] - q[0]) - P["k1d"] * w[0], rel=1e-12)


def test_overlap_inverse_and_saturation():
    m = Model(P)
    kx = P["Ka"] * P["Kxv"]
    assert m.command(2.0) == pytest.approx(2.0 + P["overlap_pos"] / kx)       # + 1 V
    assert m.command(-2.0) == pytest.approx(-2.0 - P["overlap_neg"] / kx)     # - 1.1 V
    assert m.command(50.0) == P["u_max"] and m.command(-50.0) == P["u_min"]


# ---------------------------------------------------------------- (4) theoretical vs modified
@pytest.mark.parametrize("gains", ["theoretical", "modified"])
def test_theoretical_and_modified_differ_as_eq13_vs_eq16(raw_fmu, gains):
    rng = np.random.default_rng(7)
    q = np.array([0.4, -0.9])
    w = np.array([0.3, -0.5])
    k = THEORETICAL if gains == "theoretical" else TABLE2_MODIFIED   # both of Table II's gain sets
    seq = [state(q, w, PA0, PB0, ref=q + 1e-3 * rng.normal(size=2) * (j + 1)) for j in range(4)]
    yt = run_samples(raw_fmu("FeedbackLinearisation", {**k, "modified": False}), seq)[-1]
    ym = run_samples(raw_fmu("FeedbackLinearisation", {**k, "modified": True}), seq)[-1]
    assert (yt["branch_hip"], yt["branch_knee"]) == (ym["branch_hip"], ym["branch_knee"])
    Gq = np.array([[yt["Gq_11"], yt["Gq_12"]], [yt["Gq_21"], yt["Gq_22"]]])
    V = np.array([yt["Vlin_hip"], yt["Vlin_knee"]])
    for n in ("Uff_hip", "Uff_knee", "Vlin_hip", "Vlin_knee", "Fq_hip", "Gq_11", "ddq_hip"):
        assert yt[n] == ym[n], n
    diff = np.array([yt["U_hip"] - ym["U_hip"], yt["U_knee"] - ym["U_knee"]])
    expect = np.linalg.solve(Gq, V) - V
    assert np.allclose(diff, expect, rtol=1e-9, atol=1e-9 * np.max(np.abs(expect)))


def read_ssv(path):
    """The set's root element (its name and version) and its values, read by hydroleg's one reader."""
    from hydroleg.ssp.reader import read_ssv as values
    return ET.parse(path).getroot(), values(path)


def test_theoretical_parameter_set_is_table_II():
    root, vals = read_ssv(SSV)
    assert root.get("name") == "theoretical" and root.get("version") == "1.0"
    assert vals == THEORETICAL


def test_table2_modified_parameter_set_is_table_II_literal():
    root, vals = read_ssv(SSV_T2)
    assert root.get("name") == "table2_modified" and root.get("version") == "1.0"
    assert vals == TABLE2_MODIFIED


def test_defaults_are_the_tuned_modified_set():
    assert P["modified"] == 1.0
    assert {k: P[k] for k in TUNED if k != "modified"} == {k: v for k, v in TUNED.items() if k != "modified"}
    assert P["Ts"] == 1e-3 and P["u_max"] == 10.0 and P["u_min"] == -10.0
    # the system binds the same set explicitly
    _, vals = read_ssv(ROOT / "ssp" / "systems" / "leg-position-fl" / "fl.ssv")
    assert {k: vals[k] for k in TUNED} == TUNED and vals["Ts"] == 1e-3


# ---------------------------------------------------------------- (5) bad input
@pytest.mark.parametrize("name", ["q_hip", "dq_knee", "pA_knee", "q_ref_hip"])
def test_nan_input_is_fmi2Error_naming_it(raw_fmu, name):
    f = raw_fmu("FeedbackLinearisation")
    assert f.set(name, float("nan")) == 0
    assert f.step(1e-3) == FMI_ERROR
    msg = [mm for s, mm in f.log if s == FMI_ERROR][-1]
    assert name in msg, f.log


@pytest.mark.parametrize("name,value", [("m_femur", 0.0), ("m_tibia", -1.0), ("Ts", 0.0), ("Ts", -1e-3),
                                        ("I_femur", 0.0), ("beta_eff", 0.0)])
def test_bad_parameter_is_fmi2Error_naming_it(raw_fmu, name, value):
    f = raw_fmu("FeedbackLinearisation", init=False)
    assert f.set(name, value) == FMI_ERROR
    msg = [mm for s, mm in f.log if s == FMI_ERROR][-1]
    assert name in msg, f.log


@pytest.mark.parametrize("params,name", [({"d_rod": 0.02}, "d_rod"), ({"p0": 2e7}, "p0")])
def test_cross_check_fails_at_initialisation(raw_fmu, params, name):
    f = raw_fmu("FeedbackLinearisation", params)
    assert f.status == FMI_ERROR
    assert any(name in mm for s, mm in f.log if s == FMI_ERROR), f.log


# ---------------------------------------------------------------- (6) closed loop, co-simulated
# ssp/systems/leg-position-fl: 1 ms controller, 30 Hz Butterworth on the angles, valves with solenoid
# lag and spool, transmission lines, asymmetric cylinders with Stribeck friction, 2-DOF leg; Jacobi,
# 0.25 ms.  Figures measured with the tuned defaults (README "Closed loop"), asserted with a margin.
@pytest.fixture(scope="module")
def fl_step():
    from hydroleg.ssp.experiments.common import simulate
    return simulate("leg-position-fl", {}, 1.5, 2.5e-4, "jacobi").result


def step_of(r):
    from hydroleg.ssp.experiments.leg import step_specs
    out = {}
    for j in ("hip", "knee"):
        ref = r[f"ref_{j}.y"]
        out[j] = step_specs(r.time, r[f"leg.q_{j}"], 0.1, ref[0], ref[-1])
    return out


def test_closed_loop_step_meets_the_specs(fl_step):
    s = step_of(fl_step)
    # measured: hip rise 0.090 s, settling 0.152 s, overshoot 0.0 %; knee 0.074 s, 0.116 s, 0.0 %
    for j, (rise, settle) in {"hip": (0.11, 0.18), "knee": (0.09, 0.14)}.items():
        assert s[j]["rise_time_s"] < rise, (j, s[j])
        assert s[j]["settling_time_s"] < settle, (j, s[j])
        assert s[j]["overshoot_pct"] < 2.0, (j, s[j])
    for j in ("hip", "knee"):       # the goal: rise <= 0.3 s, settling <= 0.5 s, overshoot <= 10 %
        assert s[j]["rise_time_s"] <= 0.3 and s[j]["settling_time_s"] <= 0.5 and s[j]["overshoot_pct"] <= 10.0


def test_closed_loop_sine_beats_the_pid():
    from hydroleg.ssp.experiments import RunContext
    from hydroleg.ssp.experiments.leg import _sine_run
    res, _, _ = _sine_run(RunContext(), "leg-position-fl", 1.0, "jacobi", 2.5e-4)
    # measured: RMS 1.074 / 1.100 deg, phase -3.20 / -3.32 deg (the angle leads the reference by ~3 deg);
    # the tuned PID (leg-position): 3.63 / 2.74 deg RMS, 14.6 / 11.0 deg phase delay
    for j, pid_rms, pid_phase in (("hip", 3.63, 14.6), ("knee", 2.74, 11.0)):
        assert res[j]["rms_error_deg"] < 1.25, (j, res[j])
        assert res[j]["rms_error_deg"] < pid_rms
        assert -4.5 < res[j]["phase_deg"] < 0.5 * pid_phase, (j, res[j])


def test_table2_literal_gains_do_not_track():
    """The documented reading: Table II's modified set as SI volts is unstable-ish on this plant (knee
    k_p/k_d = 3750 rad/s; measured 99 / 153 % overshoot, never settles)."""
    from hydroleg.ssp.experiments.common import simulate
    r = simulate("leg-position-fl", {f"fl.{k}": v for k, v in TABLE2_MODIFIED.items()}, 0.6, 2.5e-4, "jacobi").result
    s = step_of(r)
    assert s["hip"]["overshoot_pct"] > 50 and s["knee"]["overshoot_pct"] > 50, s
