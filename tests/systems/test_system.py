"""System level: SSP archives run in our master, their bindings reach the FMUs, statics are right."""
import numpy as np
import pytest

from hydroleg.ssp import packing
from hydroleg.ssp.archive import open_ssp
from hydroleg.ssp.experiments.hdu import static_displacement
from hydroleg.ssp.master import Simulation
from hydroleg.ssp.reader import read_ssd


def run(name, overrides=None, stop=0.3, step=1e-3, master="jacobi"):
    with open_ssp(packing.ssp_path(name)) as folder:
        return Simulation(read_ssd(folder), parameters=overrides or {}).run(stop, step, master=master)


def test_parameter_bindings_reach_the_fmus():
    r = run("hdu-step")
    t = r.time
    # reference.ssv: step_height = 1000 at 0.01 s (the FMU's default is 0)
    assert np.all(r["reference.y"][t < 0.0099] == 0.0) and np.all(r["reference.y"][t > 0.0101] == 1000.0)
    # hdu.ssv: variable_load = false (the FMU's default is true): the stiffness stays K0
    assert np.all(r["hdu.K_load"] == 1.0e6) and np.ptp(r["hdu.x_piston"]) > 5e-4
    # an override beats the binding
    r2 = run("hdu-step", {"reference.step_height": 500.0})
    assert r2["reference.y"][-1] == 500.0


def test_every_connector_is_recorded_with_fmpy_style_names():
    r = run("hdu-step", stop=0.01)
    with open_ssp(packing.ssp_path("hdu-step")) as folder:
        system = read_ssd(folder)
    expected = [f"{c.name}.{k.name}" for c in system.components for k in c.connectors
                if k.kind in ("input", "output")]
    assert r.columns == expected
    # Jacobi: an input holds the connected output of the previous communication point
    assert np.array_equal(r["controller.F_meas"][1:], r["hdu.F_out"][:-1])


@pytest.mark.parametrize("F", [500.0, 1000.0, 1500.0])
def test_static_displacement_is_the_root_of_the_load_law(F):
    ov = {"reference.ramp_height": 0.0, "reference.step_height": F, "reference.step_time": 0.0,
          "reference.end_time": 0.0}
    r = run("hdu-variable-load", ov, stop=1.5)
    x = r["hdu.x_piston"][-1]
    assert x == pytest.approx(static_displacement(F), rel=2e-3)   # K0 x + M x^4 = F
    assert r["hdu.F_out"][-1] == pytest.approx(F, rel=2e-3)
    rc = run("hdu-variable-load", {**ov, "hdu.variable_load": False}, stop=1.5)
    assert rc["hdu.x_piston"][-1] == pytest.approx(F / 1.0e6, rel=2e-3)  # constant stiffness: x = F/K0


def test_static_force_balance_of_the_piston():
    """At rest the hydraulic force Ap (p1 - p2) carries the load force (friction is velocity dependent)."""
    r = run("hdu-step", stop=0.6)
    pL, F, v = r["hdu.pL"][-1], r["hdu.F_out"][-1], r["hdu.v_piston"][-1]
    assert abs(v) < 1e-5
    assert 3.368e-4 * pL == pytest.approx(F, rel=5e-3)


def test_jacobi_and_gauss_seidel_reach_the_same_steady_state():
    a = run("hdu-step", stop=0.6, master="jacobi")
    b = run("hdu-step", stop=0.6, master="gauss-seidel")
    assert a["hdu.F_out"][-1] == pytest.approx(b["hdu.F_out"][-1], rel=1e-3)
    assert not np.array_equal(a["hdu.F_out"], b["hdu.F_out"])   # they are different algorithms


def test_runs_are_bitwise_reproducible(tmp_path):
    a, b = run("hdu-step", stop=0.1), run("hdu-step", stop=0.1)
    a.to_csv(tmp_path / "a.csv")
    b.to_csv(tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_decimated_recording_keeps_the_same_values():
    from hydroleg.ssp.recorder import Recorder
    full = run("hdu-step", stop=0.1)
    seen = []
    rec = Recorder(every=10, on_row=lambda t, row: seen.append(t))
    with open_ssp(packing.ssp_path("hdu-step")) as folder:
        dec = Simulation(read_ssd(folder)).run(0.1, 1e-3, master="jacobi", recorder=rec)
    assert len(dec.time) == 11 and seen == list(dec.time)
    assert np.array_equal(dec.data, full.data[::10])
