"""Monolithic reference of the SSP system ssp/systems/leg-position (one ODE, stiff solver).

The continuous plant -- per joint the valve (y1, xv, vv, i), the cylinder
chambers (pA, pB), and the 2-DOF leg (q_hip, q_knee, dq_hip, dq_knee) -- is
ONE ODE of 16 states, the equations ported from the C cores:

  components/common/hl_valve.c + components/servo_valve/servo_valve.c
      solenoid lag T_sol, first-order Kvf stage, second-order spool, spool
      limit (on the command and in the flow law only, as in C), overlaps,
      four-edge orifice flows with hl_sqrt_reg;
  components/asymmetric_cylinder/asymmetric_cylinder.c
      chamber continuity, beta reduced near p_min for an emptying chamber,
      leakage, Stribeck friction, end stops, F_piston;
  components/leg_mechanics/leg_mechanics.c
      B, C, G, joint damping, joint limits, mounting-triangle kinematics
      x = L(q) - L_retracted, v = lever(q) dq.

LUMPED hydraulics instead of the SSP's transmission lines: the SSP couples
valve and cylinder by TLM ports (tlm = true, Zc = 1e11, V_hose = 0 in the
cylinder's .ssv); the line of delay T = 0.25 ms carries the oil volume
V_line = beta_eff T / Zc = 8e8 * 2.5e-4 / 1e11 = 2e-6 m^3, which is exactly
the cylinder's TOML default V_hose.  Here the plain (non-TLM) valve flows go
straight into the chambers and V_hoseA = V_hoseB = the cylinder's TOML
default (2e-6 m^3) are put back into the chamber volumes.  tlm, Zc_A, Zc_B
and the .ssv's V_hose = 0 are therefore ignored; an explicit override
"cyl_<joint>.V_hoseA" / "V_hoseB" is honoured.

The sampled parts (SignalSource, ButterworthFilter, PID per joint; all at
Ts = 1 ms) are the real C cores (fmus.slave_base.CCore), each stepped with
h = Ts at t_k = k Ts with the current inputs: ref_k = y(t_k), the filter
takes q(t_k), the PID takes ref_k and the filter output of the same instant
(no delay in the chain), and u_k is held over [t_k, t_k + Ts) while the plant
is integrated with scipy's Radau (rtol 1e-9).  The only delays are the ones
the discrete controllers define themselves (the filter's memory, the
backward-difference velocity).  Contrast: the co-simulation adds a
communication step between the cores (Jacobi: the PID at t_k sees the filter
output of t_{k-1}; the valve sees u_k one step h after t_k).

Parameters: each core's TOML default, then the leg-position .ssv values
(ssp/systems/leg-position/*.ssv, read from the source tree), then
`overrides` with the SSP names ("pid_hip.Kp", "ref_hip.sine_amplitude", ...).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from hydroleg.fmus import paths, table as tbl
from hydroleg.fmus.ccompile import component_dir, load_core
from hydroleg.ssp.masters.graph import kahn_order
from hydroleg.ssp.reader import read_ssd
from .leg_model import JOINTS, LegModel

SYSTEM_DIR = paths.SYSTEMS / "leg-position"


def component_table(model: str) -> tbl.Table:
    return tbl.load(component_dir(model) / f"{model}.toml")


def _system(system_dir: Path):
    """The system's SSD and bound parameter sets, read from its source folder by the one reader."""
    return read_ssd(system_dir, source_tree=True)


def system_components(system_dir: Path = SYSTEM_DIR) -> dict[str, str]:
    """component name -> model (the FMU's name) from the SystemStructure.ssd."""
    return {c.name: Path(c.source).stem for c in _system(system_dir).components}


def system_parameters(system_dir: Path, overrides: dict | None = None) -> dict[str, dict]:
    """component -> {parameter: value} of an SSP system's sources: TOML defaults, then the
    component's bindings (its .ssv and the system parameters mapped to it), then overrides: a
    system parameter's name ('ps': every copy) or '<component>.<parameter>' (a copy bound to a
    system parameter only with its value, as Simulation.set_parameters); shared by the references."""
    system = _system(system_dir)
    comps = {c.name: Path(c.source).stem for c in system.components}
    out = {}
    for c in system.components:
        p = {v.name: float(v.start) for v in component_table(comps[c.name]).parameters}
        p.update({k: float(v) for k, v in c.parameter_values.items()})
        out[c.name] = p
    system_values = dict(system.parameters)
    for key, value in (overrides or {}).items():      # a system parameter: every copy bound to it
        if key in system_values:
            system_values[key] = float(value)
            for cname, vname in system.bound_to(key):
                out[cname][vname] = float(value)
    for key, value in (overrides or {}).items():
        if key in system_values:
            continue
        cname = max((c for c in comps if key.startswith(c + ".")), key=len, default=None)
        if cname is None:
            raise KeyError(f"override {key!r}: expected '<component>.<variable>' with a known component")
        vname = key[len(cname) + 1:]
        if vname not in out[cname]:
            raise KeyError(f"override {key!r}: {vname!r} is not a parameter of {comps[cname]}")
        sp = system.component(cname).system_bound.get(vname)
        if sp is not None and float(value) != float(system_values[sp]):
            raise KeyError(f"override {key!r} contradicts the system parameter {sp} = {system_values[sp]!r} "
                           f"bound to it: set {sp} instead")
        out[cname][vname] = float(value)
    return out


