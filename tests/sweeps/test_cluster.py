"""Sweeps on real clusters: a worker killed while it runs a case (the case is run again
elsewhere, every case exactly once, the same rows), a worker's memory over 1,000 cases, and an
external `dask scheduler` + `dask worker` cluster reached through `hydroleg sweep --scheduler`."""
import csv
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hydroleg.ssp import cli
from hydroleg.ssp.sweeps import open_client, sweep

SYSTEM = "hdu-step"
STEP = 1e-3
OUTPUTS = ["hdu.F_out", "controller.u"]


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
        for x, y in ((a[k], b[k]) for k in a))


def _executing(dask_worker):
    """On a worker: the keys of the tasks it is running now."""
    return sorted(str(ts.key) for ts in dask_worker.state.executing)


def _kill_while_running(client, killed: list, stop: threading.Event):
    """Wait until some worker is running a case, then SIGKILL that worker's process."""
    while not stop.is_set() and not killed:
        try:
            running = client.run(_executing)
        except Exception:     # noqa: BLE001  a worker being (re)started
            running = {}
        for addr, keys in running.items():
            if keys:
                pid = client.run(os.getpid, workers=[addr])[addr]
                os.kill(pid, signal.SIGKILL)
                killed.append((pid, keys))
                return
        time.sleep(0.005)


def test_a_worker_killed_mid_case_runs_that_case_again_and_every_case_once(tmp_path):
    vary = {"controller.Kp": [0.3 + 0.05 * i for i in range(8)]}
    stop_t = 3.0                                   # a few hundred ms per case: the kill lands in one
    client, cleanup, _ = open_client(workers=2)
    killed, done = [], threading.Event()
    killer = threading.Thread(target=_kill_while_running, args=(client, killed, done), daemon=True)
    try:
        killer.start()
        r = sweep(SYSTEM, stop_t, STEP, vary=vary, outputs=OUTPUTS, client=client, out=tmp_path / "k",
                  progress=False, chunk=1)
    finally:
        done.set()
        killer.join(5)
        cleanup()
    assert killed, "no worker was running a case when polled"
    pid, keys = killed[0]
    assert len(keys) == 1 and keys[0].startswith("hydroleg-cases-")
    assert [row["case"] for row in r.rows] == list(range(8)) and r.summary["ok"] == 8
    with open(tmp_path / "k" / "cases.csv") as fh:
        assert sorted(int(row["case"]) for row in csv.DictReader(fh)) == list(range(8))
    victim = int(keys[0].rsplit("-", 1)[1])          # the case the killed worker was running
    assert r.rows[victim]["status"] == "ok" and r.rows[victim]["error"] == ""
    ref = sweep(SYSTEM, stop_t, STEP, vary=vary, outputs=OUTPUTS, workers=1, progress=False)
    assert all(_same(a, b) for a, b in zip(r.rows, ref.rows))


def test_a_workers_memory_stays_flat_over_1000_cases(tmp_path):
    vary = {"controller.Kp": [0.4 + 1e-4 * i for i in range(1000)]}
    r = sweep(SYSTEM, 0.02, STEP, vary=vary, outputs=["hdu.F_out"], workers=1, out=tmp_path, progress=False)
    s = r.summary
    assert s["ok"] == 1000 and s["worker_cases"] == 1000
    after_10, after_1000 = s["worker_rss_mb_after_case_10"], s["worker_rss_mb_after_last_case"]
    print(f"worker RSS: {after_10:.1f} MiB after case 10, {after_1000:.1f} MiB after case 1000")
    # a leak of 10 KiB per case (one recorded result kept, one FMU state not freed) would be 10 MiB
    assert after_1000 - after_10 < 10.0, (after_10, after_1000)


@pytest.fixture
def external_cluster(tmp_path):
    """`dask scheduler` and `dask worker` as a user starts them: separate processes."""
    dask = str(Path(sys.executable).parent / "dask")
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = [subprocess.Popen([dask, "scheduler", "--scheduler-file", str(sched_file), "--port", "0",
                               "--dashboard-address", ":0"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        for _ in range(300):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        procs.append(subprocess.Popen([dask, "worker", "--scheduler-file", str(sched_file), "--nworkers", "2",
                                       "--nthreads", "1", "--dashboard-address", ":0"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client
        with Client(scheduler_file=str(sched_file), timeout=60) as c:
            c.wait_for_workers(2, timeout=120)
            address = c.scheduler.address
        yield address
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_sweep_on_an_external_dask_scheduler_equals_the_local_one(external_cluster, tmp_path, capsys):
    args = ["sweep", SYSTEM, "--stop", "0.2", "--step", str(STEP), "--vary", "controller.Kp=0.4,0.8",
            "--vary", "controller.Ki=0.6,1.2", "--output", "hdu.F_out"]
    assert cli.main([*args, "--scheduler", external_cluster, "--out", str(tmp_path / "ext")]) == 0
    printed = capsys.readouterr().out
    assert "4 cases (4 ok, 0 warning, 0 diverged, 0 failed" in printed and external_cluster in printed
    assert cli.main([*args, "--workers", "1", "--out", str(tmp_path / "loc")]) == 0
    assert (tmp_path / "ext" / "cases.csv").read_text() == (tmp_path / "loc" / "cases.csv").read_text()
    import json
    s = json.loads((tmp_path / "ext" / "summary.json").read_text())
    assert s["cluster"]["kind"] == "scheduler" and s["cluster"]["worker_threads"] == 2
    assert s["worker_processes"] >= 1
