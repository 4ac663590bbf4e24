"""The sweep studies of `hydroleg run` (sweep-hdu-compensation, sweep-cosim-step, sweep-fl-robustness):
linked design names, agreement with the serial experiments they generalise, --full and --scheduler."""
import dataclasses
import json
import math

import numpy as np
import pytest

from hydroleg.ssp import cli
from hydroleg.ssp.experiments import RunContext, common, cosim_accuracy, sweep_compensation, sweep_cosim_step, sweep_studies
from hydroleg.ssp.experiments.hdu import DESIRED
from hydroleg.ssp.recorder import read_csv
from hydroleg.ssp.sweeps import sweep


@pytest.fixture(scope="module")
def client():
    from hydroleg.ssp.sweeps import open_client
    c, cleanup, _ = open_client(workers=2)
    yield c
    cleanup()


def test_a_linked_name_sets_every_linked_parameter_to_the_value(client, tmp_path):
    """'hdu.K0+compensator.K=2e6' is the same case as --param hdu.K0=2e6 --param compensator.K=2e6."""
    stop = 0.2
    r = sweep("hdu-compensation", stop, 1e-3, master="gauss-seidel", vary={"hdu.K0+compensator.K": [2e6]},
              outputs=["hdu.F_out"], client=client, progress=False)
    out = tmp_path / "sim.csv"
    assert cli.main(["simulate", "hdu-compensation", "--stop", str(stop), "--step", "1e-3", "--master", "gauss-seidel",
                     "--param", "hdu.K0=2e6", "--param", "compensator.K=2e6", "--out", str(out)]) == 0
    row = r.rows[0]
    assert row["status"] == "ok" and row["hdu.K0+compensator.K"] == 2e6
    assert row["hdu.F_out.final"] == read_csv(out)["hdu.F_out"][-1]
    # and not the case with only the load changed (the compensator's model of it matters)
    r1 = sweep("hdu-compensation", stop, 1e-3, master="gauss-seidel", vary={"hdu.K0": [2e6]},
               outputs=["hdu.F_out"], client=client, progress=False)
    assert r1.rows[0]["hdu.F_out.final"] != row["hdu.F_out.final"]


def _nrmse(y, ref):
    return math.sqrt(np.mean((y - ref) ** 2)) / np.ptp(ref) * 100.0


def test_compensation_grid_agrees_with_serial_runs_and_the_compensator_helps_linear_loads(tmp_path):
    o = sweep_compensation.sweep_hdu_compensation(RunContext(tmp_path))
    assert not o.failures(), o.failures()
    # the stiff linear point of the grid, recomputed serially here (as hdu-compensation does it)
    f, (k, b) = sweep_compensation.GRID_FREQ, sweep_compensation.FREQ_LOADS["stiff"]
    ov = sweep_compensation._fixed(f, variable=False)

    def force(**p):
        return common.simulate("hdu-compensation", {**ov, **p}, sweep_compensation.STOP, 1e-3,
                               "gauss-seidel").result["hdu.F_out"]
    desired = force(**{"hdu.K0": DESIRED[0], "hdu.Bp0": DESIRED[1], "compensator.enabled": False})
    load = {"hdu.K0": k, "compensator.K": k, "hdu.Bp0": b, "compensator.Bp": b}
    ratio = _nrmse(force(**load, **{"compensator.enabled": True}), desired) / \
        _nrmse(force(**load, **{"compensator.enabled": False}), desired)
    assert o.metrics["grid_stiff_linear_ratio"] == pytest.approx(ratio, rel=1e-9)
    assert o.metrics["stiff_sine3hz_compensated_over_uncompensated"] == pytest.approx(ratio, rel=1e-9)
    # physics: on a linear load (M = N = 0) the compensator knows the whole load, so it helps everywhere
    lines = (tmp_path / "results.csv").read_text().splitlines()
    head = lines[0].split(",")
    rows = [dict(zip(head, map(float, line.split(",")))) for line in lines[1:]]
    assert len(rows) == o.metrics["grid_points"] == 81
    linear = [r for r in rows if r["hdu.M"] == 0.0 and r["hdu.N"] == 0.0 and math.isfinite(r["ratio"])]
    assert len(linear) >= 8 and all(r["ratio"] < 1.0 for r in linear), [r["ratio"] for r in linear]
    assert (tmp_path / "benefit_grid.png").stat().st_size > 10_000