def parameters(overrides: dict | None = None, system_dir: Path = SYSTEM_DIR) -> dict[str, dict]:
    """component -> {parameter: value}: TOML defaults, then the .ssv, then overrides."""
    out = system_parameters(system_dir, overrides)
    # lumped hoses in place of the transmission lines (see the module docstring)
    for j in JOINTS:
        cyl, tdef = out[f"cyl_{j}"], tbl.defaults("AsymmetricCylinder")
        for side in ("A", "B"):
            k = f"V_hose{side}"
            cyl[k] = float((overrides or {}).get(f"cyl_{j}.{k}", tdef[k]))
        cyl["tlm"] = 0.0
        out[f"valve_{j}"]["tlm"] = 0.0
    return out


# ---------------------------------------------------------------- the C cores of the sampled parts

class NamedCore:
    """A bare C core (no FMU) with named inputs and outputs."""

    def __init__(self, model: str, params: dict):
        self.c, t = load_core(model, params)
        self.iu = {v.name: v.index for v in t.inputs}
        self.iy = {v.name: v.index for v in t.outputs}

    def outputs(self, **inputs) -> dict:
        """A fresh core with these inputs (its start computed from them: the steady start of
        init_steady, as at fmi2ExitInitializationMode) and its outputs."""
        for k, v in inputs.items():
            self.c.u[self.iu[k]] = v
        msg = self.c.create()
        if msg:
            raise ValueError(msg)
        return {k: self.c.y[i] for k, i in self.iy.items()}

    def step(self, t: float, h: float, **inputs) -> None:
        for k, v in inputs.items():
            self.c.u[self.iu[k]] = v
        rc = self.c.step(t, h)
        if rc:
            raise RuntimeError(self.c.last_error())

    def __getitem__(self, name: str) -> float:
        return self.c.y[self.iy[name]]


# ---------------------------------------------------------------- the steady start (C cores)

def steady_start(prm: dict, F_body: float = 0.0) -> list[dict]:
    """Per joint the start the FMUs compute in initialization mode with init_steady, from the same
    C cores (components/asymmetric_cylinder/README.md, "Steady start"): LegMechanics' holding
    force F_hold_<joint> at the start posture -> AsymmetricCylinder pA, pB (and its seal leakage
    QL) -> ServoValve's spool xv_hold and command u_hold.  A part without init_steady keeps its
    given start (pA_start, pB_start; spool centred, u_hold 0).  F_body: the rig's body force at t0."""
    leg = NamedCore("LegMechanics", prm["leg"]).outputs(F_body=F_body)
    out = []
    for j in JOINTS:
        cp, vp = prm[f"cyl_{j}"], prm[f"valve_{j}"]
        cyl = NamedCore("AsymmetricCylinder", cp).outputs(
            F_hold=leg[f"F_hold_{j}"], x_piston=leg[f"x_{j}"], v_piston=leg[f"v_{j}"])
        valve = NamedCore("ServoValve", vp).outputs(pA=cyl["pA"], pB=cyl["pB"], q_hold=cyl["QL"])
        steady_valve = vp.get("init_steady", 0.0) != 0.0
        out.append({"pA": cyl["pA"], "pB": cyl["pB"], "xv": valve["xv"] if steady_valve else 0.0,
                    "u_hold": valve["u_hold"], "F_hold": leg[f"F_hold_{j}"]})
    return out


# ---------------------------------------------------------------- the continuous plant (ported)

def sqrt_reg(dp, dp_lam):
    return dp / math.sqrt(math.sqrt(dp * dp + dp_lam * dp_lam))


