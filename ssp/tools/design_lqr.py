"""Reproducible LQR design of the LQR component (paper 001, section IV.B, Fig. 5).

    python ssp/tools/design_lqr.py          # prints the designs, writes lqr_design.json, lqr_full_state.ssv
    python ssp/tools/design_lqr.py --toml   # also prints the gain lines of LQR.toml

Reduced 6th-order linear model of the leg + two cylinders + two proportional
valves (valve spool and solenoid dynamics neglected, as in the paper), built
from the component parameter tables (no number of the plant is typed here):

  components/leg_mechanics/LegMechanics.toml            B(q), G(q), lever arms, damping
  components/asymmetric_cylinder/AsymmetricCylinder.toml Ap, alpha, volumes, beta_eff, b_v
  ssp/parameter_sets/servo_valve_proportional.ssv       Ka, Kxv, Kd, ps, p0, dp_lam
  (ServoValve.toml for anything the set does not override)

State X = [q_hip, q_knee, dq_hip, dq_knee, F_hip, F_knee] (F = Ap pA - alpha Ap pB,
the cylinders' F_hydraulic), input U = [u_hip, u_knee] (valve voltages), both as
deviations from the operating point (OPERATING_POINT below: at rest, gravity
held by F0 = G(q0)/r(q0), valves at null, chamber pressures at their
load-holding values).  Control law u = -K_s (X - X_ref) - K_i z, z' = q - q_ref
(two integrators, Fig. 5).  Two designs, both with control.lqr:

- the FMU's default gains (LQR.toml): LQR on the slow subsystem of the reduced
  model (singular perturbation, dq and F fast: the actuators are velocity sources),
  states [q, z], so gains on q and z only; the angle weight is the largest of a
  ladder whose check model meets the paper's step specs with 6 dB gain margin;
- the full-state design (lqr_full_state.ssv): LQR on all 6 states + z, the paper's
  structure, with weights that keep it stable on the check model.

Both are checked on a 28-state sampled check model (full_loop: + solenoid, first
stage and spool of each valve, the system's 30 Hz Butterworth on q with dq its
difference quotient, Ts = 1 ms, the co-simulation's latencies).  The README of
this folder explains every term and assumption.
"""
from __future__ import annotations

import json
import math
import sys

import numpy as np

from hydroleg.fmus import paths, table
from hydroleg.ssp.reader import read_ssv
from hydroleg.ssp.references.leg_model import LegModel

ROOT = paths.ROOT
LQR_DIR = paths.COMPONENTS / "lqr"             # what the design writes: the LQR component's data
VALVE_SSV = paths.PARAMETER_SETS / "servo_valve_proportional.ssv"
JSON_OUT = LQR_DIR / "lqr_design.json"

# ---- the design choices (documented in README.md) ---------------------------
OPERATING_POINT = {"q_hip": math.radians(30.0), "q_knee": math.radians(-60.0)}
U_MAX = 10.0          # V, valve command range (saturation of the FMU)
Ts = 1.0e-3           # s, sample time of the FMU (used for the sampled-loop check)
# Weights (J = int x'Q x + u'R u dt, in V^2 s): R = 1/(1 V)^2; Q_q = 1/e_q^2 with e_q = 0.5 rad the
# angle error that costs as much as 1 V of valve command, Q_z = 1/e_z^2 with e_z = 2 rad s of
# integrated error; no weight on velocity and force (any weight there raises the velocity and force
# gains, and these, through the valve's lag and the 30 Hz feedback filter, destabilise the 184 rad/s
# hydraulic mode of the sampled loop: README).  Chosen from a scan (README) on the sampled loop with
# the valve and the filter (full_loop below): dominant poles -10.7 / -10.9 1/s, well below the valve's
# 220 rad/s; gain margin 1.58; the paper's step specs met with margin, linear and co-simulated.
Q_DIAG = {"q": 4.0, "dq": 0.0, "F": 0.0, "z": 0.25}      # 1/rad^2, s^2/rad^2, 1/N^2, 1/(rad s)^2 (x V^2)
R_DIAG = 1.0                                              # 1/V^2 (x V^2)
# The default gains (README "Design"): LQR on the slow subsystem of the reduced model (q and the
# integrators; dq and F fast, singular perturbation), so no velocity and no force feedback.
# Q_q = 1/e_q^2 is the largest on this ladder whose check model (full_loop) meets the paper's step
# specs with a gain margin of at least GAIN_MARGIN_MIN; Q_z = 1/e_z^2 with e_z = 1 rad s.
E_Q_LADDER = (1 / 2, 1 / 3, 1 / 4, 1 / 5, 1 / 6)        # rad of angle error that costs 1 V
Q_Z_SLOW = 1.0                                            # 1/(rad s)^2 (x V^2)
GAIN_MARGIN_MIN = 2.0                                     # 6 dB
H_COMM = 2.5e-4       # s, communication step of leg-position-lqr (Jacobi): the latencies of full_loop
FILTER_SSV = paths.SYSTEMS / "leg-position-lqr" / "filter.ssv"
SPECS = {"rise_80": 0.3, "settling_5": 0.5, "overshoot": 10.0}   # paper 001, section IV.A
STATE_NAMES = ["q_hip", "q_knee", "dq_hip", "dq_knee", "F_hip", "F_knee"]


