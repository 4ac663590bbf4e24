"""The steady start (issue 25 item 2): the leg and HDU systems start at rest in the state their
parameters give (init_steady), not at stored numbers; the posture and the load are held through
the first 50 ms after a change of bore, supply, mass, posture, load stiffness or start position.

Bounds (Gauss-Seidel, the leg at 0.25 ms, the HDU at 1 ms / 0.5 ms):
- no force step: |F_piston(0) - F_hold(0)| < 1e-6 N, and within the first ms < 2 N
  (measured <= 1.3 N: the seal friction's tanh slope across the explicit rod coupling rings
  at the 1e-5 m/s level from the first step on; the same ringing later reaches 25-30 N, the
  friction's limit cycle that is there whatever the start);
- the posture: every joint angle within 5e-5 rad (0.003 deg) of its start over 50 ms
  (measured 1.0e-5 - 3.6e-5 rad; the stored start of D_bore = 19.2 mm at 12 MPa: 2.4e-3 rad);
- the HDU: the load force within 0.5 N of its start over 50 ms (measured 1e-6 N).
"""
from __future__ import annotations

import numpy as np
import pytest

from hydroleg.ssp import packing
from hydroleg.ssp.archive import open_ssp
from hydroleg.ssp.master import Simulation
from hydroleg.ssp.masters.errors import CosimError
from hydroleg.ssp.reader import read_ssd

H_LEG = 2.5e-4
JOINTS = ("hip", "knee")
GIVEN = {f"{c}_{j}.init_steady": False for c in ("cyl", "valve", "pid") for j in JOINTS}

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")   # the energy monitor's coupling notes


def _run(system: str, params: dict | None = None, stop: float = 0.05, h: float = H_LEG):
    with open_ssp(packing.ssp_path(system, "native")) as folder:
        return Simulation(read_ssd(folder), params or {}).run(stop, h, master="gauss-seidel")


def _given(system: str) -> dict:
    """init_steady = false on every part of the system that has it: the stored start."""
    with open_ssp(packing.ssp_path(system, "native")) as folder:
        names = {c.name for c in read_ssd(folder).components}
    return {k: v for k, v in GIVEN.items() if k.split(".")[0] in names}


def _hold_figures(r) -> dict:
    t = r.time
    out = {}
    for j in JOINTS:
        F, F0 = r[f"cyl_{j}.F_piston"], r[f"leg.F_hold_{j}"][0]
        q = r[f"leg.q_{j}"]
        out[j] = {"F0": abs(F[0] - F0), "F_1ms": float(np.max(np.abs(F[t <= 1e-3 + 1e-12] - F0))),
                  "q": float(np.max(np.abs(q - q[0])))}
    return out


LEG_CHANGES = {
    "bore 19.2 mm at 12 MPa (issue 25)": {"cyl_hip.D_bore": 0.0192, "ps": 12e6},
    "supply 12 MPa": {"ps": 12e6},
    "leg mass 1.5 x femur, 2 x tibia": {"leg.m_femur": 3.9, "leg.m_tibia": 1.8},
    "posture hip 50 deg, knee -80 deg": {"leg.q_hip_start": 0.8726646259971648, "leg.q_knee_start": -1.3962634015954636,
                                         "filter.y1_start": 0.8726646259971648, "filter.y2_start": -1.3962634015954636,
                                         "ref_hip.offset": 0.8726646259971648, "ref_knee.offset": -1.3962634015954636},
}


@pytest.mark.parametrize("change", LEG_CHANGES)
def test_changed_leg_holds_its_posture_for_50_ms(change):
    fig = _hold_figures(_run("leg-position", LEG_CHANGES[change]))
    for j in JOINTS:
        assert fig[j]["F0"] < 1e-6, (change, j, fig)
        assert fig[j]["F_1ms"] < 2.0, (change, j, fig)
        assert fig[j]["q"] < 5e-5, (change, j, fig)


def test_the_stored_start_of_the_changed_bore_is_off_by_244_N():
    """The trap of issue 25: the stored pA_start, pB_start with D_bore = 19.2 mm at 12 MPa."""
    r = _run("leg-position", {**LEG_CHANGES["bore 19.2 mm at 12 MPa (issue 25)"], **GIVEN})
    assert r["cyl_hip.F_piston"][0] == pytest.approx(-170.8, abs=0.1)
    assert r["leg.F_hold_hip"][0] == pytest.approx(73.39, abs=0.01)
    assert _hold_figures(r)["hip"]["q"] > 1e-3


