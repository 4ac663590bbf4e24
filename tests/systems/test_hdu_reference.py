"""The monolithic reference of the HDU systems (ssp/references/hdu_system.py): its ported
pieces against the C cores stepped standalone, its equilibrium against the static
balance, and the co-simulation against it."""
from __future__ import annotations

import numpy as np
import pytest

from hydroleg.ssp.references.hdu_system import (
    PID,
    Plant,
    parameters,
    signal_value,
    simulate_monolithic,
    static_balance,
)
from hydroleg.ssp.references.leg_system import NamedCore
from hydroleg.ssp.experiments.common import nrmse_pct, simulate

PRM = parameters()


Core = NamedCore    # a bare C core with named inputs and outputs


def test_reference_reads_the_system_parameters():
    assert PRM["controller"]["Kp"] == 0.8 and PRM["controller"]["Ts"] == 1e-3
    assert PRM["hdu"]["variable_load"] == 0.0 and PRM["hdu"]["K0"] == 1e6
    assert PRM["reference"]["step_height"] == 1000.0 and PRM["reference"]["step_time"] == 0.01
    assert parameters({"hdu.K0": 2e6})["hdu"]["K0"] == 2e6
    with pytest.raises(KeyError):
        parameters({"hdu.no_such": 1.0})


def test_pid_port_matches_force_controller_core():
    """Random errors big enough to saturate: the port is the C arithmetic (anti-windup included)."""
    p = dict(PRM["controller"], Kd=2e-3, u_max=0.3, u_min=-0.25)
    core, port = Core("ForceController", p), PID(p)
    rng = np.random.default_rng(5)
    F_ref = np.repeat(rng.uniform(-3000, 3000, 40), 10)
    F_meas = F_ref + np.repeat([-2000.0, 2500.0], 200) + rng.normal(0, 800, F_ref.size)
    u = []
    for k, (r, m) in enumerate(zip(F_ref, F_meas)):
        core.step(k * p["Ts"], p["Ts"], F_ref=r, F_meas=m)
        u.append(port.sample(r, m))
        assert port.u == pytest.approx(core["u"], rel=1e-12, abs=1e-15)
        assert port.I == pytest.approx(core["u_int"], rel=1e-12, abs=1e-15)
    assert u.count(0.3) > 5 and u.count(-0.25) > 5    # both limits reached


def test_signal_port_matches_signal_source_core():
    p = dict(PRM["reference"], ramp_height=300.0, ramp_start=0.02, ramp_duration=0.03,
             sine_amplitude=200.0, sine_freq=7.0, sine_start=0.015, sine_phase=0.3, end_time=0.09, end_value=-5.0)
    core = Core("SignalSource", p)
    h = 5e-4
    for k in range(240):
        core.step(k * h, h)
        assert signal_value(p, (k + 1) * h) == pytest.approx(core["y"], rel=1e-13, abs=1e-12)


@pytest.mark.parametrize("variable_load", [0.0, 1.0])
def test_plant_matches_the_c_core_open_loop(variable_load):
    """Held commands (steps and a sine, 1 ms each) into the reference plant and into the
    VariableLoadHDU core stepped standalone: the same force, displacement and pressures."""
    from scipy.integrate import solve_ivp
    p = dict(PRM["hdu"], variable_load=variable_load)
    core, plant = Core("VariableLoadHDU", p), Plant(p)
    Ts, n = 1e-3, 120
    t = np.arange(n) * Ts
    u = np.where(t < 0.04, 2.0, -1.0) + 0.8 * np.sin(2 * np.pi * 30 * t) * (t >= 0.08)
    s = plant.initial_state()
    rec = {"F": [], "x": [], "p1": []}, {"F": [], "x": [], "p1": []}
    for k in range(n):
        core.step(t[k], Ts, u=u[k])
        plant.u = u[k]
        s = solve_ivp(plant.rhs, (t[k], t[k] + Ts), s, method="Radau", rtol=1e-10, atol=plant.atol()).y[:, -1]
        y = plant.outputs(s)
        for r, (F, x, p1) in zip(rec, ((core["F_out"], core["x_piston"], core["p1"]),
                                       (y["F_out"], y["x_piston"], y["p1"]))):
            r["F"].append(F), r["x"].append(x), r["p1"].append(p1)
    for key in ("F", "x", "p1"):
        assert nrmse_pct(rec[0][key], rec[1][key]) < 0.01, key
    assert np.ptp(rec[1]["F"]) > 500.0      # the input did move the load


def test_closed_loop_matches_the_c_cores_without_delay():
    """The three C cores stepped in signal order at each sample t_k (source value at t_k,
    controller on F(t_k), plant with u_k over the sample): the reference's closed loop."""
    stop, Ts = 0.1, PRM["controller"]["Ts"]
    src, ctl, hdu = (Core(m, PRM[c]) for m, c in (("SignalSource", "reference"), ("ForceController", "controller"),
                                                   ("VariableLoadHDU", "hdu")))
    F = [0.0]
    ref_k = signal_value(PRM["reference"], 0.0)
    for k in range(int(round(stop / Ts))):
        t = k * Ts
        ctl.step(t, Ts, F_ref=ref_k, F_meas=F[-1])
        hdu.step(t, Ts, u=ctl["u"])
        src.step(t, Ts)
        ref_k = src["y"]
        F.append(hdu["F_out"])
    mono = simulate_monolithic(stop)
    assert nrmse_pct(F, mono["hdu.F_out"]) < 0.01
    assert mono["hdu.F_out"][-1] > 900.0


