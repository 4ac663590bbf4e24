"""Monolithic reference of the SSP systems hdu-step / hdu-variable-load / hdu-compensation /
hdu-step-split (one ODE, stiff solver).

The SSP couples three FMUs: reference (SignalSource) -> controller
(ForceController, sampled PID) -> hdu (VariableLoadHDU, the stiff plant),
hdu.F_out -> controller.F_meas.  Here the same equations are ONE simulation
without co-simulation:

  plant       the 7 states of components/variable_load_hdu/variable_load_hdu.c
              (valve y1, xv, vv; chamber pressures p1, p2; piston x, v), the
              right-hand side of its Python port ssp/references/hdu.py
              (PythonHDU.rhs), integrated with scipy's Radau (rtol 1e-10 by
              default, absolute tolerances scaled per state) instead of the
              core's BS23;
  controller  the sampled PID of components/common/hl_pid.c, ported below
              (error on the force-sensor voltage, derivative filter, output
              filter, saturation, conditional anti-windup), evaluated exactly
              at its sample instants t_k = k Ts with F_meas = F_out(t_k) and
              F_ref = y(t_k) -- no communication delay -- and its output u_k
              held over [t_k, t_k + Ts) (zero-order hold);
  reference   components/signal_source/signal_source.c, ported below.

hdu-step-split couples ServoValve -> AsymmetricCylinder -> VariableLoad in place of the one
VariableLoadHDU: coupled exactly they are its equations (split_as_hdu maps their parameters,
and refuses what has no counterpart), so its reference is this one under its connector names
(load.F_out, cyl.pA, ...).

No FMU and no C core is called: the reference is independent of what the
co-simulation runs (tests/test_hdu_reference.py checks it against the C cores
stepped standalone).  Parameters: each component's TOML default, then the
system's .ssv values (ssp/systems/<system>/*.ssv, read from the source
tree), then `overrides` with the SSP names ("hdu.K0", "controller.Kp", ...).

The only delay left is the one the discrete controller defines itself (the
zero-order hold of u).  Contrast: a Jacobi co-simulation at step h gives the
valve u_k only at t_k + h; Gauss-Seidel (reference, controller, hdu) gives it
at t_k, so at h <= Ts it differs from this reference by the integrators'
error only.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from hydroleg.fmus import paths
from hydroleg.ssp.references.hdu import PythonHDU
from hydroleg.ssp.references.leg_system import component_table, system_components, system_parameters

SYSTEMS_DIR = paths.SYSTEMS
I_Y1, I_XV, I_VV, I_P1, I_P2, I_X, I_V = range(7)


HDU_MODELS = {"SignalSource", "ForceController", "VariableLoadHDU"}
# hdu-step-split: the HDU as three FMUs at its power bonds (components/variable_load/README.md)
SPLIT_MODELS = {"SignalSource", "ForceController", "ServoValve", "AsymmetricCylinder", "VariableLoad"}
SPLIT_HDU = "hdu"   # the role name the split's plant takes in parameters() and roles()
# the reference's plant outputs under the split's connector names (pL and Q2 have none)
SPLIT_OUTPUTS = {"F_out": ("VariableLoad", "F_out"), "x_piston": ("VariableLoad", "x_F"),
                 "v_piston": ("VariableLoad", "v_piston"), "p1": ("AsymmetricCylinder", "pA"),
                 "p2": ("AsymmetricCylinder", "pB"), "xv": ("ServoValve", "xv"), "Q1": ("ServoValve", "qA")}


def _models(system: str) -> set:
    return set(system_components(SYSTEMS_DIR / system).values())


def is_split(system: str) -> bool:
    """True for a system whose HDU is ServoValve + AsymmetricCylinder + VariableLoad."""
    return _models(system) == SPLIT_MODELS


def parameters(overrides: dict | None = None, system: str = "hdu-step") -> dict[str, dict]:
    """component -> {parameter: value}: TOML defaults, then the system's .ssv, then overrides.
    A split system's valve, cylinder and load become one VariableLoadHDU parameter set under
    the role name SPLIT_HDU (split_as_hdu)."""
    system_dir = SYSTEMS_DIR / system
    comps = system_components(system_dir)
    models = set(comps.values())
    if models == SPLIT_MODELS:
        prm = system_parameters(system_dir, overrides)
        by_model = {m: prm[n] for n, m in comps.items()}
        return {**{n: prm[n] for n, m in comps.items() if m in ("SignalSource", "ForceController")},
                SPLIT_HDU: split_as_hdu(by_model["ServoValve"], by_model["AsymmetricCylinder"],
                                        by_model["VariableLoad"])}
    if models not in (HDU_MODELS, HDU_MODELS | {"LoadCompensator"}):
        raise ValueError(f"{system}: the reference models {sorted(HDU_MODELS)} (and a LoadCompensator), "
                         f"or {sorted(SPLIT_MODELS)}; the system has {sorted(models)}")
    return system_parameters(system_dir, overrides)


def split_as_hdu(valve: dict, cyl: dict, load: dict) -> dict:
    """VariableLoadHDU's parameters for ServoValve + AsymmetricCylinder + VariableLoad coupled
    exactly (what hdu-step-split's co-simulation converges to).  Refused (ValueError naming
    each) where the parts have no VariableLoadHDU counterpart: a solenoid lag or an overlap,
    a rod (the HDU's cylinder is symmetric), friction or end stops in the cylinder (they are
    the load's), start pressures other than (ps + p0)/2, a load stroke other than the
    cylinder's."""
    ps, p0 = valve["ps"], valve["p0"]
    need = {"valve.T_sol": (valve["T_sol"], 0.0), "valve.overlap_pos": (valve["overlap_pos"], 0.0),
            "valve.overlap_neg": (valve["overlap_neg"], 0.0), "cyl.d_rod": (cyl["d_rod"], 0.0),
            **{f"cyl.{k}": (cyl[k], 0.0) for k in ("F_s", "F_c", "b_v", "k_endstop", "d_endstop")},
            "load.L": (load["L"], cyl["stroke"])}
    if cyl.get("init_steady", 0.0) == 0.0:   # the given start: the HDU's at rest, unloaded
        need.update({"cyl.pA_start": (cyl["pA_start"], 0.5 * (ps + p0)), "cyl.pB_start": (cyl["pB_start"], 0.5 * (ps + p0)),
                     "load.x_start": (load.get("x_start", 0.0), 0.0)})
    else:                                    # the steady start: the HDU's, with the cylinder's tank pressure
        need.update({"cyl.p0": (cyl["p0"], p0), "cyl.ps": (cyl["ps"], ps)})
    bad = [f"{k} = {v!r} (needs {want!r})" for k, (v, want) in need.items() if v != want]
    if bad:
        raise ValueError("the split HDU has no VariableLoadHDU counterpart: " + "; ".join(bad))
    p = {v.name: float(v.start) for v in component_table("VariableLoadHDU").parameters}
    p.update({k: valve[k] for k in ("Ka", "Kxv", "Kvf", "omega_mf", "zeta_mf", "xv_max", "Kd", "ps", "p0",
                                    "dp_lam", "t_sat_max")})
    p.update({"Ap": 0.25 * math.pi * cyl["D_bore"] ** 2, "L": cyl["stroke"], "Vg1": cyl["V_hoseA"] + cyl["V_deadA"],
              "Vg2": cyl["V_hoseB"] + cyl["V_deadB"], "Cip": cyl["C_leak"], "Cep": 0.0, "beta_e": cyl["beta_eff"],
              "k_p_max": cyl["k_p_max"], "emulated_load": 0.0})
    p["x_start"] = load.get("x_start", 0.0)
    p["init_steady"] = 1.0 if cyl.get("init_steady", 0.0) != 0.0 else 0.0
    p.update({k: load[k] for k in ("m_t", "L0", "K0", "M", "Bp0", "N", "variable_load", "F_coulomb", "v_coulomb",
                                   "b_viscous", "k_endstop", "d_endstop")})
    return p


def split_names(system: str) -> dict[str, str]:
    """'hdu.<key>' of the reference -> the split system's connector ('load.F_out', ...)."""
    by_model = {m: n for n, m in system_components(SYSTEMS_DIR / system).items()}
    return {f"{SPLIT_HDU}.{k}": f"{by_model[m]}.{v}" for k, (m, v) in SPLIT_OUTPUTS.items()}


def roles(system: str = "hdu-step") -> tuple[str, str, str]:
    """Names of the (SignalSource, ForceController, VariableLoadHDU) components of the system
    (for a split system the plant's role name SPLIT_HDU)."""
    by_model = {m: n for n, m in system_components(SYSTEMS_DIR / system).items()}
    return by_model["SignalSource"], by_model["ForceController"], by_model.get("VariableLoadHDU", SPLIT_HDU)


def compensator(system: str = "hdu-step") -> str | None:
    """Name of the system's LoadCompensator component (hdu-compensation), or None."""
    by_model = {m: n for n, m in system_components(SYSTEMS_DIR / system).items()}
    return by_model.get("LoadCompensator")


# ---------------------------------------------------------------- sampled parts (ported from C)

def signal_value(p: dict, t: float) -> float:
    """components/signal_source/signal_source.c value(t)."""
    if p["end_time"] > 0.0 and t >= p["end_time"] - 1e-12:
        return p["end_value"]
    y = p["offset"]
    if t >= p["step_time"] - 1e-12:
        y += p["step_height"]
    r = min(max((t - p["ramp_start"]) / p["ramp_duration"], 0.0), 1.0)
    y += p["ramp_height"] * r
    if t >= p["sine_start"] - 1e-12:
        y += p["sine_amplitude"] * math.sin(2.0 * math.pi * p["sine_freq"] * (t - p["sine_start"]) + p["sine_phase"])
    return y


class PID:
    """components/common/hl_pid.c with the ForceController's error e = K_F (F_ref - F_meas)."""

    def __init__(self, p: dict):
        self.p = p
        self.a_d = math.exp(-p["Ts"] / p["Td_f"])
        self.a_o = math.exp(-p["Ts"] / p["T_out"]) if p["T_out"] > 0.0 else 0.0
        self.I = self.w = self.f = self.u = self.e = 0.0

    def sample(self, F_ref: float, F_meas: float) -> float:
        p = self.p
        e = p["K_F"] * (F_ref - F_meas)
        d = p["Kd"] / p["Td_f"] * (e - self.w)
        v = p["Kp"] * e + self.I + d
        f = self.a_o * self.f + (1.0 - self.a_o) * v
        out = min(max(f, p["u_min"]), p["u_max"])
        pushing_out = (f > p["u_max"] and e > 0.0) or (f < p["u_min"] and e < 0.0)
        if not (p["anti_windup"] and pushing_out):
            self.I += p["Ki"] * p["Ts"] * e
        self.w = self.a_d * self.w + (1.0 - self.a_d) * e
        self.f, self.u, self.e = f, out, e
        return out


# ---------------------------------------------------------------- the plant

class Plant(PythonHDU):
    """The VariableLoadHDU equations (PythonHDU.rhs) with tolerances for a tight stiff solve."""

    def initial_state(self) -> np.ndarray:
        s = np.zeros(7)
        s[I_P1] = s[I_P2] = 0.5 * (self.p["ps"] + self.p["p0"])
        s[I_X] = self.p.get("x_start", 0.0)
        if self.p.get("init_steady", 1.0) != 0.0:
            s = self.steady()["state"]
        return s

    def steady(self) -> dict:
        """VariableLoadHDU's steady start (variable_load_hdu.c steady_start, README "Steady
        start"), reproduced: at rest at x_start, Ap pL = K x (inside the stroke), p1 + p2 =
        ps + p0, the spool at the opening that feeds Cip pL; u_hold = xv / (Ka Kxv)."""
        p, x = self.p, self.p.get("x_start", 0.0)
        K, _ = self._load(x)
        p1 = (K * x / p["Ap"] + (p["ps"] + p["p0"])) / 2.0
        p2 = p["ps"] + p["p0"] - p1
        q = p["Cip"] * (p1 - p2)
        sq = lambda dp: dp / math.sqrt(math.sqrt(dp * dp + p["dp_lam"] ** 2))
        xv = 0.0
        if q > 0.0:
            xv = self._limit(q / (p["Kd"] * sq(p["ps"] - p1)))
        elif q < 0.0:
            xv = self._limit(q / (p["Kd"] * sq(p1 - p["p0"])))
        return {"state": np.array([xv, xv, 0.0, p1, p2, x, 0.0]), "u_hold": xv / (p["Ka"] * p["Kxv"])}

    def atol(self, scale: float = 1e-4) -> np.ndarray:
        """Absolute tolerances: `scale` x the core's own ones (hl_create in variable_load_hdu.c)."""
        p = self.p
        xs = p["xv_max"] * 1e-3
        return scale * np.array([xs, xs, xs * p["omega_mf"], p["ps"] * 1e-6, p["ps"] * 1e-6, 1e-9, 1e-7])

    def outputs(self, s) -> dict:
        K, B = self._load(s[I_X])
        qA, qB = self._flows(s[I_XV], s[I_P1], s[I_P2])
        return {"F_out": K * s[I_X] + B * s[I_V], "x_piston": s[I_X], "v_piston": s[I_V], "p1": s[I_P1],
                "p2": s[I_P2], "pL": s[I_P1] - s[I_P2], "Q1": qA, "Q2": -qB, "xv": self._limit(s[I_XV])}


PLANT_KEYS = ("F_out", "x_piston", "v_piston", "p1", "p2", "pL", "Q1", "Q2", "xv")


def _start_command(ctrl: dict, hdu: dict, plant: Plant, initial_state, initial_command: float) -> float:
    """The controller's start, held in its integrator, output filter and output (e = 0):
    initial_command, or with ForceController init_steady (and the plant at its own start) the
    HDU's u_hold, as in the FMUs."""
    if initial_state is not None or initial_command != 0.0 or ctrl.get("init_steady", 0.0) == 0.0 \
            or hdu.get("init_steady", 1.0) == 0.0:
        return initial_command
    return plant.steady()["u_hold"]


def simulate_monolithic(stop_time: float, overrides: dict | None = None, system: str = "hdu-step",
                        rtol: float = 1e-10, method: str = "Radau", substeps: int = 1,
                        initial_state: np.ndarray | None = None, initial_command: float = 0.0,
                        command_delay: int = 0, reference_lead: int = 0) -> dict:
    """Monolithic reference of an HDU system; arrays at t = j Ts / substeps, j = 0 .. stop substeps / Ts.

    Keys: time, reference.y, controller.u / e_V / u_int (the sample taken at the latest
    t_k <= t, as the FMU outputs them), hdu.<F_out, x_piston, v_piston, p1, p2, pL, Q1,
    Q2, xv>.  substeps > 1 also records the plant between the samples (for plots).
    initial_state / initial_command: start elsewhere than at rest (for tests; the controller
    then holds initial_command in its integrator and output filter, as at e = 0).

    Diagnostics only, not the reference (both 0 by default):
    command_delay = 1: the plant gets u_(k-1) over [t_k, t_k + Ts), the one-sample delay
    a Jacobi co-simulation at h = Ts puts between controller and valve;
    reference_lead = 1: the controller at t_k gets F_ref = y(t_(k+1)), what a
    Gauss-Seidel co-simulation at h = Ts gives it (the source steps first and
    publishes its value at the end of the step).
    """
    if command_delay not in (0, 1) or reference_lead not in (0, 1):
        raise ValueError("command_delay and reference_lead are 0 or 1 (samples)")
    prm = parameters(overrides, system)
    rname, cname, hname = roles(system)
    Ts = prm[cname]["Ts"]
    n = int(round(stop_time / Ts))
    if abs(n * Ts - stop_time) > 1e-9 * max(1.0, stop_time):
        raise ValueError(f"stop_time {stop_time} is not a multiple of the controller's Ts = {Ts}")
    plant = Plant(prm[hname])
    pid = PID(prm[cname])
    comp_name = compensator(system)
    comp = None
    if comp_name is not None:
        # the sampled compensator (hdu-compensation): its C core, stepped at the sample instants
        # with the same u_k and F(t_k) as the controller; the valve gets u_out = u_k + u_c,k
        from hydroleg.ssp.references.leg_system import NamedCore
        if abs(prm[comp_name]["Ts"] - Ts) > 1e-15:
            raise ValueError(f"{comp_name}.Ts = {prm[comp_name]['Ts']} differs from {cname}.Ts = {Ts}")
        comp = NamedCore("LoadCompensator", prm[comp_name])
    pid.I = pid.f = pid.u = initial_command = _start_command(prm[cname], prm[hname], plant, initial_state, initial_command)
    u_prev = initial_command                  # the command of the previous sample (command_delay)
    s = plant.initial_state() if initial_state is None else np.array(initial_state, float)
    atol = plant.atol()
    m = n * substeps + 1
    rec = {"time": np.arange(m) * (Ts / substeps)}
    for k in (f"{rname}.y", f"{cname}.u", f"{cname}.e_V", f"{cname}.u_int") + tuple(f"{hname}.{k}" for k in PLANT_KEYS):
        rec[k] = np.empty(m)

    def put(j, s, ref):
        for key, v in plant.outputs(s).items():
            rec[f"{hname}.{key}"][j] = v
        rec[f"{rname}.y"][j] = ref
        rec[f"{cname}.u"][j], rec[f"{cname}.e_V"][j], rec[f"{cname}.u_int"][j] = pid.u, pid.e, pid.I

    for k in range(n + 1):
        t = k * Ts
        ref = signal_value(prm[rname], t)
        F = plant.outputs(s)["F_out"]
        if k < n:
            pid.sample(signal_value(prm[rname], t + reference_lead * Ts), F)   # u_k from the plant at t_k
            u_k = pid.u
            if comp is not None:
                comp.step(t, Ts, u_in=u_k, F_meas=F)
                u_k = comp["u_out"]
            plant.u = u_prev if command_delay else u_k                        # no delay in the reference
            u_prev = u_k
        put(k * substeps, s, ref)
        if k == n:
            break
        t_eval = t + Ts * np.arange(1, substeps + 1) / substeps
        t_eval[-1] = t + Ts
        sol = solve_ivp(plant.rhs, (t, t + Ts), s, method=method, rtol=rtol, atol=atol, t_eval=t_eval)
        if not sol.success:
            raise RuntimeError(f"HDU monolithic reference: solver failed on [{t}, {t + Ts}]: {sol.message}")
        for i in range(substeps - 1):
            put(k * substeps + 1 + i, sol.y[:, i], signal_value(prm[rname], t_eval[i]))
        s = sol.y[:, -1].copy()
    if is_split(system):   # the plant's outputs under the split's connector names
        names = split_names(system)
        rec = {names.get(k, k): v for k, v in rec.items() if not k.startswith(f"{SPLIT_HDU}.") or k in names}
    return rec


def static_balance(F_ref: float, overrides: dict | None = None, system: str = "hdu-step") -> dict:
    """Closed-loop equilibrium for a constant reference F_ref (v = 0, e = 0).

    Force: F_out = F_ref (integral action), so K(x) x = F_ref and Ap pL = F_ref
    (friction and end stops vanish at v = 0 inside the stroke).  Flows: with
    Cep = 0 and the spool open by xv > 0, Kd xv sq(ps - p1) = Cip pL =
    Kd xv sq(p2 - p0), hence ps - p1 = p2 - p0 and p1 = (ps + p0 + pL)/2;
    then xv, y1 = xv and the held command u = I = xv / (Ka Kxv).
    Returns the state vector and the integrator value.
    """
    prm = parameters(overrides, system)
    p = prm[roles(system)[2]]
    if p["Cep"] != 0.0 or F_ref <= 0.0:
        raise ValueError("static_balance covers Cep = 0 and F_ref > 0 only")
    plant = Plant(p)
    x = brentq(lambda x: plant._load(x)[0] * x - F_ref, 0.0, F_ref / p["K0"] if p["K0"] > 0 else p["L"])
    pL = F_ref / p["Ap"]
    p1 = 0.5 * (p["ps"] + p["p0"] + pL)
    p2 = p1 - pL
    sq = lambda dp: dp / math.sqrt(math.sqrt(dp * dp + p["dp_lam"] ** 2))
    xv = p["Cip"] * pL / (p["Kd"] * sq(p["ps"] - p1))
    u = xv / (p["Ka"] * p["Kxv"])
    s = np.array([xv, xv, 0.0, p1, p2, x, 0.0])
    return {"state": s, "u": u, "x": x, "pL": pL, "p1": p1, "p2": p2, "xv": xv}
