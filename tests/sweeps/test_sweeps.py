"""Sweeps on a real dask LocalCluster (2 worker processes): rows equal `hydroleg simulate
--param` runs bit for bit, do not depend on worker count or completion order, survive an
interruption (--resume) and a killed worker, and record a bad case with its message."""
import math
import os
import signal

import numpy as np
import pyarrow.parquet as pq
import pytest

from hydroleg.ssp import cli, packing
from hydroleg.ssp.recorder import read_csv
from hydroleg.ssp.sweeps import sweep
from hydroleg.ssp.sweeps.worker import CaseRunner

SYSTEM = "hdu-step"
STOP, STEP = 0.2, 1e-3
VARY = {"controller.Kp": [0.4, 0.8, -1.0], "controller.Ki": [0.6, 1.2]}   # Kp < 0: refused by the FMU
OUTPUTS = ["hdu.F_out", "controller.u"]


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
        for x, y in ((a[k], b[k]) for k in a))


@pytest.fixture(scope="module")
def client():
    from hydroleg.ssp.sweeps import open_client
    c, cleanup, _ = open_client(workers=2)
    yield c
    cleanup()


@pytest.fixture(scope="module")
def reference(client, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    return sweep(SYSTEM, STOP, STEP, vary=VARY, outputs=OUTPUTS, client=client, out=out, progress=False)


def test_rows_equal_simulate_runs_bit_for_bit(reference, tmp_path, capsys):
    path = str(packing.ssp_path(SYSTEM, "pythonfmu"))
    assert [r["case"] for r in reference.rows] == list(range(6))
    for row in reference.rows:
        args = ["simulate", path, "--stop", str(STOP), "--step", str(STEP), "--out", str(tmp_path / "r.csv")]
        args += [a for k in VARY for a in ("--param", f"{k}={row[k]!r}")]
        capsys.readouterr()
        rc = cli.main(args)
        if row["controller.Kp"] < 0:
            assert rc == 1 and row["status"] == "failed"
            assert capsys.readouterr().err.splitlines()[0] == f"hydroleg: {row['error']}".splitlines()[0]
            assert "fmi2SetReal returned fmi2Error" in row["error"] and "Kp" in row["error"]
            assert all(math.isnan(row[f"{o}.final"]) for o in OUTPUTS)
            continue
        assert rc == 0 and row["status"] == "ok" and row["error"] == ""
        r = read_csv(tmp_path / "r.csv")
        for o in OUTPUTS:
            y = r[o]
            assert row[f"{o}.final"] == y[-1]          # bit for bit
            assert row[f"{o}.min"] == y.min() and row[f"{o}.max"] == y.max()
    assert reference.summary["ok"] == 4 and reference.summary["failed"] == 2


def test_a_failing_case_message_is_the_simulate_message(reference, capsys):
    bad = [r for r in reference.rows if r["status"] == "failed"][0]
    path = str(packing.ssp_path(SYSTEM, "pythonfmu"))
    capsys.readouterr()
    cli.main(["simulate", path, "--stop", str(STOP), "--step", str(STEP),
              "--param", f"controller.Kp={bad['controller.Kp']!r}", "--param", f"controller.Ki={bad['controller.Ki']!r}"])
    assert capsys.readouterr().err == f"hydroleg: {bad['error']}\n"


def test_independent_of_worker_count_and_order(reference, tmp_path):
    one = sweep(SYSTEM, STOP, STEP, vary=VARY, outputs=OUTPUTS, workers=1, out=tmp_path / "one", progress=False)
    assert all(_same(a, b) for a, b in zip(one.rows, reference.rows)) and len(one.rows) == len(reference.rows)
    assert (tmp_path / "one" / "cases.csv").read_text() == (reference.out / "cases.csv").read_text()
    # in this process, one cached Simulation, the cases in reverse order
    path = str(packing.ssp_path(SYSTEM, "pythonfmu"))
    runner = CaseRunner()
    try:
        for row in reversed(reference.rows):
            r = runner.run_case(path, {k: row[k] for k in VARY}, STOP, STEP, reference.summary["master"], OUTPUTS)
            assert r["status"] == row["status"] and r["error"] == row["error"]
            assert all(r["metrics"][k] == row[k] for k in r["metrics"])
    finally:
        runner.close()
    assert r["done"] == len(reference.rows) and not r["first"]    # one cached Simulation


def test_resume_after_an_interruption_equals_an_uninterrupted_sweep(client, reference, tmp_path):
    seen = []

    def interrupt(row):
        seen.append(row)
        if len(seen) == 3:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        sweep(SYSTEM, STOP, STEP, vary=VARY, outputs=OUTPUTS, client=client, out=tmp_path, progress=False,
              on_row=interrupt)
    assert not (tmp_path / "cases.parquet").exists()
    r = sweep(SYSTEM, STOP, STEP, vary=VARY, outputs=OUTPUTS, client=client, out=tmp_path, progress=False,
              resume=True)
    assert r.summary["resumed"] >= 3 and r.summary["resumed"] + r.summary["run"] == 6
    assert (tmp_path / "cases.csv").read_text() == (reference.out / "cases.csv").read_text()
    a, b = (pq.read_table(d / "cases.parquet") for d in (tmp_path, reference.out))
    assert a.schema == b.schema and all(_same(x, y) for x, y in zip(a.to_pylist(), b.to_pylist()))
    assert all(_same(x, y) for x, y in zip(a.to_pylist(), reference.rows)) and a.num_rows == 6
    with pytest.raises(ValueError, match="another sweep"):
        sweep(SYSTEM, STOP * 2, STEP, vary=VARY, outputs=OUTPUTS, client=client, out=tmp_path, resume=True)


def test_a_killed_worker_still_gives_every_case_exactly_once(tmp_path):
    from hydroleg.ssp.sweeps import open_client
    client, cleanup, _ = open_client(workers=2)
    vary = {"controller.Kp": [0.2 + 0.1 * i for i in range(12)]}
    killed = []

    def kill_one(row):
        if not killed:
            pids = client.run(os.getpid)
            pid = sorted(pids.values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
    try:
        r = sweep(SYSTEM, 1.0, STEP, vary=vary, outputs=OUTPUTS, client=client, out=tmp_path / "k",
                  progress=False, on_row=kill_one)
    finally:
        cleanup()
    assert killed
    assert [row["case"] for row in r.rows] == list(range(12)) and r.summary["ok"] == 12
    assert (tmp_path / "k" / "cases.csv").read_text().count("\n") == 13
    ref = sweep(SYSTEM, 1.0, STEP, vary=vary, outputs=OUTPUTS, workers=1, progress=False)
    assert all(_same(a, b) for a, b in zip(r.rows, ref.rows))


def test_reused_instances_give_the_fresh_runs_bit_for_bit():
    from hydroleg.ssp.archive import open_ssp
    from hydroleg.ssp.master import Simulation
    from hydroleg.ssp.reader import read_ssd
    params = [{"controller.Kp": 0.5}, {"controller.Kp": -1.0}, {}, {"controller.Kp": 0.5}]
    with open_ssp(packing.ssp_path(SYSTEM, "pythonfmu")) as folder:
        system = read_ssd(folder)
        kept = Simulation(system)
        try:
            for p in params:
                kept.set_parameters(p)
                try:
                    a = kept.run(STOP, STEP, keep=True)
                except Exception as e:
                    with pytest.raises(type(e)):
                        Simulation(system, parameters=p).run(STOP, STEP)
                    continue
                b = Simulation(system, parameters=p).run(STOP, STEP)
                assert all(np.array_equal(a[c], b[c]) for c in b.columns)
                assert all(u.kept for u in kept.units)
        finally:
            kept.close()
        assert not any(u.kept or u.instantiated for u in kept.units)
