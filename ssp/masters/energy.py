"""Energy residuals of the power bonds (org.hydroleg.power-bonds, ssp/reader.py), after
Sadjina et al. 2017, "Energy conservation-based co-simulation" (ECCO).

A bond joins side a (the power it sends: a.effort x a.flow) and side b (the power it
receives: b.effort x b.flow), each computed from that component's own port values.  Over the
step [t_k, t_k+1] each side's energy is the integral of its power, with the values the
component itself used: an input is held over the step (the value recorded at t_k+1 is the
one set for the step), an output is integrated by the trapezoidal rule between the
communication points.  The energy residual of the step is

    dE_k = E_a,k - E_b,k - (W_k+1 - W_k)   (sent by a minus received by b; > 0: lost)

W the energy in transit in the bond's transmission line, if it has one (line_energy: a TLM
line holds T (c_a^2 + c_b^2) / (4 Zc)).  With continuous (monolithic) coupling dE_k = 0.  A
zero-order hold makes dE_k = O(h^2) per step (first order over a run: for a held effort e_k
and flow f_k, dE_k ~ h^2/2 (f e' - e f')), and a coupling that goes unstable creates energy
(dE_k < 0, growing).  Reported per bond:

    residual_rel        = |sum_k dE_k| / sum_k max(|E_a,k|, |E_b,k|)   (its own transfer)
    residual_rel_system = |sum_k dE_k| / max(its own, the system's busiest bond's)

the energy the coupling created or destroyed relative to the energy transferred; the
tolerance judges residual_rel_system (a bond that carries a small share of the system's
energy is not judged against less than the system's scale, as ECCO's absolute tolerance
does); with the gross sum_k |dE_k|, the step with the largest |dE_k| and the first time t at
which the running residual (over [t0, t], once 1 % of the run's energy has crossed) exceeds
the tolerance (approximate: the system's scale spread evenly over the steps).  Pure numpy
on the recorded rows (every communication point, each one step of every FMU: not for the
adaptive / ecco masters' sub-steps): no FMI call, no change to the step loops.
docs/energy.md.
"""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np

DEFAULT_TOL = 0.01     # 1 %: --energy-tol (docs/energy.md)
_TINY = 1e-300


@dataclass
class BondReport:
    bond: str
    power: str
    energy_sent_J: float          # sum of E_a (side a)
    energy_received_J: float      # sum of E_b (side b)
    energy_transferred_J: float   # sum of max(|E_a|, |E_b|)
    line_energy_J: float          # change of the energy in transit in its line (0: no line)
    residual_J: float             # sum of dE_k (net: > 0 lost, < 0 created by the coupling)
    residual_abs_J: float         # sum of |dE_k| (gross)
    residual_rel: float           # |residual_J| / energy_transferred_J
    residual_rel_system: float    # |residual_J| / max(energy_transferred_J, the system's largest)
    worst_step_J: float           # the dE_k of largest magnitude
    worst_time_s: float           # the end of that step
    first_above_s: float | None   # first time the running residual_rel exceeds the tolerance

    def as_dict(self) -> dict:
        return asdict(self)


def _side_energy(result, kinds: dict, element: str, effort: str, flow: str, dt: np.ndarray) -> np.ndarray:
    """The energy each step of one side: inputs held, outputs by the trapezoidal rule."""
    e, f = result[f"{element}.{effort}"], result[f"{element}.{flow}"]
    e_in, f_in = kinds[(element, effort)] == "input", kinds[(element, flow)] == "input"
    if e_in and f_in:
        p = e[1:] * f[1:]
    elif e_in:
        p = e[1:] * 0.5 * (f[:-1] + f[1:])
    elif f_in:
        p = f[1:] * 0.5 * (e[:-1] + e[1:])
    else:
        prod = e * f
        p = 0.5 * (prod[:-1] + prod[1:])
    return p * dt


def step_residuals(system, result, bond) -> tuple[np.ndarray, np.ndarray]:
    """(E_a, E_b) per step of ``bond`` from the rows of ``result`` (every communication point)."""
    kinds = {(c.name, k.name): k.kind for c in system.components for k in c.connectors}
    dt = np.diff(result.time)
    a, b = bond.a, bond.b
    return (_side_energy(result, kinds, a.element, a.effort, a.flow, dt),
            _side_energy(result, kinds, b.element, b.effort, b.flow, dt))


def line_params(system, bond, parameters: dict | None = None) -> tuple[float, float] | None:
    """(Zc, delay) of the bond's transmission line when it has one switched on, else None
    (delay 0: the communication step)."""
    if not bond.line:
        return None
    values = dict(system.component(bond.a.element).parameter_values)
    values.update((parameters or {}).get(bond.a.element, {}))
    if not values.get(bond.line) or values.get(bond.impedance) is None:
        return None
    return float(values[bond.impedance]), float(values.get(bond.delay) or 0.0) if bond.delay else 0.0