# ---- parameters from the tables ---------------------------------------------
def parameters() -> dict:
    valve = {**table.defaults("ServoValve"), **read_ssv(VALVE_SSV)}
    filt = {**table.defaults("ButterworthFilter"), **read_ssv(FILTER_SSV)}
    return {"leg": table.defaults("LegMechanics"), "cyl": table.defaults("AsymmetricCylinder"),
            "valve": valve, "filter": filt}


# ---- the leg: the one Python leg model (hydroleg.ssp.references.leg_model) -----
def inertia(leg: dict, q) -> np.ndarray:
    return LegModel(leg).inertia_matrix(q)


def gravity(leg: dict, q) -> np.ndarray:
    return LegModel(leg).gravity_vector(q)


def lever(leg: dict, i: int, qi: float) -> float:
    return LegModel(leg).lever(i, qi)


def piston_position(leg: dict, i: int, qi: float) -> float:
    return LegModel(leg).piston(i, qi, 0.0)[0]


def leg_rhs(leg: dict, s, F) -> np.ndarray:
    """d/dt [q1, q2, w1, w2] of leg_mechanics.c inside the joint limits."""
    return LegModel(leg).rhs(s, F)


def _jacobian(f, x0, h=1e-6):
    x0 = np.asarray(x0, float)
    cols = []
    for k in range(len(x0)):
        e = np.zeros_like(x0)
        e[k] = h
        cols.append((np.asarray(f(x0 + e)) - np.asarray(f(x0 - e))) / (2 * h))
    return np.array(cols).T


# ---- valve and cylinder -----------------------------------------------------
def sqrt_reg(dp, dp_lam):
    """hl_sqrt_reg of components/common/hl_valve.c."""
    return dp / np.sqrt(np.sqrt(dp * dp + dp_lam * dp_lam))


def holding_pressures(F: float, Ap: float, alpha: float, ps: float, p0: float) -> tuple[float, float]:
    """Chamber pressures that hold F with the valve just open on the extending side.

    Steady slow motion (v -> 0+) through the edges P->A and B->T of one opening a:
    Kd a sqrt(ps - pA) = Ap v and Kd a sqrt(pB - p0) = alpha Ap v give
    pB - p0 = alpha^2 (ps - pA); with Ap pA - alpha Ap pB = F:
    pA = (F/Ap + alpha p0 + alpha^3 ps) / (1 + alpha^3)."""
    pA = (F / Ap + alpha * p0 + alpha ** 3 * ps) / (1.0 + alpha ** 3)
    pB = p0 + alpha ** 2 * (ps - pA)
    return pA, pB


def operating_point(par: dict) -> dict:
    leg, cyl, val = par["leg"], par["cyl"], par["valve"]
    q0 = np.array([OPERATING_POINT["q_hip"], OPERATING_POINT["q_knee"]])
    Ap = math.pi / 4.0 * cyl["D_bore"] ** 2
    alpha = (cyl["D_bore"] ** 2 - cyl["d_rod"] ** 2) / cyl["D_bore"] ** 2
    G0 = gravity(leg, q0)
    r0 = np.array([lever(leg, i, q0[i]) for i in range(2)])
    F0 = G0 / r0
    x0 = np.array([piston_position(leg, i, q0[i]) for i in range(2)])
    VA = cyl["V_hoseA"] + cyl["V_deadA"] + Ap * x0
    VB = cyl["V_hoseB"] + cyl["V_deadB"] + alpha * Ap * (cyl["stroke"] - x0)
    pA, pB = np.array([holding_pressures(f, Ap, alpha, val["ps"], val["p0"]) for f in F0]).T
    return dict(q=q0, G=G0, lever=r0, F=F0, x_piston=x0, VA=VA, VB=VB, pA=pA, pB=pB, Ap=Ap, alpha=alpha)