class Valve:
    """hl_valve.c: states y1, xv, vv, i (i only used when T_sol > 0; otherwise its derivative is 0)."""

    def __init__(self, p: dict):
        self.p = p

    def limit(self, xv):
        m = self.p["xv_max"]
        return m if xv > m else (-m if xv < -m else xv)

    def derivs(self, u, s):
        p = self.p
        if p["T_sol"] > 0.0:
            di = (p["Ka"] * u - s[3]) / p["T_sol"]
            x_cmd = self.limit(p["Kxv"] * s[3])
        else:
            di = 0.0
            x_cmd = self.limit(p["Ka"] * p["Kxv"] * u)
        w, z = p["omega_mf"], p["zeta_mf"]
        return (p["Kvf"] * (x_cmd - s[0]), s[2], w * w * (s[0] - s[1]) - 2.0 * z * w * s[2], di)

    def flows(self, xv, pA, pB):
        p = self.p
        x = self.limit(xv)
        xp = max(x - p["overlap_pos"], 0.0)
        xn = max(-x - p["overlap_neg"], 0.0)
        ps, p0, dl, Kd = p["ps"], p["p0"], p["dp_lam"], p["Kd"]
        qA = Kd * (xp * sqrt_reg(ps - pA, dl) - xn * sqrt_reg(pA - p0, dl))
        qB = Kd * (xn * sqrt_reg(ps - pB, dl) - xp * sqrt_reg(pB - p0, dl))
        return qA, qB


class Cylinder:
    """asymmetric_cylinder.c, plain (non-TLM) ports, rod motion x, v from the leg."""

    def __init__(self, p: dict):
        self.p = p
        D, d = p["D_bore"], p["d_rod"]
        self.Ap = 0.25 * math.pi * D * D
        self.alpha = (D * D - d * d) / (D * D)

    def volumes(self, x):
        p = self.p
        xc = min(max(x, 0.0), p["stroke"])
        return (p["V_hoseA"] + p["V_deadA"] + self.Ap * xc,
                p["V_hoseB"] + p["V_deadB"] + self.alpha * self.Ap * (p["stroke"] - xc))

    def beta(self, pr, q):
        b = self.p["beta_eff"]
        return b if q >= 0.0 else b * math.tanh((pr - self.p["p_min"]) / self.p["dp_cav"])

    def derivs(self, pA, pB, qA, qB, x, v):
        VA, VB = self.volumes(x)
        QL = self.p["C_leak"] * (pA - pB)
        netA = qA - QL - self.Ap * v
        netB = qB + QL + self.alpha * self.Ap * v
        return self.beta(pA, netA) / VA * netA, self.beta(pB, netB) / VB * netB

    def friction(self, v):
        p = self.p
        r = v / p["v_s"]
        return (p["F_c"] + (p["F_s"] - p["F_c"]) * math.exp(-r * r)) * math.tanh(v / p["v_tanh"]) + p["b_v"] * v

    def endstop(self, x, v):
        p = self.p
        if x < 0.0:
            return max(-p["k_endstop"] * x - p["d_endstop"] * v, 0.0)
        if x > p["stroke"]:
            return min(-p["k_endstop"] * (x - p["stroke"]) - p["d_endstop"] * v, 0.0)
        return 0.0

    def force(self, pA, pB, x, v):
        return self.Ap * pA - self.alpha * self.Ap * pB - self.friction(v) + self.endstop(x, v)