def test_rest_and_static_balance():
    """At rest nothing moves; started at the static balance of a 1000 N reference (with the
    integrator holding its command) the loop stays there; from rest it converges to it."""
    rest = simulate_monolithic(0.005)
    assert np.all(rest["hdu.F_out"] == 0.0) and np.all(rest["controller.u"] == 0.0)
    bal = static_balance(1000.0)
    assert bal["x"] == pytest.approx(1e-3, rel=1e-12)                  # F / K0
    assert bal["pL"] * PRM["hdu"]["Ap"] == pytest.approx(1000.0, rel=1e-12)
    plant = Plant(PRM["hdu"])
    plant.u = bal["u"]
    d = plant.rhs(0.0, bal["state"])
    assert np.max(np.abs(d)) < 1e-6, d
    held = simulate_monolithic(0.05, {"reference.step_time": 0.0}, initial_state=bal["state"],
                               initial_command=bal["u"])
    assert np.max(np.abs(held["hdu.F_out"] - 1000.0)) < 1e-4
    assert np.max(np.abs(held["controller.u"] - bal["u"])) < 1e-9
    run = simulate_monolithic(3.0)      # the PI's integral settles with Ki/Kp = 1.5 1/s
    assert run["hdu.F_out"][-1] == pytest.approx(1000.0, rel=1e-4)
    assert run["hdu.pL"][-1] == pytest.approx(bal["pL"], rel=1e-4)
    assert run["hdu.x_piston"][-1] == pytest.approx(bal["x"], rel=1e-4)
    assert run["controller.u_int"][-1] == pytest.approx(bal["u"], rel=5e-3)


def test_reference_tolerance_is_tight():
    a = simulate_monolithic(0.05)["hdu.F_out"]
    b = simulate_monolithic(0.05, rtol=1e-8)["hdu.F_out"]
    assert nrmse_pct(a, b) < 1e-5


# ------------------------------------------------------------------ the co-simulation against it

def _cosim_nrmse(master: str, step: float, ref: dict, stop: float = 0.3) -> float:
    run = simulate("hdu-step", {}, stop, step, master)
    t = np.asarray(run.result.time)
    idx = np.searchsorted(t, ref["time"] - 1e-9)
    assert np.max(np.abs(t[idx] - ref["time"])) < 1e-9
    return nrmse_pct(np.asarray(run.result["hdu.F_out"])[idx], ref["hdu.F_out"])


@pytest.fixture(scope="module")
def mono():
    return simulate_monolithic(0.3)


@pytest.mark.parametrize("master,step", [("jacobi", 5e-4), ("gauss-seidel", 5e-4), ("gauss-seidel", 1e-4)])
def test_hdu_cosim_within_1pct_of_the_reference(mono, master, step):
    """The settings docs/cosim-accuracy.md recommends for the HDU: within 1 % of the reference."""
    e = _cosim_nrmse(master, step, mono)
    assert e < 1.0
    if master == "gauss-seidel":     # no delay at h < Ts: only the integrators differ
        assert e < 0.01


def test_hdu_cosim_at_the_default_step(mono):
    """hdu-step's default (Gauss-Seidel with the sampled controller first, 1 ms) is the
    delay-free reference up to the integrators' tolerances: issue 5's 1 % target with room."""
    from hydroleg.ssp.experiments import DEFAULT_MASTER, DEFAULT_STEP
    assert DEFAULT_MASTER["hdu-step"] == "gauss-seidel"
    e = _cosim_nrmse(DEFAULT_MASTER["hdu-step"], DEFAULT_STEP["hdu-step"], mono)
    assert e < 0.01


def test_jacobi_at_1ms_is_one_sample_late(mono):
    """Jacobi at 1 ms puts one sample of delay between controller and valve: 1.3-1.9 %
    off the delay-free reference (the former default; pinned so a change shows)."""
    assert 1.3 < _cosim_nrmse("jacobi", 1e-3, mono) < 1.9


@pytest.mark.parametrize("master,kw", [("jacobi", {"command_delay": 1}), ("gauss-seidel", {})])
def test_cosim_at_Ts_is_the_reference_with_a_one_sample_shift(master, kw):
    """At h = Ts the co-simulation's whole difference from the reference is one sample:
    Jacobi delays the command.  Gauss-Seidel steps the sampled controller first (SSD
    annotation org.hydroleg.sampled): it sees F_ref and F at t_k and the plant gets u_k at
    once, so it is the delay-free reference itself."""
    ref = simulate_monolithic(0.3, **kw)
    assert _cosim_nrmse(master, 1e-3, ref) < 0.005


@pytest.mark.parametrize("system,stop", [("hdu-compensation", 0.3), ("hdu-variable-load", 3.0)])
def test_compensation_and_variable_load_at_their_default(system, stop):
    """hdu-compensation (its sampled LoadCompensator core stepped at the sample instants with the
    controller's u_k and F(t_k)) and hdu-variable-load's own 3 s scenario: the default
    (Gauss-Seidel, 1 ms) within 0.01 % of the reference (measured 1.7e-5 % / 1.0e-3 %);
    Jacobi's one-sample command delay shows (measured 3.45 % / 0.34 %)."""
    from hydroleg.ssp.experiments import DEFAULT_MASTER, DEFAULT_STEP
    from hydroleg.ssp.experiments.common import simulate
    ref = simulate_monolithic(stop, system=system)
    e = {}
    for m in (DEFAULT_MASTER[system], "jacobi"):
        r = simulate(system, {}, stop, DEFAULT_STEP[system], m).result
        idx = np.searchsorted(r.time, ref["time"] - 1e-9)
        e[m] = nrmse_pct(np.asarray(r["hdu.F_out"])[idx], ref["hdu.F_out"])
    assert e[DEFAULT_MASTER[system]] < 0.01 and e["jacobi"] > 0.1, e
