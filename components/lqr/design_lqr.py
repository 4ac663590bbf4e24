"""Reproducible LQR design of the LQR component (paper 001, section IV.B, Fig. 5).

    python components/lqr/design_lqr.py          # prints the design, writes lqr_design.json
    python components/lqr/design_lqr.py --toml   # also prints the gain lines of LQR.toml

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
load-holding values).  Augmented with z' = q - q_ref (two integrators, Fig. 5),
u = -K_s (X - X_ref) - K_i z, K = [K_s K_i] = control.lqr(A_aug, B_aug, Q, R).
The README of this folder explains every term and assumption.
"""
from __future__ import annotations

import json
import math
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
LEG_TOML = ROOT / "components" / "leg_mechanics" / "LegMechanics.toml"
CYL_TOML = ROOT / "components" / "asymmetric_cylinder" / "AsymmetricCylinder.toml"
VALVE_TOML = ROOT / "components" / "servo_valve" / "ServoValve.toml"
VALVE_SSV = ROOT / "ssp" / "parameter_sets" / "servo_valve_proportional.ssv"
JSON_OUT = HERE / "lqr_design.json"

# ---- the design choices (documented in README.md) ---------------------------
OPERATING_POINT = {"q_hip": math.radians(30.0), "q_knee": math.radians(-60.0)}
U_MAX = 10.0          # V, valve command range (saturation of the FMU)
Ts = 1.0e-3           # s, sample time of the FMU (used for the sampled-loop check)
# Weights (J = int x'Q x + u'R u dt, in V^2 s): R = 1/(1 V)^2 and each Q_ii = 1/e_i^2 with e_i
# the excursion that costs as much as 1 V of valve command: 1/sqrt(8) = 0.354 rad (20 deg, the
# amplitude of the paper's sine test) of joint angle, sqrt(10) = 3.2 rad/s of joint velocity,
# sqrt(1e7) = 3.2 kN of cylinder force (the stall force of the 16 mm bore at 160 bar), 1 rad s
# of integrated angle error.  Chosen from a scan (README) for the paper's step specs with margin.
Q_DIAG = {"q": 8.0, "dq": 0.1, "F": 1.0e-7, "z": 1.0}     # 1/rad^2, s^2/rad^2, 1/N^2, 1/(rad s)^2 (x V^2)
R_DIAG = 1.0                                              # 1/V^2 (x V^2)
SPECS = {"rise_80": 0.3, "settling_5": 0.5, "overshoot": 10.0}   # paper 001, section IV.A
STATE_NAMES = ["q_hip", "q_knee", "dq_hip", "dq_knee", "F_hip", "F_knee"]


# ---- parameters from the tables ---------------------------------------------
def _toml_starts(path: Path) -> dict:
    data = tomllib.loads(path.read_text())
    return {k: float(v["start"]) for k, v in data.get("parameters", {}).items()}


def _ssv_values(path: Path) -> dict:
    ns = {"ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    root = ET.parse(path).getroot()
    return {p.get("name"): float(p.find("ssv:Real", ns).get("value")) for p in root.iter(f"{{{ns['ssv']}}}Parameter")}


def parameters() -> dict:
    valve = _toml_starts(VALVE_TOML)
    valve.update(_ssv_values(VALVE_SSV))
    return {"leg": _toml_starts(LEG_TOML), "cyl": _toml_starts(CYL_TOML), "valve": valve}


# ---- the leg: the formulas of leg_mechanics.c, in Python --------------------
def inertia(leg: dict, q) -> np.ndarray:
    l1, m1, m2 = leg["l_femur"], leg["m_femur"], leg["m_tibia"]
    d1, d2 = leg["c_femur"] * l1, leg["c_tibia"] * leg["l_tibia"]
    I1, I2 = leg["I_femur"], leg["I_tibia"]
    c2 = math.cos(q[1])
    b11 = I1 + m1 * d1 * d1 + I2 + m2 * (l1 * l1 + d2 * d2 + 2.0 * l1 * d2 * c2)
    b12 = I2 + m2 * (d2 * d2 + l1 * d2 * c2)
    b22 = I2 + m2 * d2 * d2
    return np.array([[b11, b12], [b12, b22]])


def coriolis(leg: dict, q, w) -> np.ndarray:
    """C(q, qd) qd."""
    h = leg["m_tibia"] * leg["l_femur"] * leg["c_tibia"] * leg["l_tibia"] * math.sin(q[1])
    return np.array([-h * (2.0 * w[0] * w[1] + w[1] * w[1]), h * w[0] * w[0]])


def gravity(leg: dict, q) -> np.ndarray:
    l1, m1, m2, g = leg["l_femur"], leg["m_femur"], leg["m_tibia"], leg["g"]
    d1, d2 = leg["c_femur"] * l1, leg["c_tibia"] * leg["l_tibia"]
    s12 = math.sin(q[0] + q[1])
    return np.array([g * (m1 * d1 + m2 * l1) * math.sin(q[0]) + g * m2 * d2 * s12, g * m2 * d2 * s12])


def _joint(leg: dict, i: int) -> tuple[float, float, float, float]:
    j = ("hip", "knee")[i]
    return leg[f"a_{j}"], leg[f"b_{j}"], leg[f"theta0_{j}"], leg[f"L_retracted_{j}"]


def cyl_length(leg: dict, i: int, qi: float) -> float:
    a, b, th0, _ = _joint(leg, i)
    return math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(qi + th0))