def linear_model(par: dict, op: dict | None = None):
    """A (6x6), B (6x2) of the reduced model at the operating point, and its parts."""
    leg, cyl, val = par["leg"], par["cyl"], par["valve"]
    op = op or operating_point(par)
    q0, r0, F0 = op["q"], op["lever"], op["F"]
    Ap, alpha, beta = op["Ap"], op["alpha"], cyl["beta_eff"]
    Binv = np.linalg.inv(inertia(leg, q0))
    dG = _jacobian(lambda q: gravity(leg, q), q0)                         # dG/dq
    dr = np.array([(lever(leg, i, q0[i] + 1e-6) - lever(leg, i, q0[i] - 1e-6)) / 2e-6 for i in range(2)])
    # viscous part of the joint and the cylinder friction (the Stribeck/Coulomb part is not linearised)
    damp = np.diag([leg["damp_hip"], leg["damp_knee"]]) + np.diag(cyl["b_v"] * r0 ** 2)
    # valve: opening a = Ka Kxv u (dead band compensated / outside the overlap), at the null a0 = 0
    k_x = val["Ka"] * val["Kxv"]                                          # m/V
    KqA = val["Kd"] * sqrt_reg(val["ps"] - op["pA"], val["dp_lam"])        # P->A, m2/s per m of opening
    KqB = val["Kd"] * sqrt_reg(op["pB"] - val["p0"], val["dp_lam"])        # B->T
    Kc = np.zeros(2)          # dq/dp = Kd a0 dsq/dp = 0 at a0 = 0; leakage C_leak neglected (README)
    cA, cB = Ap * beta / op["VA"], alpha * Ap * beta / op["VB"]            # dF/dqA, -dF/dqB (N/m3)
    Ku = k_x * (cA * KqA + cB * KqB)                                       # dF/dt per volt, N/(s V)
    Kv = Ap * cA + alpha * Ap * cB                                         # dF/dt per m/s of piston, N/m
    A = np.zeros((6, 6))
    A[0:2, 2:4] = np.eye(2)
    A[2:4, 0:2] = Binv @ (np.diag(F0 * dr) - dG)
    A[2:4, 2:4] = -Binv @ damp
    A[2:4, 4:6] = Binv @ np.diag(r0)
    A[4:6, 2:4] = -np.diag(Kv * r0)
    A[4:6, 4:6] = -np.diag(Kc * (cA + cB))
    B = np.zeros((6, 2))
    B[4:6, :] = np.diag(Ku)
    parts = dict(B_q=inertia(leg, q0), dG_dq=dG, dlever_dq=dr, damping=damp, KqA=KqA, KqB=KqB,
                 Ku=Ku, Kv=Kv, k_x=k_x)
    return A, B, parts


def augment(A, B):
    """Two integrators z' = q - q_ref (Fig. 5): 8 states [X, z]."""
    Aa = np.zeros((8, 8))
    Aa[:6, :6] = A
    Aa[6:8, 0:2] = np.eye(2)
    Ba = np.vstack([B, np.zeros((2, 2))])
    return Aa, Ba


def weights():
    w = Q_DIAG
    Q = np.diag([w["q"], w["q"], w["dq"], w["dq"], w["F"], w["F"], w["z"], w["z"]])
    R = R_DIAG * np.eye(2)
    return Q, R


def closed_loop(A, B, K):
    """Linear closed loop from q_ref (2) to q (2): u = -K_s (x - E r) - K_i z, z' = q - r."""
    import control
    Ks, Ki = K[:, :6], K[:, 6:]
    E = np.zeros((6, 2))
    E[0:2, :] = np.eye(2)
    Acl = np.block([[A - B @ Ks, -B @ Ki], [np.hstack([np.eye(2), np.zeros((2, 4))]), np.zeros((2, 2))]])
    Bcl = np.vstack([B @ Ks @ E, -np.eye(2)])
    Ccl = np.hstack([np.eye(2), np.zeros((2, 6))])
    return control.ss(Acl, Bcl, Ccl, np.zeros((2, 2)))


def step_specs(sys_cl, t_end=20.0, dt=1e-4):
    """Step of each reference alone, against the final value of the loop (its DC gain, 1 by
    the integrators): 80 % rise time, 5 % settling time, overshoot, peak of the other joint.
    t_end is 40 time constants of the slowest pole, so the whole tail is seen."""
    import control
    T = np.arange(0.0, t_end + dt / 2, dt)
    resp = control.step_response(sys_cl, T)
    y = resp.outputs          # (outputs, inputs, time)
    dc = np.asarray(control.dcgain(sys_cl))
    out = {}
    for j, name in enumerate(("hip", "knee")):
        yj = y[j, j, :]
        yf = float(dc[j, j])
        t80 = float(T[np.argmax(yj >= 0.8 * yf)])
        outside = np.nonzero(np.abs(yj - yf) > 0.05 * abs(yf))[0]
        ts = (float(T[outside[-1] + 1]) if outside[-1] + 1 < len(T) else math.inf) if len(outside) else 0.0
        os_ = float(max(0.0, (yj.max() - yf) / abs(yf) * 100.0))
        other = y[1 - j, j, :]
        out[name] = dict(rise_80=t80, settling_5=ts, overshoot=os_, final=yf, y_end=float(yj[-1]),
                         coupling_peak=float(np.max(np.abs(other))))
    return out


def sampled_poles(A, B, K, Ts_=Ts):
    """Poles of the loop sampled at Ts: ZOH plant, u_k = -K [x_k; z_k], z_{k+1} = z_k + Ts q_k."""
    import control
    d = control.c2d(control.ss(A, B, np.eye(6), np.zeros((6, 2))), Ts_, "zoh")
    Ad, Bd = d.A, d.B
    Ks, Ki = K[:, :6], K[:, 6:]
    M = np.block([[Ad - Bd @ Ks, -Bd @ Ki], [Ts_ * np.hstack([np.eye(2), np.zeros((2, 4))]), np.eye(2)]])
    return np.linalg.eigvals(M)


