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
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from fmus import build, table as tbl
from fmus.ccompile import component_dir, load_core

SYSTEM_DIR = build.ROOT / "ssp" / "systems" / "leg-position"
JOINTS = ("hip", "knee")
_SSD_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
           "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}


def _table(model: str) -> tbl.Table:
    return tbl.load(component_dir(model) / f"{model}.toml")


def read_ssv(path: Path) -> dict:
    out = {}
    for p in ET.parse(path).getroot().iter(f"{{{_SSD_NS['ssv']}}}Parameter"):
        child = list(p)[0]
        tag = child.tag.split("}")[1]
        v = child.get("value")
        if tag == "Boolean":
            out[p.get("name")] = 1.0 if v.strip().lower() in ("true", "1") else 0.0
        else:
            out[p.get("name")] = float(v)
    return out


def system_components(system_dir: Path = SYSTEM_DIR) -> dict[str, str]:
    """component name -> model (the FMU's name) from the SystemStructure.ssd."""
    root = ET.parse(system_dir / "SystemStructure.ssd").getroot()
    return {c.get("name"): Path(c.get("source")).stem
            for c in root.iter(f"{{{_SSD_NS['ssd']}}}Component")}


def system_parameters(system_dir: Path, overrides: dict | None = None) -> dict[str, dict]:
    """component -> {parameter: value} of an SSP system's sources: TOML defaults, then the
    component's .ssv, then overrides '<component>.<parameter>' (shared by the references)."""
    comps = system_components(system_dir)
    out = {}
    for name, model in comps.items():
        p = {v.name: float(v.start) for v in _table(model).parameters}
        ssv = system_dir / f"{name}.ssv"
        if ssv.exists():
            p.update(read_ssv(ssv))
        out[name] = p
    for key, value in (overrides or {}).items():
        cname = max((c for c in comps if key.startswith(c + ".")), key=len, default=None)
        if cname is None:
            raise KeyError(f"override {key!r}: expected '<component>.<variable>' with a known component")
        vname = key[len(cname) + 1:]
        if vname not in out[cname]:
            raise KeyError(f"override {key!r}: {vname!r} is not a parameter of {comps[cname]}")
        out[cname][vname] = float(value)
    return out


def parameters(overrides: dict | None = None, system_dir: Path = SYSTEM_DIR) -> dict[str, dict]:
    """component -> {parameter: value}: TOML defaults, then the .ssv, then overrides."""
    out = system_parameters(system_dir, overrides)
    # lumped hoses in place of the transmission lines (see the module docstring)
    for j in JOINTS:
        cyl, tdef = out[f"cyl_{j}"], {v.name: v.start for v in _table("AsymmetricCylinder").parameters}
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

    def step(self, t: float, h: float, **inputs) -> None:
        for k, v in inputs.items():
            self.c.u[self.iu[k]] = v
        rc = self.c.step(t, h)
        if rc:
            raise RuntimeError(self.c.last_error())

    def __getitem__(self, name: str) -> float:
        return self.c.y[self.iy[name]]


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


class Leg:
    """leg_mechanics.c."""

    def __init__(self, p: dict):
        self.p = p
        self.j = [{k: p[f"{k}_{n}"] for k in ("a", "b", "theta0", "L_retracted", "q", "damp")
                   if f"{k}_{n}" in p} for n in JOINTS]
        for jt, n in zip(self.j, JOINTS):
            jt["q_min"], jt["q_max"] = p[f"q_{n}_min"], p[f"q_{n}_max"]

    @staticmethod
    def length(jt, q):
        phi = q + jt["theta0"]
        return math.sqrt(jt["a"] ** 2 + jt["b"] ** 2 - 2.0 * jt["a"] * jt["b"] * math.cos(phi))

    def lever(self, i, q):
        jt = self.j[i]
        return jt["a"] * jt["b"] * math.sin(q + jt["theta0"]) / self.length(jt, q)

    def piston(self, i, q, w):
        """x = L(q) - L_retracted, v = lever dq."""
        jt = self.j[i]
        return self.length(jt, q) - jt["L_retracted"], self.lever(i, q) * w

    def limit_torque(self, i, q, w):
        k, d = self.p["k_limit"], self.p["d_limit"]
        jt = self.j[i]
        if q < jt["q_min"]:
            return max(0.0, k * (jt["q_min"] - q) - d * w)
        if q > jt["q_max"]:
            return min(0.0, k * (jt["q_max"] - q) - d * w)
        return 0.0

    def accel(self, q1, q2, w1, w2, F1, F2):
        p = self.p
        l1, m1, m2 = p["l_femur"], p["m_femur"], p["m_tibia"]
        d1, d2 = p["c_femur"] * l1, p["c_tibia"] * p["l_tibia"]
        I1, I2, g = p["I_femur"], p["I_tibia"], p["g"]
        c2, h = math.cos(q2), m2 * l1 * d2 * math.sin(q2)
        B0 = I1 + m1 * d1 * d1 + I2 + m2 * (l1 * l1 + d2 * d2 + 2.0 * l1 * d2 * c2)
        B1 = I2 + m2 * (d2 * d2 + l1 * d2 * c2)
        B2 = I2 + m2 * d2 * d2
        cq = (-h * (2.0 * w1 * w2 + w2 * w2), h * w1 * w1)
        s12 = math.sin(q1 + q2)
        G = (g * (m1 * d1 + m2 * l1) * math.sin(q1) + g * m2 * d2 * s12, g * m2 * d2 * s12)
        tau = []
        for i, (q, w, F) in enumerate(((q1, w1, F1), (q2, w2, F2))):
            tau.append(F * self.lever(i, q) - self.j[i]["damp"] * w + self.limit_torque(i, q, w) - cq[i] - G[i])
        det = B0 * B2 - B1 * B1
        return (B2 * tau[0] - B1 * tau[1]) / det, (B0 * tau[1] - B1 * tau[0]) / det


