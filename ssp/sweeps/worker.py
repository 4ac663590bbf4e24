"""What runs on a sweep's workers: one case, by a per-process cache of the system.

Only paths, parameters and result rows cross process boundaries (FMU instances cannot be
pickled).  Each worker process extracts each archive once, keeps one
``Simulation`` per (archive, master) and reuses its FMU instances from case to case
(``Simulation.run(keep=True)``: fmi2Reset between runs, the libraries stay loaded; results
bit-identical to a fresh run, tested)."""
from __future__ import annotations

import hydroleg.fmus  # noqa: F401  before numpy: keeps OpenBLAS single-threaded in the worker

import math
import os
import time
import warnings

import numpy as np

from ..archive import open_ssp
from ..master import Simulation, options_for
from ..reader import read_ssd
from .design import METRICS

_CACHE: dict = {}     # (archive path, its mtime) -> (open_ssp context, Simulation)


def _simulation(path: str):
    """The cached Simulation of ``path`` and whether it was made now (the first case)."""
    key = (os.path.abspath(path), os.stat(path).st_mtime_ns)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit[1], False
    ctx = open_ssp(path)
    folder = ctx.__enter__()
    try:
        sim = Simulation(read_ssd(folder))
    except BaseException:
        ctx.__exit__(None, None, None)
        raise
    _CACHE[key] = (ctx, sim)
    return sim, True


def _series(result, name: str) -> np.ndarray:
    """A connector's samples; 'A-B' (two connectors): their difference, e.g. a tracking error."""
    if name in result:
        return np.asarray(result[name], dtype=float)
    a, sep, b = name.partition("-")
    if sep and a in result and b in result:
        return np.asarray(result[a], dtype=float) - np.asarray(result[b], dtype=float)
    raise KeyError(f"--output {name}: no such connector in the results (one of {', '.join(result.columns)})")


def metrics(result, outputs: list[str], window: float | None = None) -> dict:
    """Per output: final, min, max, mean and rms of its recorded samples (of the last
    ``window`` seconds only, if given; final is the last row either way)."""
    out = {}
    keep = None if window is None else np.asarray(result.time) >= result.time[-1] - window - 1e-12
    for name in outputs:
        y = _series(result, name)
        if keep is not None:
            y = y[keep]
        vals = (y[-1], np.min(y), np.max(y), np.mean(y), math.sqrt(float(np.mean(y * y))))
        out.update({f"{name}.{m}": float(v) for m, v in zip(METRICS, vals)})
    return out


def run_case(path: str, params: dict, stop: float, step: float, master: str, outputs: list[str],
             options: dict | None = None, window: float | None = None) -> dict:
    """One case: {'status': 'ok'|'failed', 'error', 'metrics', 'wall_s', 'first', 'pid', 'trust'
    (the energy / plausibility warnings of its run, docs/energy.md)}.
    A failure (a CosimError: fmi2Error, a non-finite output; a bad parameter; a missing
    output) is the row's status and message (as `hydroleg simulate` prints it), not an
    exception."""
    t0 = time.perf_counter()
    first = False
    row = {"status": "ok", "error": "", "metrics": {}, "pid": os.getpid()}
    try:
        sim, first = _simulation(path)
        sim.set_parameters(params)
        t_start = sim.system.default_experiment.get("startTime", 0.0)   # as simulate_ssp
        with warnings.catch_warnings(record=True) as caught:   # the trust checks: counted, not printed
            warnings.filterwarnings("always", message="(energy residual|plausibility)")
            result = sim.run(stop, step, master=master, start_time=t_start, keep=True,
                             **options_for(master, options or {}))
        row["trust"] = [str(w.message) for w in caught
                        if str(w.message).startswith(("energy residual", "plausibility"))]
        for w in caught:   # any other warning as it would have been
            if not str(w.message).startswith(("energy residual", "plausibility")):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        row["metrics"] = metrics(result, outputs, window)
    except Exception as e:    # noqa: BLE001  recorded, the sweep goes on
        row.update(status="failed", error=e.args[0] if isinstance(e, KeyError) and e.args else str(e))
    row.update(wall_s=time.perf_counter() - t0, first=first)
    return row