# ---- the check model: valve dynamics, feedback filter, sampling, co-simulation latencies -------
def valve_extended_model(A, B, par: dict, parts: dict):
    """A (14x14), B (14x2): the reduced model with the valve dynamics of hl_valve.c per joint:
    solenoid current i' = (Ka u - i)/T_sol, first stage y' = Kvf (Kxv i - y), spool
    xv'' = omega^2 (y - xv) - 2 zeta omega xv', and dF/dt = (Ku/k_x) xv - Kv r dq (the opening
    replaces Ka Kxv u). State [X(6), i(2), y(2), xv(2), xv'(2)]."""
    v = par["valve"]
    n = 14
    Ae, Be = np.zeros((n, n)), np.zeros((n, 2))
    Ae[:6, :6] = A
    w, zt = v["omega_mf"], v["zeta_mf"]
    for j in range(2):
        ii, iy, ix, iv = 6 + j, 8 + j, 10 + j, 12 + j
        Ae[ii, ii], Be[ii, j] = -1.0 / v["T_sol"], v["Ka"] / v["T_sol"]
        Ae[iy, ii], Ae[iy, iy] = v["Kvf"] * v["Kxv"], -v["Kvf"]
        Ae[ix, iv] = 1.0
        Ae[iv, iy], Ae[iv, ix], Ae[iv, iv] = w * w, -w * w, -2.0 * zt * w
        Ae[4 + j, ix] = parts["Ku"][j] / parts["k_x"]
    return Ae, Be


def _zoh(A, B, T):
    from scipy.linalg import expm
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * T, B * T
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def butterworth_ss(fc: float, Ts_: float):
    """The ButterworthFilter FMU's digital filter (scipy.signal.butter(3, fc, fs=1/Ts), which its
    sections multiply to) as a state space x+ = Af x + Bf q, y = Cf x + Df q."""
    import scipy.signal as sg
    b, a = sg.butter(3, fc, fs=1.0 / Ts_)
    Af, Bf, Cf, Df = sg.tf2ss(b, a)
    return Af, Bf[:, 0], Cf[0, :], float(Df[0, 0])


def full_loop(K, par: dict, A, B, parts: dict, Ts_=Ts, h=H_COMM, valve=True, filt=True):
    """The sampled loop as leg-position-lqr runs it (Jacobi master, communication step h, Ts = 4 h):
    plant (reduced model + valve dynamics) ZOH at Ts; the filter samples q(t_k) and its output
    y_k reaches the LQR one sample later (the LQR samples at t_k the filter outputs of t_k, i.e. of
    the sample at t_{k-1}); dq_m = (y_{k-1} - y_{k-2})/Ts; F(t_k) read directly; u_k reaches the
    valve h later (u_{k-1} acts over [t_k, t_k + h)); z_{k+1} = z_k + Ts (y_{k-1} - r).
    Returns (M, Br, C): x_{k+1} = M x_k + Br r, q_k = C x_k (the leg's, unfiltered, angles).
    valve=False / filt=False drop the valve dynamics / the filter (q, dq then read directly)."""
    K = np.asarray(K)
    Ks, Ki = K[:, :6], K[:, 6:]
    Ap, Bp = valve_extended_model(A, B, par, parts) if valve else (A, B)
    n = Ap.shape[0]
    Ad, _ = _zoh(Ap, Bp, Ts_)
    Pa, Ga = _zoh(Ap, Bp, Ts_ - h)          # u_k over the last Ts - h
    Ph, Gh = _zoh(Ap, Bp, h)
    Gb = Pa @ Gh                            # u_{k-1} over the first h
    f = par["filter"]
    Af, Bf, Cf, Df = butterworth_ss(f["fc"], f["Ts"])
    iu, ifs, iy1, iy2, iz = n, n + 2, n + 8, n + 10, n + 12
    N = n + 14                              # [x, u_{k-1}, filter states (2 x 3), y_{k-1}, y_{k-2}, z]
    Mq, Mdq, MF = np.zeros((2, N)), np.zeros((2, N)), np.zeros((2, N))
    if filt:
        Mq[:, iy1:iy1 + 2] = np.eye(2)
        Mdq[:, iy1:iy1 + 2], Mdq[:, iy2:iy2 + 2] = np.eye(2) / Ts_, -np.eye(2) / Ts_
    else:
        Mq[:, 0:2], Mdq[:, 2:4] = np.eye(2), np.eye(2)
    MF[:, 4:6] = np.eye(2)
    L = -(Ks[:, 0:2] @ Mq + Ks[:, 2:4] @ Mdq + Ks[:, 4:6] @ MF)
    L[:, iz:iz + 2] -= Ki                   # u_k = L x_k + Ks_q r
    Lr = Ks[:, 0:2]
    M, Br = np.zeros((N, N)), np.zeros((N, 2))
    M[:n, :n] = Ad
    M[:n, :] += Ga @ L
    M[:n, iu:iu + 2] += Gb
    Br[:n] = Ga @ Lr
    M[iu:iu + 2, :], Br[iu:iu + 2] = L, Lr
    for j in range(2):
        sl = slice(ifs + 3 * j, ifs + 3 * j + 3)
        M[sl, sl], M[sl, j] = Af, Bf
        M[iy1 + j, sl], M[iy1 + j, j] = Cf, Df
    M[iy2:iy2 + 2, iy1:iy1 + 2] = np.eye(2)
    M[iz:iz + 2, :] = Ts_ * Mq
    M[iz:iz + 2, iz:iz + 2] += np.eye(2)
    Br[iz:iz + 2] = -Ts_ * np.eye(2)
    C = np.zeros((2, N))
    C[:, 0:2] = np.eye(2)
    return M, Br, C