# state layout: per joint j (0 hip, 1 knee) valve at 6 j + 0..3, pA at 6 j + 4, pB at 6 j + 5; leg at 12..15
NS = 16
I_LEG = 12


class Plant:
    def __init__(self, prm: dict):
        self.valves = [Valve(prm[f"valve_{j}"]) for j in JOINTS]
        self.cyls = [Cylinder(prm[f"cyl_{j}"]) for j in JOINTS]
        self.leg = Leg(prm["leg"])
        self.u = [0.0, 0.0]

    def initial_state(self) -> np.ndarray:
        s = np.zeros(NS)
        for i in range(2):
            s[6 * i + 4] = self.cyls[i].p["pA_start"]
            s[6 * i + 5] = self.cyls[i].p["pB_start"]
        lp = self.leg.p
        s[I_LEG:] = (lp["q_hip_start"], lp["q_knee_start"], lp["dq_hip_start"], lp["dq_knee_start"])
        return s

    def atol(self) -> np.ndarray:
        a = np.empty(NS)
        for i, v in enumerate(self.valves):
            sc = v.p["xv_max"] * 1e-6
            a[6 * i:6 * i + 4] = (sc, sc, sc * v.p["omega_mf"], sc / v.p["Kxv"])
            a[6 * i + 4:6 * i + 6] = 1.0     # Pa (pressures ~ 1e7: rtol dominates)
        a[I_LEG:I_LEG + 2] = 1e-10
        a[I_LEG + 2:] = 1e-9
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

    def rhs(self, t, s):
        ds = np.empty(NS)
        parts = self.parts(s)
        for i in range(2):
            x, v, qA, qB, F = parts[i]
            ds[6 * i:6 * i + 4] = self.valves[i].derivs(self.u[i], s[6 * i:6 * i + 4])
            ds[6 * i + 4:6 * i + 6] = self.cyls[i].derivs(s[6 * i + 4], s[6 * i + 5], qA, qB, x, v)
        ds[I_LEG] = s[I_LEG + 2]
        ds[I_LEG + 1] = s[I_LEG + 3]
        ds[I_LEG + 2:] = self.leg.accel(*s[I_LEG:I_LEG + 4], parts[0][4], parts[1][4])
        return ds


CONTROLLERS = {("PID", "PID"): "pid", ("LQR",): "lqr", ("FeedbackLinearisation",): "fl"}


def controller_kind(system_dir: Path) -> tuple[str, list[str]]:
    """Which of the leg-position controllers the system has: ("pid" | "lqr" | "fl", names)."""
    comps = system_components(system_dir)
    ctrl = sorted((n for n, m in comps.items() if m in ("PID", "LQR", "FeedbackLinearisation")))
    kind = CONTROLLERS.get(tuple(sorted(comps[n] for n in ctrl)))
    expected = {"SignalSource", "ButterworthFilter", "ServoValve", "AsymmetricCylinder", "LegMechanics"}
    if kind is None or set(comps.values()) - expected - {"PID", "LQR", "FeedbackLinearisation"}:
        raise ValueError(f"{system_dir.name}: the reference models leg-position with two PIDs, one LQR or "
                         f"one FeedbackLinearisation; the system has {sorted(set(comps.values()))}")
    return kind, ctrl