def test_the_rig_standing_on_the_ground_holds_its_pose():
    """leg-support-pid: the foot on the ground at its static penetration, the knee carrying the
    weight (F_hold_knee = 923 N; the stored start had 0 N there)."""
    r = _run("leg-support-pid", stop=0.02)
    assert r["leg.F_hold_knee"][0] == pytest.approx(922.97, abs=0.05)
    assert abs(r["cyl_knee.F_piston"][0] - r["leg.F_hold_knee"][0]) < 1e-6
    assert np.max(np.abs(r["leg.q_knee"] - r["leg.q_knee"][0])) < 1e-3


@pytest.mark.parametrize("system", ["leg-position", "leg-position-lqr", "leg-position-fl", "leg-support",
                                    "leg-support-pid", "leg-support-imc", "leg-support-improved-imc",
                                    "leg-support-phases"])
def test_shipped_leg_systems_start_at_their_holding_force(system):
    """F_piston(0) = F_hold(0) and pA + pB = ps + p0 in every shipped leg system.  Against the
    stored start: the force is the same where the stored one was a force balance (leg-position*:
    |dF| < 1e-6 N) and in free fall (leg-support: 0 N); the pressures differ by 1.1-1.2 MPa
    (pA) and 1.8-2.0 MPa (pB): the stored pB = 8 MPa = ps/2 was a guess, the steady sum is
    ps + p0 = 16.1 MPa."""
    a, b = _run(system, stop=H_LEG), _run(system, _given(system), stop=H_LEG)
    for j in JOINTS:
        assert abs(a[f"cyl_{j}.F_piston"][0] - a[f"leg.F_hold_{j}"][0]) < 1e-6
        assert a[f"cyl_{j}.pA"][0] + a[f"cyl_{j}.pB"][0] == pytest.approx(16.1e6, abs=1e-3)
        if system.startswith("leg-position") or system == "leg-support":
            assert abs(a[f"cyl_{j}.F_piston"][0] - b[f"cyl_{j}.F_piston"][0]) < 1e-6
            assert 1.0e6 < a[f"cyl_{j}.pA"][0] - b[f"cyl_{j}.pA"][0] < 1.3e6
            assert 1.7e6 < a[f"cyl_{j}.pB"][0] - b[f"cyl_{j}.pB"][0] < 2.1e6


def test_a_posture_the_supply_cannot_hold_is_an_error_naming_it():
    with pytest.raises(CosimError, match=r"steady start impossible: F_hold = 73\.\d+ N needs pA"):
        _run("leg-position", {"ps": 3e5}, stop=H_LEG)


HDU_CHANGES = {
    "supply 10 MPa, preload 0.5 mm": ({"ps": 10e6, "hdu.x_start": 5e-4}, 500.0),
    "stiffness 2e6 N/m, preload 1 mm": ({"hdu.K0": 2e6, "hdu.x_start": 1e-3}, 2000.0),   # hdu-step: constant K0
}


@pytest.mark.parametrize("change", HDU_CHANGES)
def test_changed_hdu_holds_its_load_for_50_ms(change):
    params, F = HDU_CHANGES[change]
    params = {**params, "reference.offset": F, "reference.step_height": 0.0}
    r = _run("hdu-step", params, h=1e-3)
    assert r["hdu.F_out"][0] == pytest.approx(F, rel=1e-12)
    assert np.max(np.abs(r["hdu.F_out"] - F)) < 0.5
    given = _run("hdu-step", {**params, "hdu.init_steady": False, "controller.init_steady": False}, h=1e-3)
    assert np.max(np.abs(given["hdu.F_out"] - F)) > 50.0        # p1 = p2: the load pushes the piston back


@pytest.mark.parametrize("params,F", [({"load.x_start": 5e-4}, 500.0),
                                      ({"load.x_start": 1e-3, "ps": 10e6}, 1000.0)])
def test_changed_split_hdu_holds_its_load_for_50_ms(params, F):
    params = {**params, "reference.offset": F, "reference.step_height": 0.0}
    r = _run("hdu-step-split", params, h=5e-4)
    assert abs(r["cyl.F_piston"][0] - F) < 1e-6
    assert np.max(np.abs(r["load.F_out"] - F)) < 0.5
    given = _run("hdu-step-split", {**params, "cyl.init_steady": False, "valve.init_steady": False,
                                    "controller.init_steady": False}, h=5e-4)
    assert abs(given["cyl.F_piston"][0] - F) > 0.99 * F          # the stored 3.75 / 3.75 MPa: no force