def full_loop_step_specs(M, Br, C, Ts_=Ts, t_end=5.0) -> dict:
    """step_specs of the sampled full loop (each reference alone, the leg's angle at the samples)."""
    k = int(round(t_end / Ts_))
    x = np.zeros((M.shape[0], 2))
    y = np.zeros((k + 1, 2, 2))
    for i in range(k):
        x = M @ x + Br
        y[i + 1] = C @ x
    T = np.arange(k + 1) * Ts_
    out = {}
    for j, name in enumerate(("hip", "knee")):
        yj = y[:, j, j]
        t80 = float(T[np.argmax(yj >= 0.8)]) if yj.max() >= 0.8 else math.inf
        outside = np.nonzero(np.abs(yj - 1.0) > 0.05)[0]
        ts = float(T[outside[-1] + 1]) if len(outside) and outside[-1] + 1 <= k else (math.inf if len(outside) else 0.0)
        out[name] = dict(rise_80=t80, settling_5=ts, overshoot=float(max(0.0, (yj.max() - 1.0) * 100.0)),
                         y_end=float(yj[-1]), coupling_peak=float(np.max(np.abs(y[:, 1 - j, j]))))
    return out


def gain_margin(K, par, A, B, parts, hi=20.0, **kw) -> float:
    """Largest factor c (bisection, 1e-4) with the full sampled loop under c K still stable."""
    rho = lambda c: np.max(np.abs(np.linalg.eigvals(full_loop(c * np.asarray(K), par, A, B, parts, **kw)[0])))
    if rho(1.0) >= 1.0:
        return 0.0
    lo = 1.0
    while hi / lo > 1.0 + 1e-4:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return lo


# paper 001, eq. (8), literal (the paper gives no units; README "Paper gains")
PAPER_KS = 1e-3 * np.array([[0.0, 0.0, 436.1, 7.0, 0.5, 0.1], [0.0, 0.0, -7.0, -439.0, -0.1, -0.1]])
PAPER_KI = np.array([[-4.1, 0.001], [-0.001, 4.18]])


def paper_eq8_poles(A, B) -> dict:
    """Closed-loop poles of our linear model with the paper's gains, in two readings:
    literal (our conventions), and mapped (the paper's integrator taken as int(q_ref - q),
    so K_i -> -K_i, and its knee actuated with the opposite sign, eq. 10, so the knee row
    of K changes sign)."""
    lit = np.hstack([PAPER_KS, PAPER_KI])
    flip = np.array([[1.0], [-1.0]])
    mapped = np.hstack([PAPER_KS * flip, -PAPER_KI * flip])
    ev = lambda K: sorted(np.linalg.eigvals(closed_loop(A, B, K).A), key=lambda x: (x.real, x.imag))
    return {"literal": ev(lit), "mapped": ev(mapped)}


def slow_model(A, B):
    """The slow subsystem of the reduced model (singular perturbation, Kokotovic, Khalil &
    O'Reilly 1986): the joint angles q are slow, w = [dq, F] fast (the hydraulic modes at 184 and
    739 rad/s); with w' = 0, 0 = A_wq q + A_ww w + B_w u gives w as a function of q and u, and
    q' = A_s q + B_s u.  At the valve null (Kc = 0, leakage neglected) the force equation alone
    fixes r dq = Ku u / Kv: each actuator is a velocity source, A_s = 0, B_s = diag(Ku / (Kv r))."""
    Aqq, Aqw, Awq, Aww = A[:2, :2], A[:2, 2:], A[2:, :2], A[2:, 2:]
    X = np.linalg.solve(Aww, np.hstack([Awq, B[2:]]))
    return Aqq - Aqw @ X[:, :2], B[:2] - Aqw @ X[:, 2:]


def augment_slow(As, Bs):
    """[q, z] with z' = q - q_ref: 4 states."""
    Aa = np.zeros((4, 4))
    Aa[:2, :2] = As
    Aa[2:, :2] = np.eye(2)
    return Aa, np.vstack([Bs, np.zeros((2, 2))])


def embed(Kd):
    """The slow design's gains [K_q, K_z] (2x4) as the FMU's [K_s, K_i] (2x8): no dq, no F gain."""
    K = np.zeros((2, 8))
    K[:, 0:2], K[:, 6:8] = Kd[:, 0:2], Kd[:, 2:4]
    return K


def slow_design(As, Bs, Q_q: float, Q_z: float = Q_Z_SLOW):
    import control
    Aa, Ba = augment_slow(As, Bs)
    Q = np.diag([Q_q, Q_q, Q_z, Q_z])
    R = R_DIAG * np.eye(2)
    Kd, _, poles = control.lqr(Aa, Ba, Q, R)
    return np.asarray(Kd), Aa, Ba, Q, R, np.asarray(poles)