class Leg(LegModel):
    """leg_mechanics.c: the shared leg model (leg_model.py) plus the support rig."""

    # ---- support rig (leg_mechanics.c rig_forces, rig_coupling, rhs_rig), support_rig = true
    # contact_mode: None = the C law (contact where d > 0); True / False = the law of the contact /
    # flight phase continued across d = 0 (the hybrid integration in _integrate switches it at d = 0)
    contact_mode = None

    def rig_forces(self, q1, q2, w1, w2, yb, vb, zt):
        """Foot position / velocity (world), penetration d, normal Fn and tangential Ft force on
        the foot, the tangential spring's stretch rate z_dot and the slider end-stop force."""
        p = self.p
        l1, l2 = p["l_femur"], p["l_tibia"]
        q12, w12 = q1 + q2, w1 + w2
        s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q12), math.cos(q12)
        xf = l1 * s1 + l2 * s12
        yf = yb - l1 * c1 - l2 * c12
        vxf = l1 * c1 * w1 + l2 * c12 * w12
        vyf = vb + l1 * s1 * w1 + l2 * s12 * w12
        d = p["y_ground"] - yf
        dd = -vyf
        Fn = 0.0
        if (d > 0.0) if self.contact_mode is None else self.contact_mode:
            if p["hunt_crossley"] != 0.0:
                dref = p["d_ref_ground"]
                Fn = p["k_ground"] * dref * (max(d, 0.0) / dref) ** p["n_ground"] * (1.0 + 1.5 * p["alpha_ground"] * dd)
            else:
                Fn = p["k_ground"] * d + p["c_ground"] * dd
            if Fn < 0.0:
                Fn = 0.0
        kt, ct, lim = p["k_ground_t"], p["c_ground_t"], p["mu_ground"] * Fn
        Fc = kt * zt + ct * vxf
        if Fc > lim:
            Fc = lim
        elif Fc < -lim:
            Fc = -lim
        k, dmp = p["k_slider_stop"], p["d_slider_stop"]
        F_stop = 0.0
        if yb < p["y_body_min"]:
            F_stop = max(0.0, k * (p["y_body_min"] - yb) - dmp * vb)
        elif yb > p["y_body_max"]:
            F_stop = min(0.0, k * (p["y_body_max"] - yb) - dmp * vb)
        return {"xf": xf, "yf": yf, "vxf": vxf, "vyf": vyf, "d": d, "Fn": Fn, "Ft": 0.0 - Fc,
                "z_dot": (Fc - kt * zt) / ct, "F_stop": F_stop}

    def rig_accel(self, q1, q2, w1, w2, yb, vb, zt, F1, F2, F_body, r=None):
        """(a_hip, a_knee, a_body, z_dot) of the 3-DOF rig: the full mass matrix solved by Cholesky."""
        p = self.p
        l1, l2, m1, m2 = p["l_femur"], p["l_tibia"], p["m_femur"], p["m_tibia"]
        d1, d2 = p["c_femur"] * l1, p["c_tibia"] * l2
        g = p["g"]
        B0, B1, B2 = self.inertia(q2)
        q12, w12 = q1 + q2, w1 + w2
        s12 = math.sin(q12)
        B01 = (m1 * d1 + m2 * l1) * math.sin(q1) + m2 * d2 * s12
        B02 = m2 * d2 * s12
        c0 = (m1 * d1 + m2 * l1) * math.cos(q1) * w1 * w1 + m2 * d2 * math.cos(q12) * w12 * w12
        r = r or self.rig_forces(q1, q2, w1, w2, yb, vb, zt)
        c12 = math.cos(q12)
        jx1, jx2 = l1 * math.cos(q1) + l2 * c12, l2 * c12
        jy1, jy2 = l1 * math.sin(q1) + l2 * s12, l2 * s12
        M = p["m_body"] + m1 + m2
        f0 = r["Fn"] + F_body - p["c_slider"] * vb + r["F_stop"] - M * g - c0
        f = self.joint_torques(q1, q2, w1, w2, F1, F2)
        f[0] += jy1 * r["Fn"] + jx1 * r["Ft"]
        f[1] += jy2 * r["Fn"] + jx2 * r["Ft"]
        L00 = math.sqrt(M)
        L10, L20 = B01 / L00, B02 / L00
        L11 = math.sqrt(B0 - L10 * L10)
        L21 = (B1 - L20 * L10) / L11
        L22 = math.sqrt(B2 - L20 * L20 - L21 * L21)
        y0 = f0 / L00
        y1 = (f[0] - L10 * y0) / L11
        y2 = (f[1] - L20 * y0 - L21 * y1) / L22
        a2 = y2 / L22
        a1 = (y1 - L21 * a2) / L11
        a0 = (y0 - L10 * a1 - L20 * a2) / L00
        return a1, a2, a0, r["z_dot"]


# state layout: per joint j (0 hip, 1 knee) valve at 6 j + 0..3, pA at 6 j + 4, pB at 6 j + 5; leg at 12..15;
# support rig: y_body, v_body, z (tangential contact spring) at 16..18; then the continuous
# non-plant states (ModeSwitch w)
NS = 16
I_LEG = 12
I_RIG = 16


