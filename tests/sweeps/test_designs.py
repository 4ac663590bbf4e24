"""Sweep designs beyond the grid: one at a time (tornado), the run settings step and master as
design names, a reference trajectory (nrmse_pct per case), chunks of cases per task."""
import math

import numpy as np
import pytest

from hydroleg.ssp import cli
from hydroleg.ssp.recorder import read_csv
from hydroleg.ssp.sweeps import Design, parse_oat, parse_vary, sweep
from hydroleg.ssp.sweeps.plots import sensitivities

SYSTEM = "hdu-step"
STOP, STEP = 0.2, 1e-3


@pytest.fixture(scope="module")
def client():
    from hydroleg.ssp.sweeps import open_client
    c, cleanup, _ = open_client(workers=2)
    yield c
    cleanup()


def _simulate(tmp_path, name, *args):
    out = tmp_path / f"{name}.csv"
    assert cli.main(["simulate", SYSTEM, "--stop", str(STOP), "--out", str(out), *args]) == 0
    return read_csv(out)


def test_oat_cases_are_the_baseline_then_each_parameter_low_and_high():
    d = Design(oat=parse_oat(["a.x=1:2:4", "b.y=0:10"]))
    assert [c.params for c in d.cases()] == [
        {"a.x": 2.0, "b.y": 5.0}, {"a.x": 1.0, "b.y": 5.0}, {"a.x": 4.0, "b.y": 5.0},
        {"a.x": 2.0, "b.y": 0.0}, {"a.x": 2.0, "b.y": 10.0}]
    with pytest.raises(ValueError, match="cannot be combined"):
        Design(vary={"a.x": [1.0]}, oat=parse_oat(["b.y=0:1"])).cases()
    with pytest.raises(ValueError, match="lo <= base <= hi"):
        parse_oat(["a.x=3:1"])
    assert parse_vary(["master=jacobi,gauss-seidel", "step=1e-3"]) == {
        "master": ["jacobi", "gauss-seidel"], "step": [1e-3]}


def test_oat_sweep_against_a_reference_run(client, tmp_path):
    ref = _simulate(tmp_path, "ref", "--step", str(STEP))
    other = _simulate(tmp_path, "kp04", "--step", str(STEP), "--param", "controller.Kp=0.4")
    reference = {"time": ref.time, "hdu.F_out": ref["hdu.F_out"]}
    r = sweep(SYSTEM, STOP, STEP, oat=parse_oat(["controller.Kp=0.4:0.8:1.2", "controller.Ki=0.6:1.2:2.4"]),
              outputs=["hdu.F_out"], reference=reference, client=client, out=tmp_path / "oat", progress=False)
    rows = r.rows
    assert rows[0]["controller.Kp"] == 0.8 and rows[0]["hdu.F_out.nrmse_pct"] == 0.0   # the reference's own case
    e = other["hdu.F_out"] - ref["hdu.F_out"]
    expected = math.sqrt(np.mean(e * e)) / np.ptp(ref["hdu.F_out"]) * 100.0
    assert rows[1]["hdu.F_out.nrmse_pct"] == pytest.approx(expected, rel=1e-12)   # same formula, other order
    # a stiffer proportional gain overshoots more: the peak force rises with Kp
    assert rows[1]["hdu.F_out.max"] < rows[0]["hdu.F_out.max"] < rows[2]["hdu.F_out.max"]
    sens = dict((n, (lo, hi)) for n, lo, hi in sensitivities(rows, ["controller.Kp", "controller.Ki"],
                                                               "hdu.F_out.nrmse_pct"))
    assert abs(sens["controller.Kp"][0]) > abs(sens["controller.Ki"][0])
    assert (tmp_path / "oat" / "hdu.F_out.nrmse_pct.tornado.png").stat().st_size > 10_000


def test_master_and_step_as_design_names_equal_simulate_runs(client, tmp_path):
    vary = {"master": ["jacobi", "gauss-seidel"], "step": [1e-3, 5e-4]}
    r1 = sweep(SYSTEM, STOP, STEP, vary=vary, outputs=["hdu.F_out"], client=client, progress=False, chunk=1)
    r3 = sweep(SYSTEM, STOP, STEP, vary=vary, outputs=["hdu.F_out"], client=client, progress=False, chunk=3)
    assert r1.rows == r3.rows
    for row in r1.rows:
        sim = _simulate(tmp_path, "ms", "--step", repr(row["step"]), "--master", row["master"])
        assert row["hdu.F_out.final"] == sim["hdu.F_out"][-1]     # bit for bit
        assert row["hdu.F_out.max"] == sim["hdu.F_out"].max()
    assert r1.rows[0]["hdu.F_out.final"] != r1.rows[2]["hdu.F_out.final"]   # the master mattered


def test_a_reference_without_the_outputs_is_refused(client):
    with pytest.raises(ValueError, match="'time' column"):
        sweep(SYSTEM, STOP, STEP, vary={"controller.Kp": [0.5]}, outputs=["hdu.F_out"],
              reference={"time": [0.0, 1.0], "hdu.x_piston": [0.0, 1.0]}, client=client, progress=False)


def test_cli_refuses_a_bad_oat(capsys):
    assert cli.main(["sweep", SYSTEM, "--stop", "0.1", "--step", "1e-3", "--oat", "controller.Kp=2:1",
                     "--output", "hdu.F_out"]) == 2
    assert "lo <= base <= hi" in capsys.readouterr().err