def check(K, par, A, B, parts) -> dict:
    """The gains on the 6-state reduced model and on the 28-state sampled check model."""
    M, Br, C = full_loop(K, par, A, B, parts)
    zf = np.linalg.eigvals(M)
    zf = zf[np.abs(zf) > 1e-12]
    sf = np.log(zf.astype(complex)) / Ts            # equivalent continuous poles of the sampled loop
    osc = sf[np.abs(sf.imag) > 1.0]
    least = osc[np.argmin(-osc.real / np.abs(osc))]
    cl = closed_loop(A, B, K)
    poles = np.linalg.eigvals(cl.A)
    poles = poles[np.lexsort((poles.imag, poles.real))]
    return {
        "closed_loop_poles": poles,
        # None: the continuous reduced-model loop is unstable (README: Merritt's limit)
        "step_specs": step_specs(cl) if poles.real.max() < 0 else None,
        "sampled_closed_loop_pole_radius_max": float(np.max(np.abs(sampled_poles(A, B, K)))),
        "full_loop": {
            "pole_radius_max": float(np.max(np.abs(zf))),
            "gain_margin": gain_margin(K, par, A, B, parts),
            "step_specs": full_loop_step_specs(M, Br, C),
            "least_damped_oscillatory_pole": [float(least.real), abs(float(least.imag))],
            "gain_margin_without_valve": gain_margin(K, par, A, B, parts, valve=False),
            "gain_margin_without_filter": gain_margin(K, par, A, B, parts, filt=False),
            "h_comm": H_COMM,
            "model": "reduced model + solenoid, first stage and spool of each valve (ZOH at Ts), 3rd-order "
                     "Butterworth on q and its backward difference for dq (one sample late), u one "
                     "communication step late",
        },
    }


def _meets(fl: dict) -> bool:
    """The weight rule of the slow design: the check model meets the paper's step specs and keeps
    a gain margin of at least GAIN_MARGIN_MIN."""
    return fl["gain_margin"] >= GAIN_MARGIN_MIN and all(
        s["rise_80"] <= SPECS["rise_80"] and s["settling_5"] <= SPECS["settling_5"]
        and s["overshoot"] <= SPECS["overshoot"] for s in fl["step_specs"].values())


def weight_scan(As, Bs, par, A, B, parts) -> list[dict]:
    """Q_q = 1/e_q^2 for each e_q of E_Q_LADDER, checked on the sampled check model."""
    rows = []
    for e_q in E_Q_LADDER:
        Kd = slow_design(As, Bs, 1.0 / e_q ** 2)[0]
        K = embed(Kd)
        M, Br, C = full_loop(K, par, A, B, parts)
        fl = {"gain_margin": gain_margin(K, par, A, B, parts), "step_specs": full_loop_step_specs(M, Br, C)}
        rows.append({"e_q": e_q, "Q_q": 1.0 / e_q ** 2, "K_q": [float(Kd[0, 0]), float(Kd[1, 1])],
                     "gain_margin": fl["gain_margin"],
                     "overshoot": [fl["step_specs"][j]["overshoot"] for j in ("hip", "knee")],
                     "settling_5": [fl["step_specs"][j]["settling_5"] for j in ("hip", "knee")],
                     "meets": _meets(fl)})
    return rows


def _cplx(v):
    return [[float(np.real(x)), float(np.imag(x))] for x in v]


def _checked(chk: dict) -> dict:
    return {"closed_loop_poles": _cplx(chk["closed_loop_poles"]), "step_specs": chk["step_specs"],
            "sampled_closed_loop_pole_radius_max": chk["sampled_closed_loop_pole_radius_max"],
            "full_loop": chk["full_loop"]}


