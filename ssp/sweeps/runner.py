"""``sweep``: the cases of a Design run on a dask.distributed cluster (a LocalCluster of worker
processes, or an existing one by its scheduler address), one row per case.  See docs/sweeps.md."""
from __future__ import annotations

import logging
import math
import os
import statistics
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from .design import METRICS, Case, Design
from .store import Store
from .worker import run_case


@dataclass
class SweepResult:
    rows: list[dict]          # one per case, in case order
    summary: dict
    out: Path | None

    def column(self, name: str) -> list:
        return [r.get(name, math.nan) for r in self.rows]


def default_workers() -> int:
    """One worker process per core this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        return os.cpu_count() or 1


def open_client(workers: int | None = None, scheduler: str | None = None):
    """(client, cleanup, cluster description): ``scheduler``'s cluster, else a LocalCluster of
    ``workers`` single-threaded worker processes (default: one per core)."""
    from distributed import Client, LocalCluster
    if scheduler:
        client = Client(scheduler)
        return client, client.close, {"kind": "scheduler", "address": scheduler}
    n = workers or default_workers()
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.CRITICAL)   # worker heartbeats failing at shutdown are noise
    client = Client(cluster)

    def cleanup():
        client.close()
        cluster.close()
    return client, cleanup, {"kind": "local", "workers": n}


def row_of(case: Case, r: dict, outputs: list[str]) -> dict:
    nan = {f"{o}.{m}": math.nan for o in outputs for m in METRICS}
    return {"case": case.index, **case.params, "status": r["status"], "error": r["error"],
            **nan, **r.get("metrics", {})}


def _lost(e: BaseException) -> dict:
    return {"status": "failed", "error": f"worker lost: {type(e).__name__}: {e}", "metrics": {},
            "wall_s": math.nan, "first": False}


def _run_cases(client, todo: list[Case], task: tuple, store: Store, outputs, progress, on_row) -> list[dict]:
    """Submit every case, record each as it finishes; the workers' timing records."""
    from distributed import as_completed
    from tqdm import tqdm
    path, fixed, stop, step, master, options, window = task
    token = uuid.uuid4().hex[:12]
    futures = {client.submit(run_case, path, {**fixed, **c.params}, stop, step, master, list(outputs),
                             options, window, key=f"hydroleg-case-{token}-{c.index}", pure=False): c for c in todo}
    timings, failed = [], sum(r["status"] != "ok" for r in store.rows.values())
    bar = tqdm(total=len(store.rows) + len(todo), initial=len(store.rows), unit="case", desc="sweep",
               disable=not progress, dynamic_ncols=True)
    try:
        for fut in as_completed(futures):
            case = futures.pop(fut)
            try:
                r = fut.result()
            except Exception as e:     # noqa: BLE001  the worker died too often (KilledWorker)
                r = _lost(e)
            row = row_of(case, r, outputs)
            store.add(row)
            timings.append({**{k: r.get(k) for k in ("wall_s", "first", "pid")}, "trust": len(r.get("trust", []))})
            failed += row["status"] != "ok"
            bar.update(1)
            bar.set_postfix(failed=failed)
            if on_row is not None:
                on_row(row)
    finally:
        bar.close()
        for fut in futures:
            fut.cancel()
    return timings


def _timing_summary(timings: list[dict]) -> dict:
    first = [t["wall_s"] for t in timings if t["first"] and t["wall_s"] == t["wall_s"]]
    later = [t["wall_s"] for t in timings if not t["first"] and t["wall_s"] == t["wall_s"]]
    return {"first_case_s": statistics.median(first) if first else None,
            "per_case_after_first_s": statistics.median(later) if later else None,
            "worker_processes": len({t["pid"] for t in timings if t.get("pid")}),
            # cases (of those run now) whose run gave energy / plausibility warnings (docs/energy.md)
            "cases_with_trust_warnings": sum(1 for t in timings if t.get("trust"))}


def resolve_system(system: str, fmus: str = "pythonfmu") -> str:
    """An .ssp path as given, or one of our systems' names: its built archive."""
    from .. import packing
    if Path(system).exists() or str(system).endswith(".ssp") or system not in packing.names():
        return str(system)
    path = packing.ssp_path(system, fmus)
    if not path.exists():
        raise FileNotFoundError(f"{path} is not built: run `make build` (or `hydroleg build`)")
    return str(path)


def sweep(system: str, stop: float, step: float, *, master: str = "jacobi", vary: dict | None = None,
          sample: dict | None = None, samples: int = 0, seed: int | None = 0, outputs=(),
          fixed: dict | None = None, workers: int | None = None, scheduler: str | None = None,
          client=None, out=None, resume: bool = False, progress: bool = True, on_row=None,
          options: dict | None = None, fmus: str = "pythonfmu", plots: bool = True,
          window: float | None = None) -> SweepResult:
    """Run ``system`` (an .ssp path or one of our systems' names) once per case of the grid
    ``vary`` (name -> values; their product) times the Latin hypercube ``sample`` (name ->
    (lo, hi); ``samples`` points, ``seed``), each with ``fixed`` too, from 0 to ``stop`` by
    ``step`` with ``master`` (``options``: rtol, atol, ...).  ``outputs``: connectors whose
    final, min, max, mean and rms each row gets ('A-B': the difference of two connectors;
    ``window``: min .. rms over the last ``window`` seconds only).  On ``client`` (a distributed.Client), else the
    cluster at ``scheduler``, else a LocalCluster of ``workers`` processes (default one per
    core).  ``out``: DIR for cases.csv / cases.parquet / summary.json / plots (None: in memory);
    ``resume``: skip the cases already in DIR.  ``on_row(row)`` is called as each case finishes."""
    t0 = time.perf_counter()
    path = resolve_system(system, fmus)
    if not Path(path).exists():
        raise FileNotFoundError(f"{path}: no such SSP archive")
    design = Design(dict(vary or {}), dict(sample or {}), samples, seed, dict(fixed or {}))
    cases, outputs = design.cases(), list(outputs)
    spec = {"system": os.path.abspath(path), "stop": stop, "step": step, "master": master,
            "design": design.to_json(), "outputs": outputs, "options": dict(options or {}), "window": window}
    store = Store(out, design.names, outputs, spec, resume)
    todo = [c for c in cases if c.index not in store.rows]
    resumed = len(cases) - len(todo)
    cleanup, cluster = None, {"kind": "client"}
    try:
        if todo:
            if client is None:
                client, cleanup, cluster = open_client(workers, scheduler)
            task = (path, design.fixed, stop, step, master, dict(options or {}), window)
            timings = _run_cases(client, todo, task, store, outputs, progress, on_row)
        else:
            timings = []
    finally:
        store.close()
        if cleanup is not None:
            cleanup()
    rows = store.ordered()
    summary = {"cases": len(cases), "ok": sum(r["status"] == "ok" for r in rows),
               "failed": sum(r["status"] != "ok" for r in rows), "resumed": resumed,
               "run": len(timings), "wall_time_s": time.perf_counter() - t0, "cluster": cluster,
               **_timing_summary(timings), **spec}
    store.finish(summary)
    if out is not None and plots and rows:
        from .plots import plot_sweep
        plot_sweep(Path(out), rows, design, outputs)
    return SweepResult(rows, summary, None if out is None else Path(out))
