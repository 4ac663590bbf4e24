"""Power bonds (ssp/masters/energy.py) and the components' plausibility warnings
(ssp/masters/plausibility.py, components/common/hl_core.h HL_WARN): docs/energy.md.

- A linear two-mass oscillator split over two FMUs (tests/masters/analytic_fmus.py: a mass on
  a spring whose far end is driven, and a free mass): the monolithic system conserves
  m1 v1^2/2 + k d^2/2 + m2 v2^2/2, each FMU integrates its part exactly with its input held,
  so the energy the coupling creates is the drift of that total, and the bond's residual the
  master computes from the recorded rows must equal minus that drift.
- leg-position: Jacobi at 1 ms warns, naming the bond and the pressure bound; at 0.25 ms and
  with Gauss-Seidel at 1 ms it does not.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from analytic_fmus import build_all
from hydroleg.ssp import packing
from hydroleg.ssp.archive import open_ssp
from hydroleg.ssp.master import CosimError, Simulation, simulate_ssp
from hydroleg.ssp.masters import energy
from hydroleg.ssp.reader import read_ssd
from test_ssp_master import component, inline_binding, ssd, write_ssp

M1, M2, K, D0 = 1.0, 2.0, 40.0, 0.05
SPRING_MASS_CONNS = [("v2", "input", "Real"), ("F", "output", "Real"), ("v1", "output", "Real")]
MASS_CONNS = [("F", "input", "Real"), ("x", "output", "Real"), ("v", "output", "Real")]
BOND = ('<ssd:Annotations><ssc:Annotation type="org.hydroleg.power-bonds">'
        '<hl:PowerBonds xmlns:hl="urn:hydroleg:power-bonds"><hl:PowerBond name="spring end" power="F v">'
        '<hl:Side element="a" effort="F" flow="v2"/><hl:Side element="b" effort="F" flow="v"/>'
        '</hl:PowerBond></hl:PowerBonds></ssc:Annotation></ssd:Annotations>')


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory):
    fmus = build_all(tmp_path_factory.mktemp("energy_fmus"))
    comps = [component("a", "resources/spring_mass.fmu", SPRING_MASS_CONNS,
                       inline_binding({"m1": M1, "k": K, "d0": D0})),
             component("b", "resources/mass.fmu", MASS_CONNS, inline_binding({"m": M2, "x0": 0.0}))]
    text = ssd(comps, [("a", "F", "b", "F"), ("b", "v", "a", "v2")], name="two-mass")
    text = text.replace("</ssd:Connections></ssd:System>", "</ssd:Connections>" + BOND + "</ssd:System>")
    p = write_ssp(tmp_path_factory.mktemp("two_mass") / "two_mass.ssp", text,
                  {"resources/spring_mass.fmu": fmus["spring_mass"], "resources/mass.fmu": fmus["mass"]})
    with open_ssp(p) as folder:
        yield Simulation(read_ssd(folder))


def total_energy(r) -> np.ndarray:
    return 0.5 * M1 * r["a.v1"] ** 2 + r["a.F"] ** 2 / (2 * K) + 0.5 * M2 * r["b.v"] ** 2


@pytest.mark.parametrize("master, h", [("jacobi", 0.01), ("jacobi", 0.005), ("gauss-seidel", 0.01)])
def test_two_mass_residual_equals_the_analytic_energy_drift(oscillator, master, h):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = oscillator.run(3.0, h, master=master, energy_tol=1.0)
    bond = r.energy["bonds"]["spring end"]
    E = total_energy(r)
    created = E[-1] - E[0]                  # what the coupling added to a conservative system
    assert abs(created) > 1e-4 * E[0]      # a first-order coupling: not nothing
    # sent by a minus received by b = - (energy created); the only difference is the
    # trapezoidal rule on a's force between the communication points: relative error of
    # (omega h)^2 / 12 on the energy a sends
    trapezoid = (K / M1) * h * h / 12 * bond["energy_transferred_J"]
    assert abs(bond["residual_J"] + created) < max(1e-3 * abs(created), trapezoid)
    assert abs(bond["residual_J"] + created) < 0.05 * abs(created)
    assert bond["energy_transferred_J"] > 0


def test_two_mass_residual_is_first_order_in_the_step(oscillator):
    res = {}
    for h in (0.01, 0.005):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res[h] = oscillator.run(3.0, h, master="jacobi", energy_tol=1.0).energy["bonds"]["spring end"]
    ratio = res[0.01]["residual_J"] / res[0.005]["residual_J"]
    assert 1.6 < ratio < 2.6   # first order (the oscillation's phase at the end shifts it a little)


def test_a_bond_above_the_tolerance_warns_with_its_name(oscillator):
    with pytest.warns(RuntimeWarning, match="power bond 'spring end'"):
        r = oscillator.run(3.0, 0.01, master="jacobi", energy_tol=1e-9)
    assert r.energy["above_tolerance"] == ["spring end"]


# ------------------------------------------------------------------------ leg-position
def _leg(step, master, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = simulate_ssp(str(packing.ssp_path("leg-position")), 1.0, step, master, **kw)
    return r, [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]


def test_leg_jacobi_1ms_warns_naming_the_bond_and_the_pressure_bound():
    r, found = _leg(1e-3, "jacobi")
    assert set(r.energy["above_tolerance"]) >= {"knee rod"}
    assert any("power bond 'knee rod'" in w and "created by the coupling" in w for w in found)
    pressure = [w for w in found if "implausible chamber pressure" in w]
    assert pressure and all("above k_p_max ps = 2.4e+07 Pa" in w or "above k_p_max ps / alpha" in w for w in pressure)
    assert any("pA = " in w and "above k_p_max ps = 2.4e+07 Pa" in w for w in pressure)
    assert any(p["component"] == "cyl_hip" for p in r.plausibility)


@pytest.mark.parametrize("step, master", [(2.5e-4, "jacobi"), (1e-3, "gauss-seidel")])
def test_leg_fine_jacobi_and_gauss_seidel_do_not_warn(step, master):
    r, found = _leg(step, master)
    assert found == []
    assert r.energy["above_tolerance"] == [] and r.plausibility == []
    assert r.energy["worst_rel_system"] < energy.DEFAULT_TOL
    # the TLM lines close once the energy in transit is counted
    for name in ("hip line A", "hip line B", "knee line A", "knee line B"):
        assert r.energy["bonds"][name]["residual_rel"] < 1e-3


def test_leg_strict_stops_the_run_at_the_first_plausibility_warning():
    with pytest.raises(CosimError, match="--strict: stopped at t=.*implausible chamber pressure") as e:
        _leg(1e-3, "jacobi", strict=True)
    assert e.value.result is not None and e.value.result.time[-1] < 0.2


def test_cli_simulate_warns_and_strict_exits_3_or_4(capsys):
    """Jacobi at 1 ms on the leg: the coupling is unstable (the pressures oscillate with a growing
    amplitude, the energy residual and the chamber pressures warn): diverged, exit 4 under
    --strict; 3 when only the trust checks fail (a plausibility warning stops the run)."""
    from hydroleg.ssp.cli import main
    ssp = str(packing.ssp_path("leg-position"))
    assert main(["simulate", ssp, "--stop", "1", "--step", "0.001", "--master", "jacobi"]) == 0
    err = capsys.readouterr().err
    assert "power bond 'knee rod'" in err and "k_p_max ps" in err and "DIVERGED" in err
    assert main(["simulate", ssp, "--stop", "1", "--step", "0.001", "--master", "jacobi", "--strict"]) == 3
    assert "--strict: stopped at" in capsys.readouterr().err
    assert main(["simulate", ssp, "--stop", "0.6", "--step", "0.001", "--master", "jacobi", "--strict",
                 "--energy-tol", "1"]) in (3, 4)
    capsys.readouterr()
    assert main(["simulate", ssp, "--stop", "1", "--strict"]) == 0      # the system's own master and step
    out = capsys.readouterr().out
    assert "energy: 6 power bond(s)" in out


@pytest.mark.parametrize("build, env", [("native", None), ("pythonfmu", "1")])
def test_plausibility_warnings_are_the_same_in_every_build(build, env, monkeypatch):
    """The same C core warns through the native FMU's FMI layer, the pythonfmu shim's C fast
    path (the default above) and the pythonfmu slave's Python path (HYDROLEG_NO_FASTPATH=1)."""
    ref, _ = _leg(1e-3, "jacobi")
    if env:
        monkeypatch.setenv("HYDROLEG_NO_FASTPATH", env)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = simulate_ssp(str(packing.ssp_path("leg-position", build)), 1.0, 1e-3, "jacobi")
    assert r.plausibility == ref.plausibility and len(ref.plausibility) >= 2