def design() -> dict:
    import control
    par = parameters()
    op = operating_point(par)
    A, B, parts = linear_model(par, op)
    # the FMU's default gains: LQR on the slow subsystem, the largest weight of the ladder whose
    # check model meets the specs
    As, Bs = slow_model(A, B)
    scan = weight_scan(As, Bs, par, A, B, parts)
    chosen = max((r for r in scan if r["meets"]), key=lambda r: r["Q_q"])
    Kd, Aa_s, Ba_s, Q_s, R_s, poles_s = slow_design(As, Bs, chosen["Q_q"])
    K = embed(Kd)
    chk = check(K, par, A, B, parts)
    # the full-state design on the 6-state model (the paper's structure): lqr_full_state.ssv
    Aa, Ba = augment(A, B)
    Q, R = weights()
    K_full, _, poles_full = control.lqr(Aa, Ba, Q, R)
    K_full = np.asarray(K_full)
    chk_full = check(K_full, par, A, B, parts)
    paper = paper_eq8_poles(A, B)
    order = np.lexsort((np.imag(poles_s), np.real(poles_s)))
    return {
        "operating_point": {
            "q_hip": float(op["q"][0]), "q_knee": float(op["q"][1]), "dq_hip": 0.0, "dq_knee": 0.0,
            "q_deg": [math.degrees(v) for v in op["q"]],
            "tau_gravity": op["G"].tolist(), "lever": op["lever"].tolist(), "F_hold": op["F"].tolist(),
            "x_piston": op["x_piston"].tolist(), "VA": op["VA"].tolist(), "VB": op["VB"].tolist(),
            "pA": op["pA"].tolist(), "pB": op["pB"].tolist(), "Ap": op["Ap"], "alpha": op["alpha"],
            "u": [0.0, 0.0],
        },
        "model_parts": {k: (np.asarray(v).tolist()) for k, v in parts.items()},
        "states": STATE_NAMES, "inputs": ["u_hip", "u_knee"], "integrators": ["z_hip", "z_knee"],
        "A": A.tolist(), "B": B.tolist(),
        "open_loop_poles": _cplx(np.linalg.eigvals(A)),
        "design_model": {
            "what": "slow subsystem of the reduced model (singular perturbation: dq, F fast), states "
                    "[q_hip, q_knee, z_hip, z_knee], z' = q - q_ref",
            "A": As.tolist(), "B": Bs.tolist(), "A_aug": Aa_s.tolist(), "B_aug": Ba_s.tolist(),
            "Q": Q_s.tolist(), "R": R_s.tolist(), "K": Kd.tolist(),
            "poles": _cplx(np.asarray(poles_s)[order]),
            "weight_rule": f"Q_q = 1/e_q^2, the largest on the ladder e_q = {list(E_Q_LADDER)} rad whose "
                           f"check model meets the paper's step specs with gain margin >= {GAIN_MARGIN_MIN}",
            "weight_scan": scan, "Q_z": Q_Z_SLOW,
        },
        "K": K.tolist(), "K_s": K[:, :6].tolist(), "K_i": K[:, 6:].tolist(),
        **_checked(chk), "Ts": Ts, "spec_targets": SPECS,
        "full_state": {
            "what": "LQR on the 6-state reduced model plus the integrators (the paper's structure): "
                    "parameter set lqr_full_state.ssv",
            "A_aug": Aa.tolist(), "B_aug": Ba.tolist(), "Q": Q.tolist(), "R": R.tolist(),
            "K": K_full.tolist(), "lqr_poles": _cplx(np.asarray(poles_full)[np.lexsort(
                (np.imag(poles_full), np.real(poles_full)))]),
            **_checked(chk_full),
        },
        "paper_eq8_closed_loop_poles": {k: _cplx(v) for k, v in paper.items()},
        "law": "u = -K_s (X - X_ref) - K_i z, z' = q - q_ref, X_ref = [q_ref, 0, 0, F_hold]",
    }


def fmi_float(x: float) -> float:
    """x rounded so that it survives the modelDescription's 16-digit start values exactly."""
    for digits in (17, 16, 15):
        v = float(f"{float(x):.{digits}g}")
        if float(f"{v:.16g}") == v:
            return v
    raise ValueError(x)


def toml_gain_lines(K, F_hold) -> str:
    K = np.asarray(K)
    units = ["V/rad", "V/rad", "V.s/rad", "V.s/rad", "V/N", "V/N"]
    what = ["q_hip", "q_knee", "dq_hip", "dq_knee", "F_hip", "F_knee"]
    lines = []
    for i in range(2):
        for j in range(6):
            lines.append(f"Ks_{i + 1}_{j + 1} = {{ start = {fmi_float(K[i, j])!r}, unit = \"{units[j]}\", "
                         f"description = \"State gain from {what[j]} to u_{('hip', 'knee')[i]} (design_lqr.py)\" }}")
    for i in range(2):
        for j in range(2):
            lines.append(f"Ki_{i + 1}_{j + 1} = {{ start = {fmi_float(K[i, 6 + j])!r}, unit = \"V/(rad.s)\", "
                         f"description = \"Integrator gain from z_{('hip', 'knee')[j]} to u_{('hip', 'knee')[i]} (design_lqr.py)\" }}")
    for i, j in enumerate(("hip", "knee")):
        lines.append(f"F_ref_{j} = {{ start = {fmi_float(F_hold[i])!r}, unit = \"N\", description = \"...\" }}")
    return "\n".join(lines)


FULL_STATE_SSV = LQR_DIR / "lqr_full_state.ssv"


def full_state_ssv(K) -> str:
    """The full-state design's gains as an SSP 1.0 parameter set for the LQR FMU."""
    K = np.asarray(K)
    rows = [f'    <ssv:Parameter name="Ks_{i + 1}_{j + 1}"><ssv:Real value="{fmi_float(K[i, j])!r}"/></ssv:Parameter>'
            for i in range(2) for j in range(6)]
    rows += [f'    <ssv:Parameter name="Ki_{i + 1}_{j + 1}"><ssv:Real value="{fmi_float(K[i, 6 + j])!r}"/></ssv:Parameter>'
             for i in range(2) for j in range(2)]
    return ("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<!--\n"
            "  Written by ssp/tools/design_lqr.py: do not edit.  LQR on the 6-state reduced model\n"
            "  plus the two integrators (paper 001's structure: state feedback on q, dq and F),\n"
            f"  Q = diag{tuple(float(w) for w in np.diag(weights()[0]))}, R = I.  The default gains of the FMU\n"
            "  are the slow-subsystem design instead (README, \"Design\"); F_ref_*, u_max, Ts keep\n"
            "  their defaults.\n-->\n"
            '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
            'version="1.0" name="full-state">\n  <ssv:Parameters>\n' + "\n".join(rows) +
            "\n  </ssv:Parameters>\n</ssv:ParameterSet>\n")


