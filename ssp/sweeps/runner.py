"""``sweep``: the cases of a Design run on a dask.distributed cluster (a LocalCluster of worker
processes, or an existing one by its scheduler address), one row per case.  See docs/sweeps.md."""
from __future__ import annotations

import logging
import math
import os
import statistics
import time
import uuid
import warnings
from dataclasses import dataclass
from pathlib import Path

from ..masters import options_for
from .design import Case, Design
from .store import Store, columns
from .worker import run_cases

WARNINGS_KEPT = 10     # distinct warning messages in summary.json
STATUSES = ("ok", "warning", "diverged", "failed")   # a case's status (docs/sweeps.md)


@dataclass
class SweepResult:
    rows: list[dict]          # one per case, in case order
    summary: dict
    out: Path | None

    def column(self, name: str) -> list:
        return [r.get(name, math.nan) for r in self.rows]

    def to_dataframe(self):
        """The cases as a pandas DataFrame, one row per case (pip install hydroleg[pandas])."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SweepResult.to_dataframe needs pandas: pip install hydroleg[pandas]") from None
        return pd.DataFrame(self.rows).set_index("case")

    @property
    def cases(self):
        """The cases: a DataFrame when pandas is installed, else the rows (dicts)."""
        try:
            return self.to_dataframe()
        except ImportError:
            return self.rows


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


def row_of(case: Case, r: dict, outputs: list[str], referenced: tuple = ()) -> dict:
    nan = {c: math.nan for c in columns([], outputs, referenced)[3:]}
    return {"case": case.index, **case.params, "status": r["status"], "error": r["error"],
            **nan, **r.get("metrics", {})}


def _lost(e: BaseException) -> dict:
    return {"status": "failed", "error": f"worker lost: {type(e).__name__}: {e}", "metrics": {},
            "wall_s": math.nan, "first": False}


def slots_of(client) -> int:
    """The number of cases the cluster runs at once (its workers' threads)."""
    return max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))