# ------------------------------------------------------------------------ ECCO mode
def test_ecco_mode_is_reproducible_bit_for_bit_and_stable_at_1ms():
    path = str(packing.ssp_path("leg-position"))
    runs = [simulate_ssp(path, 0.5, 1e-3, "ecco") for _ in range(2)]
    a, b = runs
    assert a.stats["step_sizes"] == b.stats["step_sizes"]          # the step sequence, bit for bit
    assert np.array_equal(a.data, b.data)
    assert a.stats["step_sizes"][0] == pytest.approx(1e-4)          # the first: max_step / 10
    assert a.stats["h_min"] < 1e-4 < 2e-4 < a.stats["h_max"] <= 1e-3 * (1 + 1e-12)
    knee = a["leg.q_knee"][a.time >= 0.3]
    assert knee.max() - knee.min() < 0.01                         # Jacobi at 1 ms swings by 0.6 rad
    for name in ("hip rod", "knee rod"):
        assert abs(a.stats["bond_residual_J"][name]) < 0.02 * a.stats["bond_transferred_J"][name]
    assert a.energy == {}    # sub-steps between the rows: the rows do not carry the bonds' energies


def test_ecco_refuses_a_system_without_a_bond():
    with pytest.raises(ValueError, match="no power bond"):
        simulate_ssp(str(packing.ssp_path("hdu-step")), 0.01, 1e-3, "ecco")