def lever(leg: dict, i: int, qi: float) -> float:
    a, b, th0, _ = _joint(leg, i)
    return a * b * math.sin(qi + th0) / cyl_length(leg, i, qi)


def piston_position(leg: dict, i: int, qi: float) -> float:
    return cyl_length(leg, i, qi) - _joint(leg, i)[3]


def leg_rhs(leg: dict, s, F) -> np.ndarray:
    """d/dt [q1, q2, w1, w2] of leg_mechanics.c inside the joint limits."""
    q, w = s[:2], s[2:]
    damp = np.array([leg["damp_hip"], leg["damp_knee"]])
    tau = np.array([F[i] * lever(leg, i, q[i]) for i in range(2)]) - damp * w - coriolis(leg, q, w) - gravity(leg, q)
    return np.concatenate([w, np.linalg.solve(inertia(leg, q), tau)])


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
        ts = float(T[outside[-1] + 1]) if len(outside) else 0.0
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


def design() -> dict:
    import control
    par = parameters()
    op = operating_point(par)
    A, B, parts = linear_model(par, op)
    Aa, Ba = augment(A, B)
    Q, R = weights()
    K, _, poles = control.lqr(Aa, Ba, Q, R)
    K = np.asarray(K)
    cl = closed_loop(A, B, K)
    specs = step_specs(cl)
    zp = sampled_poles(A, B, K)
    paper = paper_eq8_poles(A, B)
    order = np.lexsort((np.imag(poles), np.real(poles)))
    poles = np.asarray(poles)[order]
    cplx = lambda v: [[float(np.real(x)), float(np.imag(x))] for x in v]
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
        "A": A.tolist(), "B": B.tolist(), "A_aug": Aa.tolist(), "B_aug": Ba.tolist(),
        "open_loop_poles": cplx(np.linalg.eigvals(A)),
        "Q": Q.tolist(), "R": R.tolist(),
        "K": K.tolist(), "K_s": K[:, :6].tolist(), "K_i": K[:, 6:].tolist(),
        "closed_loop_poles": cplx(poles),
        "sampled_closed_loop_pole_radius_max": float(np.max(np.abs(zp))), "Ts": Ts,
        "step_specs": specs, "spec_targets": SPECS,
        "paper_eq8_closed_loop_poles": {k: cplx(v) for k, v in paper.items()},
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
    print("A =\n", np.array(d["A"]))
    print("B =\n", np.array(d["B"]))
    print("open-loop poles:", np.round([complex(*p) for p in d["open_loop_poles"]], 4))
    print("Q = diag", np.round(np.diag(d["Q"]), 6), " R = diag", np.diag(d["R"]))
    print("K_s =\n", np.array(d["K_s"]))
    print("K_i =\n", np.array(d["K_i"]))
    print("closed-loop poles:", np.round([complex(*p) for p in d["closed_loop_poles"]], 4))
    for k, v in d["paper_eq8_closed_loop_poles"].items():
        print(f"paper eq. 8 gains on this model ({k}): max Re(pole) = {max(p[0] for p in v):.4g} 1/s")
    print(f"sampled loop (Ts = {Ts * 1e3:g} ms): largest |z| = {d['sampled_closed_loop_pole_radius_max']:.6f}")
    for j, s in d["step_specs"].items():
        print(f"step {j}: rise(80%) {s['rise_80']:.3f} s, settling(5%) {s['settling_5']:.3f} s, "
              f"overshoot {s['overshoot']:.2f} %, coupling peak {s['coupling_peak']:.4f} rad/rad "
              f"(targets {SPECS['rise_80']}, {SPECS['settling_5']}, <= {SPECS['overshoot']})")
    JSON_OUT.write_text(json.dumps(d, indent=1) + "\n")
    print(f"wrote {JSON_OUT.relative_to(ROOT)}")
    if "--toml" in argv:
        print(toml_gain_lines(d["K"], d["operating_point"]["F_hold"]))


if __name__ == "__main__":
    main()