class Plant:
    def __init__(self, prm: dict, n_extra: int = 0):
        self.valves = [Valve(prm[f"valve_{j}"]) for j in JOINTS]
        self.cyls = [Cylinder(prm[f"cyl_{j}"]) for j in JOINTS]
        self.leg = Leg(prm["leg"])
        self.rig = prm["leg"].get("support_rig", 0.0) != 0.0
        self.ns = (NS + 3 if self.rig else NS) + n_extra
        self.i_extra = NS + 3 if self.rig else NS
        self.u = [0.0, 0.0]
        self.F_body = 0.0
        self.network = None      # callable(t, s) -> derivatives of the extra states; sets u, F_body
        self.n_extra = n_extra
        self.steady = steady_start(prm)   # the start (steady or given) of the FMUs' initialization

    def initial_state(self) -> np.ndarray:
        s = np.zeros(self.ns)
        for i in range(2):
            st = self.steady[i]
            xv = st["xv"]
            s[6 * i:6 * i + 4] = (xv, xv, 0.0, xv / self.valves[i].p["Kxv"])
            s[6 * i + 4] = st["pA"]
            s[6 * i + 5] = st["pB"]
        lp = self.leg.p
        s[I_LEG:I_LEG + 4] = (lp["q_hip_start"], lp["q_knee_start"], lp["dq_hip_start"], lp["dq_knee_start"])
        if self.rig:
            s[I_RIG:I_RIG + 3] = (lp["y_body_start"], lp["v_body_start"], 0.0)
        return s

    def atol(self) -> np.ndarray:
        a = np.empty(self.ns)
        for i, v in enumerate(self.valves):
            sc = v.p["xv_max"] * 1e-6
            a[6 * i:6 * i + 4] = (sc, sc, sc * v.p["omega_mf"], sc / v.p["Kxv"])
            a[6 * i + 4:6 * i + 6] = 1.0     # Pa (pressures ~ 1e7: rtol dominates)
        a[I_LEG:I_LEG + 2] = 1e-10
        a[I_LEG + 2:I_LEG + 4] = 1e-9
        if self.rig:
            a[I_RIG:I_RIG + 3] = (1e-10, 1e-9, 1e-10)   # m, m/s, m
        a[self.i_extra:] = 1e-9
        return a

    def parts(self, s):
        """Everything algebraic at state s: per joint (x, v, qA, qB, F) and the leg accelerations."""
        q1, q2, w1, w2 = s[I_LEG:I_LEG + 4]
        out = []
        for i, (q, w) in enumerate(((q1, w1), (q2, w2))):
            x, v = self.leg.piston(i, q, w)
            pA, pB = s[6 * i + 4], s[6 * i + 5]
            qA, qB = self.valves[i].flows(s[6 * i + 1], pA, pB)
            F = self.cyls[i].force(pA, pB, x, v)
            out.append((x, v, qA, qB, F))
        return out

    def signals(self, s, parts=None) -> dict:
        """The plant's output connectors at state s ('<component>.<connector>'), as the C cores
        compute them: leg (joint, piston, rig), cylinders (pressures, forces), valves (spool, flows)."""
        parts = parts or self.parts(s)
        q1, q2, w1, w2 = s[I_LEG:I_LEG + 4]
        out = {"leg.q_hip": q1, "leg.q_knee": q2, "leg.dq_hip": w1, "leg.dq_knee": w2}
        for i, j in enumerate(JOINTS):
            x, v, qA, qB, F = parts[i]
            pA, pB = s[6 * i + 4], s[6 * i + 5]
            cyl = self.cyls[i]
            out.update({f"leg.x_{j}": x, f"leg.v_{j}": v, f"leg.lever_{j}": self.leg.lever(i, s[I_LEG + i]),
                        f"cyl_{j}.pA": pA, f"cyl_{j}.pB": pB, f"cyl_{j}.F_piston": F,
                        f"cyl_{j}.F_hydraulic": cyl.Ap * pA - cyl.alpha * cyl.Ap * pB,
                        f"valve_{j}.xv": self.valves[i].limit(s[6 * i + 1]),
                        f"valve_{j}.qA": qA, f"valve_{j}.qB": qB,
                        f"valve_{j}.u_hold": self.steady[i]["u_hold"]})   # read by the PIDs at t0 only
        if self.rig:
            r = self.leg.rig_forces(q1, q2, w1, w2, *s[I_RIG:I_RIG + 3])
            out.update({"leg.y_body": s[I_RIG], "leg.v_body": s[I_RIG + 1], "leg.F_ground": r["Fn"],
                        "leg.F_ground_t": r["Ft"], "leg.contact": 1.0 if r["Fn"] > 0.0 else 0.0,
                        "leg.penetration": r["d"], "leg.foot_x_world": r["xf"], "leg.foot_y_world": r["yf"]})
        return out

    def rhs(self, t, s):
        ds = np.empty(self.ns)
        if self.network is not None:
            ds[self.i_extra:] = self.network(t, s)
        parts = self.parts(s)
        for i in range(2):
            x, v, qA, qB, F = parts[i]
            ds[6 * i:6 * i + 4] = self.valves[i].derivs(self.u[i], s[6 * i:6 * i + 4])
            ds[6 * i + 4:6 * i + 6] = self.cyls[i].derivs(s[6 * i + 4], s[6 * i + 5], qA, qB, x, v)
        ds[I_LEG] = s[I_LEG + 2]
        ds[I_LEG + 1] = s[I_LEG + 3]
        if self.rig:
            a1, a2, a0, zd = self.leg.rig_accel(*s[I_LEG:I_LEG + 4], *s[I_RIG:I_RIG + 3],
                                                parts[0][4], parts[1][4], self.F_body)
            ds[I_LEG + 2], ds[I_LEG + 3] = a1, a2
            ds[I_RIG], ds[I_RIG + 1], ds[I_RIG + 2] = s[I_RIG + 1], a0, zd
        else:
            ds[I_LEG + 2:I_LEG + 4] = self.leg.accel(*s[I_LEG:I_LEG + 4], parts[0][4], parts[1][4])
        return ds