def test_max_step_within_needs_every_smaller_step_within():
    rows = [{"step_s": h, "status": s, "nrmse_pct": e}
            for h, s, e in ((1e-4, "ok", 0.2), (2e-4, "ok", 0.9), (4e-4, "ok", 1.2), (8e-4, "ok", 0.5))]
    assert sweep_cosim_step.max_step_within(rows) == 2e-4            # 0.8 ms is back within, 0.4 ms is not
    rows[0]["status"] = "failed"
    assert sweep_cosim_step.max_step_within(rows) is None


def test_cosim_step_sweep_agrees_with_cosim_accuracy(tmp_path, monkeypatch):
    """A reduced study (two masters): the sweep's NRMSE equals cosim-accuracy's run_one case by case."""
    monkeypatch.setattr(cosim_accuracy, "masters", lambda: ("jacobi", "gauss-seidel"))
    monkeypatch.setitem(cosim_accuracy.STUDIES, "leg", dataclasses.replace(cosim_accuracy.STUDIES["leg"],
                                                                          steps=(2.5e-4, 1e-3)))
    o = sweep_cosim_step.sweep_cosim_step(RunContext(tmp_path))
    assert not o.failures(), o.failures()
    m = o.metrics
    assert m["hdu_default_crosscheck_rel"] <= 1e-6 and m["leg_default_crosscheck_rel"] <= 1e-6
    # cosim-accuracy's tables: Jacobi on the HDU is within 1 % up to 0.5 ms, Gauss-Seidel up to 4 ms (0.87 %);
    # the leg's Jacobi is within at 0.25 ms and diverges at 1 ms
    assert m["hdu_jacobi_max_step_within_1pct_s"] == 5e-4
    assert m["hdu_gauss_seidel_max_step_within_1pct_s"] == 4e-3
    assert m["leg_jacobi_max_step_within_1pct_s"] == 2.5e-4
    assert m["leg_gauss_seidel_max_step_within_1pct_s"] == 1e-3
    lines = (tmp_path / "results.csv").read_text().splitlines()
    assert len(lines) == 1 + 2 * (len(cosim_accuracy.STUDIES["hdu"].steps) + 2)
    ref = cosim_accuracy.reference("leg")
    own = cosim_accuracy.run_one(RunContext(), "leg", "gauss-seidel", 1e-3, ref)
    mine = [line.split(",", 1)[1] for line in lines[1:] if line.split(",")[1:4] == ["leg", "gauss-seidel", "0.001"]]
    assert float(mine[0].split(",")[4]) == pytest.approx(own.nrmse, rel=1e-6)


def test_run_full_and_scheduler_reach_the_sweep_studies(tmp_path, monkeypatch):
    """`hydroleg run sweep-fl-robustness --full --scheduler ADDR`: the full sample count, on that cluster."""
    from distributed import LocalCluster
    monkeypatch.setattr(sweep_studies, "FL_SAMPLES_FULL", 3)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        code = cli.main(["run", "sweep-fl-robustness", "--out", str(tmp_path), "--full",
                         "--scheduler", cluster.scheduler_address])
    assert code in (0, 1)     # 3 samples may fall outside a paper check's band: only the plumbing is tested here
    info = json.loads((tmp_path / "sweep-fl-robustness" / "cluster.json").read_text())
    assert info["cluster"] == {"kind": "scheduler", "address": cluster.scheduler_address}
    cases = (tmp_path / "sweep-fl-robustness" / "modified" / "cases.csv").read_text().splitlines()
    assert len(cases) == 1 + 3