def chunk_size(n_cases: int, slots: int) -> int:
    """Cases per task: about eight tasks per slot (the last ones balance the load), at most 32
    cases (a worker lost mid-task costs at most that many cases run again)."""
    return max(1, min(32, n_cases // (8 * slots)))


def _submit(client, todo: list[Case], task: tuple, outputs, chunk: int | None) -> dict:
    """The futures of ``todo`` in chunks of cases: future -> its cases."""
    path, fixed, stop, step, master, options, window, reference = task
    size = chunk or chunk_size(len(todo), slots_of(client))
    token = uuid.uuid4().hex[:12]
    if reference is not None:      # sent to every worker once, not with every task
        reference = client.scatter([reference], broadcast=True, hash=False)[0]
    futures = {}
    for k in range(0, len(todo), size):
        part = todo[k:k + size]
        cases = [(c.index, {**fixed, **c.params}) for c in part]
        fut = client.submit(run_cases, path, cases, stop, step, master, list(outputs), options, window,
                            reference, key=f"hydroleg-cases-{token}-{part[0].index}", pure=False)
        futures[fut] = part
    return futures


def _run_cases(client, todo: list[Case], task: tuple, store: Store, outputs, progress, on_row,
               chunk: int | None = None) -> list[dict]:
    """Submit every case, record each as its chunk finishes; the workers' timing records."""
    from distributed import as_completed
    from tqdm import tqdm
    futures = _submit(client, todo, task, outputs, chunk)
    referenced = tuple(o for o in outputs if task[-1] is not None and o in task[-1])
    timings, failed = [], sum(r["status"] == "failed" for r in store.rows.values())
    bar = tqdm(total=len(store.rows) + len(todo), initial=len(store.rows), unit="case", desc="sweep",
               disable=not progress, dynamic_ncols=True)
    try:
        for fut in as_completed(futures):
            part = futures.pop(fut)
            try:
                results = fut.result()
            except Exception as e:     # noqa: BLE001  the worker died too often (KilledWorker)
                results = [{"case": c.index, **_lost(e)} for c in part]
            for case, r in zip(part, results):
                row = row_of(case, r, outputs, referenced)
                store.add(row)
                timings.append({"case": case.index,
                                **{k: r.get(k) for k in ("wall_s", "first", "pid", "done", "rss_mb", "warnings")},
                                "trust": len(r.get("trust") or ())})
                failed += row["status"] == "failed"
                if on_row is not None:
                    on_row(row)
            bar.update(len(part))
            bar.set_postfix(failed=failed)
    finally:
        bar.close()
        for fut in futures:
            fut.cancel()
    return timings


def _memory_summary(timings: list[dict]) -> dict:
    """The resident memory of the worker process that ran the most cases: after its 10th case
    and after its last (a worker that leaks grows with the cases)."""
    by_pid: dict = {}
    for t in timings:
        if t.get("pid") and t.get("done"):
            by_pid.setdefault(t["pid"], {})[t["done"]] = t.get("rss_mb")
    if not by_pid:
        return {}
    seen = max(by_pid.values(), key=len)
    last = max(seen)
    return {"worker_cases": last, "worker_rss_mb_after_case_10": seen.get(10),
            "worker_rss_mb_after_last_case": seen[last]}


def _timing_summary(timings: list[dict]) -> dict:
    first = [t["wall_s"] for t in timings if t["first"] and t["wall_s"] == t["wall_s"]]
    later = [t["wall_s"] for t in timings if not t["first"] and t["wall_s"] == t["wall_s"]]
    return {"first_case_s": statistics.median(first) if first else None,
            "per_case_after_first_s": statistics.median(later) if later else None,
            "worker_processes": len({t["pid"] for t in timings if t.get("pid")}),
            "cases_with_warnings": sum(bool(t.get("warnings")) for t in timings),
            "warnings": list(dict.fromkeys(w for t in timings for w in t.get("warnings") or ()))[:WARNINGS_KEPT],
            # cases (of those run now) whose run gave energy / plausibility warnings (docs/energy.md)
            "cases_with_trust_warnings": sum(1 for t in timings if t.get("trust")),
            **_memory_summary(timings)}


def _checked_reference(reference: dict | None, outputs: list[str]) -> dict | None:
    """``reference`` as float arrays: a 'time' column and at least one of the outputs."""
    if reference is None:
        return None
    import numpy as np
    ref = {k: np.asarray(v, dtype=float) for k, v in dict(reference).items()}
    if "time" not in ref or not any(o in ref for o in outputs):
        raise ValueError(f"the reference needs a 'time' column and one of the outputs {outputs}; "
                         f"it has {sorted(ref)}")
    if any(len(v) != len(ref["time"]) for v in ref.values()) or len(ref["time"]) < 2:
        raise ValueError("the reference's columns must have the same length (at least 2 samples)")
    return {k: v for k, v in ref.items() if k == "time" or k in outputs}


def _digest(reference: dict) -> str:
    """A fingerprint of the reference (sweep.json: --resume continues only the same sweep)."""
    import hashlib
    h = hashlib.sha256()
    for k in sorted(reference):
        h.update(k.encode() + reference[k].tobytes())
    return h.hexdigest()[:16]


def resolve_system(system: str, fmus: str = "pythonfmu") -> str:
    """An .ssp path as given, or one of our systems' names: its built archive."""
    from .. import packing
    if Path(system).exists() or str(system).endswith(".ssp") or system not in packing.names():
        return str(system)
    path = packing.ssp_path(system, fmus)
    if not path.exists():
        raise FileNotFoundError(f"{path} is not built: run `make build` (or `hydroleg build`)")
    return str(path)


def checked_run(path: str, stop: float | None, step: float | None, master, options: dict,
                cases: list[Case], outputs: list[str]):
    """Before any case runs: every parameter name of the cases and every output checked against
    the system (SSPError with the closest names; a study metric: ValueError naming its forms),
    the run's stop, step, master and options resolved from the system's defaults where None:
    (Simulation.settings' RunSettings, the FMU build, the units of its signals and parameters)."""
    from ..archive import open_ssp
    from ..masters.simulation import Simulation
    from ..metrics import signals_of
    from ..reader import read_ssd
    from .design import SETTINGS
    from .worker import linked
    with open_ssp(path) as folder:
        sim = Simulation(read_ssd(folder))
        seen: dict = {}
        for c in cases:
            for k, v in linked(c.params).items():
                if k not in SETTINGS and k not in seen:
                    seen[k] = v
        sim.set_parameters(seen)
        sim.check_outputs(signals_of(outputs))
        run = sim.settings(stop, step, master, options=options)
        units = sim.units_by_name()
    return run, sim.fmu_build, units


def check_masters(run, cases: list[Case]) -> None:
    """The run's options checked against the masters that run (ValueError before any case):
    the master's own; with ``master`` varied by the design, each of those takes its own."""
    from ..masters import create
    varied = {str(c.params["master"]) for c in cases if "master" in c.params}
    if varied:
        for m in sorted(varied):
            create(m, **options_for(m, run.options))
    else:
        create(run.master, **run.options)


def sweep(system: str, stop: float | None = None, step: float | None = None, master=None, *,
          vary: dict | None = None, sample: dict | None = None, samples: int = 0, seed: int | None = 0, outputs=(),
          fixed: dict | None = None, workers: int | None = None, scheduler: str | None = None,
          client=None, out=None, resume: bool = False, progress: bool = True, on_row=None,
          fmus: str = "pythonfmu", plots: bool = True, window: float | None = None, chunk: int | None = None,
          oat: dict | None = None, reference: dict | None = None, on_start=None, **options) -> SweepResult:
    """Run ``system`` (an .ssp path or one of our systems' names) once per case of the grid
    ``vary`` (name -> values; their product) times the Latin hypercube ``sample`` (name ->
    (lo, hi); ``samples`` points, ``seed``), each with ``fixed`` too, from 0 to ``stop`` by
    ``step`` with ``master`` (a name, or a master object: its name and options go to the
    workers) and its ``options`` (rtol, atol, ...; as Simulation.run).  ``outputs``: connectors whose
    final, min, max, mean and rms each row gets ('A-B': the difference of two connectors;
    ``window``: min .. rms over the last ``window`` seconds only).  On ``client`` (a distributed.Client), else the
    cluster at ``scheduler``, else a LocalCluster of ``workers`` processes (default one per
    core).  ``out``: DIR for cases.csv / cases.parquet / summary.json / plots (None: in memory);
    ``resume``: skip the cases already in DIR.  ``on_row(row)`` is called as each case finishes.
    ``chunk``: cases per dask task (default ``chunk_size``: about eight tasks per worker thread).
    ``oat``: name -> (lo, base, hi), one at a time instead of a grid (a tornado chart).
    ``reference``: {'time': t, output: y, ...}, e.g. a monolithic reference; each output it
    holds gets ``<output>.nrmse_pct`` against it.  Design names ``step`` and ``master`` vary
    the communication step and the master (each varied master then takes the options it
    has).  ``stop``, ``step``, ``master``: None is the system's default; every name is checked
    before the first case (checked_run), the options against the masters after
    ``on_start(settings, fmus)``, which is called with them before the cases run."""
    t0 = time.perf_counter()
    path = resolve_system(system, fmus)
    if not Path(path).exists():
        raise FileNotFoundError(f"{path}: no such SSP archive")
    design = Design(dict(vary or {}), dict(sample or {}), samples, seed, dict(fixed or {}), dict(oat or {}))
    cases, outputs = design.cases(), list(outputs)
    reference = _checked_reference(reference, outputs)
    run, built, units = checked_run(path, stop, step, master, dict(options or {}),
                                    [Case(-1, design.fixed)] + cases, outputs)
    stop, step, master, options = run.stop, run.step, run.master, run.options
    if on_start is not None:
        on_start(run, built)
    check_masters(run, [Case(-1, design.fixed)] + cases)
    spec = {"system": os.path.abspath(path), "stop": stop, "step": step, "master": master,
            "design": design.to_json(), "outputs": outputs, "options": dict(options or {}), "window": window,
            **({"reference": _digest(reference)} if reference is not None else {})}
    store = Store(out, design.names, outputs, spec, resume, tuple(o for o in outputs if o in (reference or {})))
    todo = [c for c in cases if c.index not in store.rows]
    resumed = len(cases) - len(todo)
    cleanup, cluster = None, {"kind": "client"}
    try:
        if todo:
            if client is None:
                client, cleanup, cluster = open_client(workers, scheduler)
            cluster = {**cluster, "worker_threads": slots_of(client)}
            task = (path, design.fixed, stop, step, master, dict(options or {}), window, reference)
            timings = _run_cases(client, todo, task, store, outputs, progress, on_row, chunk)
        else:
            timings = []
    finally:
        store.close()
        if cleanup is not None:
            cleanup()
    rows = store.ordered()
    summary = {"cases": len(cases), **{k: sum(r["status"] == k for r in rows) for k in STATUSES},
               "resumed": resumed, "fmus": built,
               "run": len(timings), "wall_time_s": time.perf_counter() - t0, "cluster": cluster,
               **_timing_summary(timings), **spec}
    store.finish(summary)
    for t in sorted(timings, key=lambda t: t["case"]):   # the workers' warnings, raised here in case order
        for w in t.get("warnings") or ():
            warnings.warn(f"sweep case {t['case']}: {w}", RuntimeWarning, stacklevel=2)
    if out is not None and plots and rows:
        from .plots import plot_sweep
        plot_sweep(Path(out), rows, design, outputs, units=units)
    return SweepResult(rows, summary, None if out is None else Path(out))