def simulate_monolithic(stop_time: float, overrides: dict | None = None, rtol: float = 1e-9,
                        method: str = "Radau", filter_to_pid_delay: int = 0,
                        system: str = "leg-position") -> dict:
    """Monolithic reference of leg-position (or leg-position-lqr / -fl: the same plant under the
    LQR or the FL controller core); arrays at every sample t_k = k Ts, k = 0 .. stop/Ts.

    Keys: time, leg.q_hip/q_knee/dq_hip/dq_knee, ref_<j>.y, filter.y1/y2/dy1/dy2,
    valve_<j>.xv/qA/qB, cyl_<j>.pA/pB/F_piston and the controller's commands: pid_<j>.u/u_pid,
    or lqr.u_<j>, or fl.u_<j> (values at t_k; the controller outputs are the ones computed at
    t_k and held over [t_k, t_k + Ts)).  The LQR gets F_<j> = the cylinder's F_hydraulic
    (Ap pA - alpha Ap pB) at t_k, the FL the chamber pressures at t_k, as their SSP connections.
    filter_to_pid_delay = 1 (diagnostic only, not the reference): the controller at t_k gets the
    filter output of t_{k-1}, the one-sample delay a Jacobi co-simulation puts between them.
    """
    system_dir = SYSTEM_DIR.parent / system
    kind, cnames = controller_kind(system_dir)
    prm = parameters(overrides, system_dir)
    Ts = prm[cnames[0]]["Ts"]
    for name in cnames[1:] + ["filter"]:
        if abs(prm[name]["Ts"] - Ts) > 1e-15:
            raise ValueError(f"{name}.Ts = {prm[name]['Ts']} differs from {cnames[0]}.Ts = {Ts}: one sample clock only")
    plant = Plant(prm)
    refs = [NamedCore("SignalSource", prm[f"ref_{j}"]) for j in JOINTS]
    filt = NamedCore("ButterworthFilter", prm["filter"])
    if kind == "pid":
        pids = [NamedCore("PID", prm[f"pid_{j}"]) for j in JOINTS]
    else:
        ctrl = NamedCore("LQR" if kind == "lqr" else "FeedbackLinearisation", prm[kind])
    n = int(round(stop_time / Ts))
    cmd_keys = ([f"pid_{j}.{v}" for j in JOINTS for v in ("u", "u_pid")] if kind == "pid"
                else [f"{kind}.u_{j}" for j in JOINTS])
    keys = (["leg.q_hip", "leg.q_knee", "leg.dq_hip", "leg.dq_knee", "filter.y1", "filter.y2", "filter.dy1",
             "filter.dy2"] + cmd_keys + [f"{c}_{j}.{v}" for j in JOINTS for c, v in
                                         (("ref", "y"), ("valve", "xv"), ("valve", "qA"), ("valve", "qB"),
                                          ("cyl", "pA"), ("cyl", "pB"), ("cyl", "F_piston"))])
    rec = {k: np.empty(n + 1) for k in keys}
    rec["time"] = np.arange(n + 1) * Ts
    s = plant.initial_state()
    atol = plant.atol()
    for k in range(n + 1):
        t = k * Ts
        # sampled parts at t_k, in signal order, with the plant state at t_k
        ref = [r["y"] for r in refs]        # value(t_k): the source's current output
        for r in refs:
            r.step(t, Ts)                   # -> value(t_{k+1}) for the next sample
        held = [(filt[f"y{i + 1}"], filt[f"dy{i + 1}"]) for i in range(2)]
        filt.step(t, Ts, x1=s[I_LEG], x2=s[I_LEG + 1])
        if not filter_to_pid_delay:
            held = [(filt[f"y{i + 1}"], filt[f"dy{i + 1}"]) for i in range(2)]
        if kind == "pid":
            for i, pid in enumerate(pids):
                pid.step(t, Ts, q_ref=ref[i], q_meas=held[i][0], dq_meas=held[i][1])
                plant.u[i] = pid["u"]
        else:
            meas = {}
            for i, j in enumerate(JOINTS):
                meas.update({f"q_ref_{j}": ref[i], f"q_{j}": held[i][0], f"dq_{j}": held[i][1]})
                pA, pB = s[6 * i + 4], s[6 * i + 5]
                if kind == "lqr":
                    cyl = plant.cyls[i]
                    meas[f"F_{j}"] = cyl.Ap * pA - cyl.alpha * cyl.Ap * pB
                else:
                    meas.update({f"pA_{j}": pA, f"pB_{j}": pB})
            ctrl.step(t, Ts, **meas)
            plant.u[:] = [ctrl[f"u_{j}"] for j in JOINTS]
        parts = plant.parts(s)
        rec["leg.q_hip"][k], rec["leg.q_knee"][k], rec["leg.dq_hip"][k], rec["leg.dq_knee"][k] = s[I_LEG:]
        for c in ("y1", "y2", "dy1", "dy2"):
            rec[f"filter.{c}"][k] = filt[c]
        for i, j in enumerate(JOINTS):
            x, v, qA, qB, F = parts[i]
            rec[f"ref_{j}.y"][k] = ref[i]
            if kind == "pid":
                rec[f"pid_{j}.u"][k] = pids[i]["u"]
                rec[f"pid_{j}.u_pid"][k] = pids[i]["u_pid"]
            else:
                rec[f"{kind}.u_{j}"][k] = ctrl[f"u_{j}"]
            rec[f"valve_{j}.xv"][k] = plant.valves[i].limit(s[6 * i + 1])
            rec[f"valve_{j}.qA"][k], rec[f"valve_{j}.qB"][k] = qA, qB
            rec[f"cyl_{j}.pA"][k], rec[f"cyl_{j}.pB"][k] = s[6 * i + 4], s[6 * i + 5]
            rec[f"cyl_{j}.F_piston"][k] = F
        if k == n:
            break
        sol = solve_ivp(plant.rhs, (t, t + Ts), s, method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"monolithic reference: solver failed on [{t}, {t + Ts}]: {sol.message}")
        s = sol.y[:, -1].copy()
    return rec