def line_energy(system, result, bond, parameters: dict | None = None) -> np.ndarray | None:
    """The energy in transit in the bond's transmission line at every row, or None (no line,
    or switched off).  A lossless line of impedance Zc carries the wave c_a = e_a + Zc f_a from
    a to b and c_b = e_b - Zc f_b back, each with the power c^2 / (4 Zc) (e f = (c_in^2 -
    c_out^2) / (4 Zc) at either end); over its delay T it holds T (c_a^2 + c_b^2) / (4 Zc).
    T: the delay parameter, or (0 / absent) the communication step."""
    line = line_params(system, bond, parameters)
    if line is None:
        return None
    zc, delay = line
    a, b = bond.a, bond.b
    ca = result[f"{a.element}.{a.effort}"] + zc * result[f"{a.element}.{a.flow}"]
    cb = result[f"{b.element}.{b.effort}"] - zc * result[f"{b.element}.{b.flow}"]
    dt = np.diff(result.time)
    if delay > 0:
        T = np.full(len(result.time), delay)
    else:
        T = np.concatenate([dt[:1], dt]) if len(dt) else np.zeros(len(result.time))
    return T * (ca * ca + cb * cb) / (4.0 * zc)


def _first_above(t_end: np.ndarray, d: np.ndarray, level: np.ndarray, tol: float) -> float | None:
    """First step end at which |sum dE| / sum max|E| over [t0, t] exceeds tol, counted once
    1 % of the run's transferred energy has crossed (before that the ratio is noise)."""
    cd, cl = np.cumsum(d), np.cumsum(level)
    if len(cl) == 0 or cl[-1] <= 0:
        return None
    above = np.nonzero((cl >= 0.01 * cl[-1]) & (np.abs(cd) > tol * cl))[0]
    return float(t_end[above[0]]) if len(above) else None


def bond_report(system, result, bond, tol: float = DEFAULT_TOL, parameters: dict | None = None,
                system_scale: float = 0.0) -> BondReport:
    """One bond's balance over the run: dE_k = E_a,k - E_b,k minus the change of the energy in
    transit in its line (line_energy) over the step.  ``system_scale``: the energy transferred
    by the system's busiest bond, the floor of the denominator of residual_rel_system."""
    ea, eb = step_residuals(system, result, bond)
    d = ea - eb
    stored = line_energy(system, result, bond, parameters)
    line_J = 0.0
    if stored is not None and len(d):
        d = d - np.diff(stored)
        line_J = float(stored[-1] - stored[0])
    level = np.maximum(np.abs(ea), np.abs(eb))
    transferred = float(level.sum())
    k = int(np.argmax(np.abs(d))) if len(d) else 0
    scale = max(transferred, system_scale)
    return BondReport(bond.name, bond.power, float(ea.sum()), float(eb.sum()), transferred, line_J,
                      float(d.sum()), float(np.abs(d).sum()),
                      float(abs(d.sum()) / transferred) if transferred > 0 else 0.0,
                      float(abs(d.sum()) / scale) if scale > 0 else 0.0,
                      float(d[k]) if len(d) else 0.0, float(result.time[k + 1]) if len(d) else float("nan"),
                      _first_above(result.time[1:], d, np.maximum(level, system_scale / max(len(d), 1)), tol))


def assess(system, result, tol: float = DEFAULT_TOL, parameters: dict | None = None) -> dict:
    """Every bond's BondReport (as dicts) and the bonds above ``tol``; warns (RuntimeWarning)
    once per bond above it, naming the bond, the time and the size.  ``parameters``: the run's
    parameter values per component (Simulation.parameter_values; default the SSD's)."""
    first = [bond_report(system, result, b, tol, parameters) for b in system.power_bonds]
    scale = max((r.energy_transferred_J for r in first), default=0.0)
    reports = [bond_report(system, result, b, tol, parameters, scale) for b in system.power_bonds]
    above = [r for r in reports if r.residual_rel_system > tol]
    for r in above:
        warnings.warn(warning_text(r, tol), RuntimeWarning, stacklevel=3)
    return {"tolerance": tol, "bonds": {r.bond: r.as_dict() for r in reports},
            "above_tolerance": [r.bond for r in above], "system_scale_J": scale,
            "worst_rel": max((r.residual_rel for r in reports), default=0.0),
            "worst_rel_system": max((r.residual_rel_system for r in reports), default=0.0)}


def warning_text(r: BondReport, tol: float) -> str:
    when = r.first_above_s if r.first_above_s is not None else r.worst_time_s
    sign = "created" if r.residual_J < 0 else "lost"
    return (f"energy residual of power bond '{r.bond}' ({r.power}): {abs(r.residual_J):.3g} J {sign} by the "
            f"coupling, {100 * r.residual_rel_system:.3g} % of the energy transferred ({100 * r.residual_rel:.3g} % "
            f"of the bond's own {r.energy_transferred_J:.3g} J; tolerance {100 * tol:g} %), above it from "
            f"t={when:.4g} s, largest step "
            f"{r.worst_step_J:.3g} J at t={r.worst_time_s:.4g} s: the coupling, not the physics, "
            f"sets this result (smaller step or another master)")