def _print_check(title: str, d: dict) -> None:
    print(f"{title}: closed-loop poles of the reduced model:",
          np.round([complex(*p) for p in d["closed_loop_poles"]], 3))
    print(f"  sampled loop (Ts = {Ts * 1e3:g} ms): largest |z| = {d['sampled_closed_loop_pole_radius_max']:.6f}")
    if d["step_specs"] is None:
        print("  reduced-model loop unstable (no valve lag, no filter, no sampling: see README)")
    for j, s in (d["step_specs"] or {}).items():
        print(f"  reduced-model step {j}: rise(80%) {s['rise_80']:.3f} s, settling(5%) {s['settling_5']:.3f} s, "
              f"overshoot {s['overshoot']:.2f} %, coupling peak {s['coupling_peak']:.4f} rad/rad")
    fl = d["full_loop"]
    print(f"  check model (valve + filter + latencies): largest |z| = {fl['pole_radius_max']:.6f}, "
          f"gain margin {fl['gain_margin']:.3f}, least damped pole {np.round(fl['least_damped_oscillatory_pole'], 2)}; "
          f"gain margin without the valve dynamics {fl['gain_margin_without_valve']:.3f}, "
          f"without the filter {fl['gain_margin_without_filter']:.3f}")
    for j, s in fl["step_specs"].items():
        print(f"  check-model step {j}: rise(80%) {s['rise_80']:.3f} s, settling(5%) {s['settling_5']:.3f} s, "
              f"overshoot {s['overshoot']:.2f} %, coupling peak {s['coupling_peak']:.4f} rad/rad "
              f"(targets {SPECS['rise_80']}, {SPECS['settling_5']}, <= {SPECS['overshoot']})")


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    d = design()
    np.set_printoptions(precision=6, suppress=False, linewidth=140)
    op = d["operating_point"]
    print(f"operating point: q = ({op['q_deg'][0]:.1f}, {op['q_deg'][1]:.1f}) deg at rest; "
          f"G = {np.round(op['tau_gravity'], 5)} N m, lever = {np.round(op['lever'], 6)} m, "
          f"F_hold = {np.round(op['F_hold'], 4)} N")
    print(f"  pA = {np.round(np.array(op['pA']) / 1e5, 3)} bar, pB = {np.round(np.array(op['pB']) / 1e5, 3)} bar, "
          f"x_piston = {np.round(np.array(op['x_piston']) * 1e3, 3)} mm")
    print("reduced model A =\n", np.array(d["A"]))
    print("B =\n", np.array(d["B"]))
    print("open-loop poles:", np.round([complex(*p) for p in d["open_loop_poles"]], 4))
    dm = d["design_model"]
    print("slow subsystem (design model): A_s =\n", np.array(dm["A"]), "\nB_s =\n", np.array(dm["B"]))
    print(f"weight scan ({dm['weight_rule']}):")
    for r in dm["weight_scan"]:
        print(f"  e_q = {r['e_q']:.4f} rad, Q_q = {r['Q_q']:6.2f}: K_q = {np.round(r['K_q'], 4)} V/rad, "
              f"gain margin {r['gain_margin']:.2f}, overshoot {np.round(r['overshoot'], 2)} %, "
              f"settling {np.round(r['settling_5'], 3)} s -> {'meets' if r['meets'] else 'fails'}")
    print("Q = diag", np.round(np.diag(dm["Q"]), 6), " R = diag", np.diag(dm["R"]))
    print("K_s =\n", np.array(d["K_s"]))
    print("K_i =\n", np.array(d["K_i"]))
    print("design-model poles:", np.round([complex(*p) for p in dm["poles"]], 4))
    _print_check("default (slow-subsystem) design", d)
    fs = d["full_state"]
    print("full-state design, Q = diag", np.round(np.diag(fs["Q"]), 6), "\nK =\n", np.array(fs["K"]))
    _print_check("full-state design", fs)
    for k, v in d["paper_eq8_closed_loop_poles"].items():
        print(f"paper eq. 8 gains on this model ({k}): max Re(pole) = {max(p[0] for p in v):.4g} 1/s")
    JSON_OUT.write_text(json.dumps(d, indent=1) + "\n")
    FULL_STATE_SSV.write_text(full_state_ssv(fs["K"]))
    print(f"wrote {JSON_OUT.relative_to(ROOT)}, {FULL_STATE_SSV.relative_to(ROOT)}")
    if "--toml" in argv:
        print(toml_gain_lines(d["K"], d["operating_point"]["F_hold"]))


if __name__ == "__main__":
    main()