@pytest.mark.parametrize("system,h", [("hdu-step", 1e-3), ("hdu-step-split", 5e-4), ("hdu-variable-load", 1e-3)])
def test_unloaded_hdu_steady_start_is_the_stored_one_bit_for_bit(system, h):
    """At x_start = 0 the steady start is (ps + p0)/2 in both chambers and the spool centred:
    the shipped HDU runs are unchanged to the last bit."""
    off = {"hdu-step": {"hdu.init_steady": False, "controller.init_steady": False},
           "hdu-step-split": {"cyl.init_steady": False, "valve.init_steady": False, "controller.init_steady": False},
           "hdu-variable-load": {"hdu.init_steady": False}}[system]
    a, b = _run(system, stop=0.03, h=h), _run(system, off, stop=0.03, h=h)
    assert a.columns == b.columns
    assert np.array_equal(a.data, b.data)


@pytest.mark.parametrize("system", ["leg-position", "leg-support-phases", "hdu-step-split"])
def test_initialization_exchange_settles_on_the_steady_start(system, monkeypatch):
    """The master's initialization exchange (ssp/masters/lifecycle.py) reaches a fixed point
    well inside its limit (one pass per FMU plus one) with the steady-start chains (leg: F_hold
    -> cylinder -> QL -> valve -> u_hold -> PID: 4 passes that change something, then one that
    does not), and the exchange after fmi2ExitInitializationMode changes nothing: the state
    the FMUs computed at exit is the one of the exchanged values."""
    from hydroleg.ssp.masters import lifecycle
    orig, changed = lifecycle.exchange, []

    def counting(ex, t):
        before = ex.layout.signals.copy()
        orig(ex, t)
        changed.append(not np.array_equal(before, ex.layout.signals))
    monkeypatch.setattr(lifecycle, "exchange", counting)
    with open_ssp(packing.ssp_path(system, "native")) as folder:
        sim = Simulation(read_ssd(folder))
        n_units = len(sim.units)
        sim.run(H_LEG, H_LEG, master="gauss-seidel")
    inside, after = changed[:-1], changed[-1]
    assert len(inside) < n_units + 1 and inside[-1] is False, changed
    assert after is False


def test_hdu_reference_reproduces_the_cores_steady_start_to_rounding(raw_fmu):
    """ssp/references/hdu_system.py reproduces VariableLoadHDU's steady start (p1, p2, spool,
    u_hold): the same formula, to rounding."""
    from hydroleg.ssp.references.hdu_system import Plant
    from hydroleg.fmus import table
    for extra in ({"x_start": 1e-3, "K0": 2e6, "variable_load": False}, {"x_start": -4e-4, "ps": 10e6},
                  {"x_start": 6e-4, "variable_load": True}):
        f = raw_fmu("VariableLoadHDU", extra)
        assert f.status == 0, f.log
        p = {**table.defaults("VariableLoadHDU"), **{k: float(v) for k, v in extra.items()}}
        st = Plant(p).steady()
        s = st["state"]
        assert f.get("p1") == pytest.approx(s[3], rel=1e-15) and f.get("p2") == pytest.approx(s[4], rel=1e-15)
        assert f.get("xv") == pytest.approx(s[1], rel=1e-14, abs=1e-300)
        assert f.get("u_hold") == pytest.approx(st["u_hold"], rel=1e-14, abs=1e-300)
        assert f.get("x_piston") == s[5]


def test_leg_reference_starts_where_the_cosimulation_starts():
    """The leg reference takes its start from the same C cores (leg_system.steady_start): for a
    changed bore and supply the chambers, the spools and the PID commands at t0 are the FMUs'."""
    from hydroleg.ssp.references.leg_system import Plant, parameters
    ov = LEG_CHANGES["bore 19.2 mm at 12 MPa (issue 25)"]
    s = Plant(parameters(ov)).initial_state()
    r = _run("leg-position", ov, stop=H_LEG)
    for i, j in enumerate(JOINTS):
        assert s[6 * i + 4] == r[f"cyl_{j}.pA"][0] and s[6 * i + 5] == r[f"cyl_{j}.pB"][0]
        assert s[6 * i + 1] == r[f"valve_{j}.xv"][0]