# ---------------------------------------------------------------- the network of the SSD

PLANT_MODELS = ("ServoValve", "AsymmetricCylinder", "LegMechanics")
PLANT_INPUTS = {("LegMechanics", "F_body")} | {("ServoValve", "u")}
ALGEBRAIC_MODELS = ("VelocityCompensator", "FlowCompensator")   # stateless cores: y(t) = f(u(t))


def system_network(system_dir: Path) -> tuple[dict, set, list]:
    """(component -> model, the sampled components, connections (a, out, b, in)) of the SSD."""
    system = _system(system_dir)
    comps = {c.name: Path(c.source).stem for c in system.components}
    sampled = {c.name for c in system.components if c.sampled}
    conns = [(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in system.connections]
    return comps, sampled, conns


def _order(names: list, conns: list) -> list:
    """The connections' order among `names`, ties by SSD order (as the master); a cycle raises."""
    return kahn_order(names, [(a, b) for a, _, b, _ in conns])


class ModeSwitchState:
    """mode_switch.c as a continuous state: dw/dt = (s - w) / T_blend, s = contact > contact_level
    (the core's exact lag over a step, as h -> 0), u = (1 - w) u_swing + w u_support."""

    def __init__(self, p: dict):
        self.p = p

    def deriv(self, w, contact):
        s = 1.0 if contact > self.p["contact_level"] else 0.0
        return (s - w) / self.p["T_blend"]

    @staticmethod
    def outputs(w, u):
        return {"u": (1.0 - w) * u["u_swing"] + w * u["u_support"], "w": w}


def simulate_monolithic(stop_time: float, overrides: dict | None = None, rtol: float = 1e-9,
                        method: str = "Radau", filter_to_pid_delay: int = 0,
                        system: str = "leg-position") -> dict:
    """Monolithic reference of a leg system (leg-position, -lqr, -fl and the support rig's
    leg-support, -pid, -imc, -improved-imc, -phases); arrays at every sample t_k = k Ts,
    k = 0 .. stop/Ts.

    The network is read from the system's SSD.  The plant (valves, cylinders, leg; the rig's
    body slider and ground contact when leg.support_rig) is one ODE.  Every component annotated
    org.hydroleg.sampled is its C core stepped at t_k (h = Ts), in topological order, its inputs
    the plant's outputs at t_k, the SignalSources' value at t_k and the outputs of the sampled
    cores stepped before it at t_k (no communication delay), its outputs held over
    [t_k, t_k + Ts).  The continuous non-plant components -- VelocityCompensator and
    FlowCompensator (their stateless C cores) and the ModeSwitch (its blend weight a state of the
    ODE), and SignalSources feeding them or the plant (a hoist on leg.F_body) -- are evaluated
    inside the ODE at every time, as the co-simulation does as h -> 0.

    Keys: time, every plant output connector of Plant.signals ("leg.q_hip", "cyl_hip.F_hydraulic",
    "leg.F_ground", ...), every output of every sampled core ("filter.y1", "pid_hip.u", "lqr.u_hip",
    "force_ctrl.u", ...), the SignalSources' "<name>.y" and the continuous components' outputs
    ("flc.u", "switch.w", ...), all at t_k (the controller outputs are the ones computed at t_k).
    filter_to_pid_delay = 1 (diagnostic only, not the reference): the sampled consumers of the
    filter get its output of t_{k-1}, the one-sample delay a Jacobi co-simulation puts between them.
    """
    system_dir = SYSTEM_DIR.parent / system
    prm = parameters(overrides, system_dir)
    net = _Network(system, *system_network(system_dir), prm)
    Ts, plant = net.Ts, net.plant
    n = int(round(stop_time / Ts))
    rec: dict[str, np.ndarray] = {}
    s = plant.initial_state()
    for k, sw in enumerate(net.switches.values()):
        s[plant.i_extra + k] = sw.p["w_start"]
    atol = plant.atol()
    for k in range(n + 1):
        t = k * Ts
        sig = plant.signals(s)
        now, src = net.sample(t, sig, filter_to_pid_delay)
        net.hold(now)
        cval = net.evaluate(t, s, sig)[0] if net.continuous else {}
        for d in (sig, now, src, cval):
            for key, v in d.items():
                if key not in rec:
                    rec[key] = np.empty(n + 1)
                rec[key][k] = v
        if k == n:
            break
        s = _integrate(plant, t, t + Ts, s, method, rtol, atol)
    rec["time"] = np.arange(n + 1) * Ts
    return rec


class _Network:
    """The reference's view of the system's SSD: which components are the plant ODE, which are
    sampled (their C cores stepped at t_k) and which continuous (evaluated inside the ODE), who
    feeds whom, and the cores that compute them."""

    def __init__(self, system: str, comps: dict, sampled: set, conns: list, prm: dict):
        names = list(comps)
        self.sources = [n for n in names if comps[n] == "SignalSource"]
        self.plant_names = [n for n in names if comps[n] in PLANT_MODELS]
        smp = [n for n in names if n in sampled]
        cont = [n for n in names if n not in sampled and n not in self.sources and n not in self.plant_names]
        for n in cont:
            if comps[n] not in ALGEBRAIC_MODELS + ("ModeSwitch",):
                raise ValueError(f"{system}: the reference has no continuous model of {n} ({comps[n]})")
        self.Ts = prm[smp[0]]["Ts"]
        for name in smp[1:]:
            if abs(prm[name]["Ts"] - self.Ts) > 1e-15:
                raise ValueError(f"{name}.Ts = {prm[name]['Ts']} differs from {smp[0]}.Ts = {self.Ts}: "
                                 "one sample clock only")
        self.smp, self.cont = _order(smp, conns), _order(cont, conns)
        self.feeds = self._feeds(system, comps, names, conns)
        self._build(comps, prm)

    def _feeds(self, system, comps, names, conns) -> dict[str, dict[str, tuple[str, str]]]:
        feeds: dict[str, dict[str, tuple[str, str]]] = {n: {} for n in names}   # consumer -> input -> producer
        for a, ao, b, bi in conns:
            if a in self.plant_names and b in self.plant_names:
                continue                      # inside the plant ODE
            if b in self.plant_names and (comps[b], bi) not in PLANT_INPUTS:
                raise ValueError(f"{system}: {b}.{bi} fed from {a}.{ao} is not a plant input of the reference")
            feeds[b][bi] = (a, ao)
        for n in self.smp:
            for bi, (a, ao) in feeds[n].items():
                if a in self.cont:
                    raise ValueError(f"{system}: sampled {n}.{bi} reads the continuous {a}.{ao}: not modelled")
        return feeds

    def _build(self, comps, prm) -> None:
        feeds, cont = self.feeds, self.cont
        self.switches = {n: ModeSwitchState(prm[n]) for n in cont if comps[n] == "ModeSwitch"}
        self.i_sw = {n: k for k, n in enumerate(self.switches)}
        self.plant = Plant(prm, n_extra=len(self.switches))
        self.cores = {n: NamedCore(comps[n], prm[n]) for n in self.smp + self.sources}
        # continuous evaluation: the algebraic cores and a second instance of each source (y = value(t))
        self.ccores = {n: NamedCore(comps[n], prm[n]) for n in cont if n not in self.switches}
        self.srcs_t = {n: NamedCore("SignalSource", prm[n]) for n in self.sources
                       if any(feeds[b].get(i, ("",))[0] == n for b in cont + self.plant_names for i in feeds[b])}
        self.held: dict[str, float] = {}           # '<sampled>.<out>' over the current sample
        self.plant_in = [(b, bi, feeds[b][bi]) for b in self.plant_names for bi in feeds[b]]
        body = feeds.get("leg", {}).get("F_body")
        if body and body[0] in self.sources:   # the rig's hoist at t0 enters the holding forces
            hoist = NamedCore("SignalSource", prm[body[0]])
            hoist.step(0.0, 0.0)
            self.plant.steady = steady_start(prm, hoist["y"])
        self.valve_index = {f"valve_{j}": i for i, j in enumerate(JOINTS)}
        self.continuous = bool(cont or self.srcs_t)
        if self.continuous:
            self.plant.network = self.network

    def evaluate(self, t, s, sig):
        """The continuous non-plant components at (t, s): '<comp>.<out>' values, and the lookup."""
        val, held = {}, self.held
        for n, c in self.srcs_t.items():
            c.step(t, 0.0)
            val[f"{n}.y"] = c["y"]

        def get(a, ao):
            k = f"{a}.{ao}"
            return val[k] if k in val else (held[k] if k in held else sig[k])
        for n in self.cont:
            u = {bi: get(a, ao) for bi, (a, ao) in self.feeds[n].items()}
            if n in self.switches:
                for k, v in ModeSwitchState.outputs(s[self.plant.i_extra + self.i_sw[n]], u).items():
                    val[f"{n}.{k}"] = v
            else:
                c = self.ccores[n]
                c.step(t, 0.0, **u)
                for k in c.iy:
                    val[f"{n}.{k}"] = c[k]
        return val, get

    def _drive(self, b, value) -> None:
        if b in self.valve_index:
            self.plant.u[self.valve_index[b]] = value
        else:
            self.plant.F_body = value

    def network(self, t, s):
        """Inside the ODE: the continuous components drive the plant; the switches' blend rates."""
        val, get = self.evaluate(t, s, self.plant.signals(s))
        for b, bi, (a, ao) in self.plant_in:
            self._drive(b, get(a, ao))
        ds = np.empty(len(self.switches))
        for n, i in self.i_sw.items():
            a, ao = self.feeds[n]["contact"]
            ds[i] = self.switches[n].deriv(s[self.plant.i_extra + i], get(a, ao))
        return ds

    def sample(self, t, sig, filter_to_pid_delay: int):
        """The sources' value(t_k) (their current output; each step gives value(t_{k+1})) and the
        sampled parts at t_k, in signal order, with the plant state at t_k."""
        cores = self.cores
        src = {f"{m}.y": cores[m]["y"] for m in self.sources}
        for m in self.sources:
            cores[m].step(t, self.Ts)
        before = {f"filter.{o}": cores["filter"][o] for o in cores["filter"].iy} if (
            filter_to_pid_delay and "filter" in cores) else {}
        now: dict[str, float] = {}
        for m in self.smp:
            inp = {}
            for bi, (a, ao) in self.feeds[m].items():
                key = f"{a}.{ao}"
                inp[bi] = before[key] if key in before else (
                    src[key] if key in src else (now[key] if key in now else sig[key]))
            cores[m].step(t, self.Ts, **inp)
            for o in cores[m].iy:
                now[f"{m}.{o}"] = cores[m][o]
        return now, src

    def hold(self, now: dict) -> None:
        """The sampled commands held over the sample."""
        self.held.clear()
        self.held.update(now)
        for b, bi, (a, ao) in self.plant_in:
            if f"{a}.{ao}" in self.held:
                self._drive(b, self.held[f"{a}.{ao}"])


def _solve(plant: Plant, span, s, method: str, rtol: float, atol, **kw):
    """solve_ivp with `method`; where it fails on an interval, LSODA on that interval (Radau cannot
    step leg-support-phases' Hunt-Crossley contact near d = 0, where d^n has an unbounded slope;
    LSODA switches to a non-stiff method there: both give the same first peak to 1e-4)."""
    sol = solve_ivp(plant.rhs, span, s, method=method, rtol=rtol, atol=atol, **kw)
    if not sol.success and method != "LSODA":
        sol = solve_ivp(plant.rhs, span, s, method="LSODA", rtol=rtol, atol=atol, **kw)
    return sol


def _integrate(plant: Plant, t0: float, t1: float, s, method: str, rtol: float, atol) -> np.ndarray:
    """The plant over [t0, t1].  On the rig, as a hybrid system: the contact phase's law (or the
    flight phase's, no normal force) continued across d = 0 while the solver locates the crossing
    (a terminal event), then the other phase's from there.  The linear law's force jumps at d = 0
    (c d' of the landing velocity): a stiff solver cannot step across it, only start at it."""
    if not plant.rig:
        sol = _solve(plant, (t0, t1), s, method, rtol, atol)
        if not sol.success:
            raise RuntimeError(f"monolithic reference: solver failed on [{t0}, {t1}]: {sol.message}")
        return sol.y[:, -1].copy()
    leg = plant.leg

    def touch(t, x):
        p = leg.p
        q1, q12 = x[I_LEG], x[I_LEG] + x[I_LEG + 1]
        return p["y_ground"] - (x[I_RIG] - p["l_femur"] * math.cos(q1) - p["l_tibia"] * math.cos(q12))
    touch.terminal = True
    ta, stuck = t0, 0
    if leg.contact_mode is None:
        leg.contact_mode = touch(t0, s) > 0.0
    while True:
        touch.direction = -1.0 if leg.contact_mode else 1.0
        sol = _solve(plant, (ta, t1), s, method, rtol, atol, events=touch)
        if not sol.success:
            raise RuntimeError(f"monolithic reference: solver failed on [{ta}, {t1}]: {sol.message}")
        s = sol.y[:, -1].copy()
        if sol.status == 0:
            return s
        leg.contact_mode = not leg.contact_mode        # touch-down or lift-off at sol.t[-1]
        stuck = stuck + 1 if sol.t[-1] - ta < 1e-12 else 0
        ta = sol.t[-1]
        if stuck > 4:     # the crossing found again and again at one instant: the C law (d > 0) to t1
            leg.contact_mode = None
            sol = _solve(plant, (ta, t1), s, method, rtol, atol)
            if not sol.success:
                raise RuntimeError(f"monolithic reference: contact chatters at t = {ta}: {sol.message}")
            return sol.y[:, -1].copy()
        if t1 - ta <= 1e-15:
            return s
