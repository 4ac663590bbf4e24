"""What runs on a sweep's workers: one case, by a CaseRunner that caches the system.

Only paths, parameters, master names with their options and result rows cross process
boundaries (FMU instances cannot be pickled).  Each dask worker process has one CaseRunner,
kept on its Worker object (``worker_runner``): it extracts each archive once, keeps one
``Simulation`` per archive and reuses its FMU instances from case to case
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
from ..metrics import is_metric, parse
from .design import METRICS, REFERENCE_METRIC

class CaseRunner:
    """Runs the cases of one process: a Simulation per archive, kept with its FMU instances
    from case to case, and the count of cases run (each case's memory is reported against it)."""

    def __init__(self):
        self.cache: dict = {}   # (archive path, its mtime) -> (open_ssp context, Simulation)
        self.done = 0

    def simulation(self, path: str):
        """The cached Simulation of ``path`` and whether it was made now (the first case)."""
        key = (os.path.abspath(path), os.stat(path).st_mtime_ns)
        hit = self.cache.get(key)
        if hit is not None:
            return hit[1], False
        ctx = open_ssp(path)
        folder = ctx.__enter__()
        try:
            sim = Simulation(read_ssd(folder))
        except BaseException:
            ctx.__exit__(None, None, None)
            raise
        self.cache[key] = (ctx, sim)
        return sim, True

    def run_case(self, path: str, params: dict, stop: float, step: float, master: str, outputs: list[str],
                 options: dict | None = None, window: float | None = None, reference: dict | None = None) -> dict:
        """One case (the module's ``run_case``) with this runner's cached Simulations."""
        t0 = time.perf_counter()
        row = {"status": "ok", "error": "", "metrics": {}, "pid": os.getpid()}
        with warnings.catch_warnings(record=True) as caught:   # the master's RuntimeWarnings: into the row
            warnings.simplefilter("always")
            first = self._run_into(row, path, params, stop, step, master, outputs, options, window, reference)
        trust = [w for w in caught if str(w.message).startswith(TRUST_PREFIXES)]   # counted, not raised again
        row["trust"] = [str(w.message) for w in trust]
        row["warnings"] = list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught if w not in trust))
        self.done += 1
        row.update(wall_s=time.perf_counter() - t0, first=first, done=self.done, rss_mb=rss_mb())
        return row

    def _run_into(self, row: dict, path: str, params: dict, stop: float, step: float, master: str,
                  outputs: list[str], options: dict | None, window: float | None, reference: dict | None) -> bool:
        """Run one case into ``row`` (metrics, or status 'failed' and its error); True if it was
        the runner's first case of this archive."""
        first = False
        try:
            params = linked(params)
            step, master = float(params.pop("step", step)), params.pop("master", master)
            sim, first = self.simulation(path)
            sim.set_parameters(params)
            t_start = sim.system.default_experiment.get("startTime", 0.0)   # as simulate_ssp
            result = sim.run(stop, step, master, start_time=t_start, keep=True, **options_for(master, options or {}))
            row["metrics"] = metrics(result, outputs, window, reference)
            if result.verdict is not None and result.verdict.status != "ok":   # diverged / warning, and why
                row.update(status=result.verdict.status, error=result.verdict.message)
        except Exception as e:    # noqa: BLE001  recorded, the sweep goes on
            row.update(status="failed", error=e.args[0] if isinstance(e, KeyError) and e.args else str(e))
        return first

    def close(self) -> None:
        """Free the cached Simulations' FMU instances and their extracted archives."""
        for ctx, sim in self.cache.values():
            try:
                sim.close()
            finally:
                ctx.__exit__(None, None, None)
        self.cache.clear()


def worker_runner() -> CaseRunner:
    """The CaseRunner of this dask worker process, kept on its Worker (made by the first task);
    outside a worker, None."""
    from distributed import get_worker
    try:
        worker = get_worker()
    except ValueError:
        return None
    runner = getattr(worker, "hydroleg_cases", None)
    if runner is None:
        runner = worker.hydroleg_cases = CaseRunner()
    return runner


def _series(result, name: str) -> np.ndarray:
    """A connector's samples; 'A-B' (two connectors): their difference, e.g. a tracking error."""
    if name in result:
        return np.asarray(result[name], dtype=float)
    a, sep, b = name.partition("-")
    if sep and a in result and b in result:
        return np.asarray(result[a], dtype=float) - np.asarray(result[b], dtype=float)
    raise KeyError(f"--output {name}: no such connector in the results (one of {', '.join(result.columns)})")


def nrmse_pct(result, name: str, reference: dict) -> float:
    """RMS(output - reference) / peak-to-peak(reference) x 100 at the reference's times (the
    output interpolated linearly between its communication points where they differ)."""
    t_ref, y_ref = np.asarray(reference["time"], float), np.asarray(reference[name], float)
    t = np.asarray(result.time, float)
    if t[-1] < t_ref[-1] - 1e-9:
        raise ValueError(f"{name}: the run ended at t = {t[-1]:g} s, before its reference ({t_ref[-1]:g} s)")
    y = np.interp(t_ref, t, _series(result, name))
    return float(np.sqrt(np.mean((y - y_ref) ** 2)) / np.ptp(y_ref) * 100.0)


def metrics(result, outputs: list[str], window: float | None = None, reference: dict | None = None) -> dict:
    """Per output: a signal's final, min, max, mean and rms of its recorded samples (of the last
    ``window`` seconds only, if given; final is the last row either way) and its nrmse_pct
    against ``reference`` ({'time': t, output: y, ...}) where that has the output; a study
    metric's values (step:..., track:..., sine:..., ssp/metrics.py) over the whole run."""
    out = {}
    for name in outputs:
        if is_metric(name):
            out.update(parse(name).compute(np.asarray(result.time, float), lambda s: _series(result, s)))
        elif reference is not None and name in reference:
            out[f"{name}.{REFERENCE_METRIC}"] = nrmse_pct(result, name, reference)
    keep = None if window is None else np.asarray(result.time) >= result.time[-1] - window - 1e-12
    for name in (o for o in outputs if not is_metric(o)):
        y = _series(result, name)
        if keep is not None:
            y = y[keep]
        vals = (y[-1], np.min(y), np.max(y), np.mean(y), math.sqrt(float(np.mean(y * y))))
        out.update({f"{name}.{m}": float(v) for m, v in zip(METRICS, vals)})
    return out


TRUST_PREFIXES = ("energy residual", "plausibility")   # the trust checks' warnings (docs/energy.md)


def rss_mb() -> float:
    """This process's resident memory now [MiB] (Linux /proc; NaN elsewhere)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return math.nan


def linked(params: dict) -> dict:
    """'a.x+b.y' -> value: the same value for each of the linked names (e.g. a load's stiffness
    and the compensator's model of it)."""
    out = {}
    for key, value in params.items():
        for name in key.split("+"):
            out[name.strip()] = value
    return out


def run_cases(path: str, cases: list[tuple[int, dict]], stop: float, step: float, master: str,
              outputs: list[str], options: dict | None = None, window: float | None = None,
              reference: dict | None = None) -> list[dict]:
    """A chunk of cases (index, params) in one task, by this worker's CaseRunner: one dask task
    per case costs the scheduler about a millisecond, as much as a short case itself.  Each
    result as ``run_case``'s plus 'case'."""
    runner = worker_runner()
    own = runner is None
    runner = CaseRunner() if own else runner
    try:
        return [{"case": i, **runner.run_case(path, p, stop, step, master, outputs, options, window, reference)}
                for i, p in cases]
    finally:
        if own:
            runner.close()


def run_case(path: str, params: dict, stop: float, step: float, master: str, outputs: list[str],
             options: dict | None = None, window: float | None = None, reference: dict | None = None) -> dict:
    """One case, in a CaseRunner of its own: {'status': 'ok'|'warning'|'diverged'|'failed', 'error', 'metrics',
    'wall_s', 'first', 'pid', 'done', 'rss_mb', 'warnings', 'trust'} ('done': the cases its runner has
    run, this one included; 'warnings': the distinct warnings the case raised, e.g. the adaptive
    master's; 'trust': its energy / plausibility warnings, docs/energy.md).  ``options``: the master
    options, each case's master getting those it takes (options_for).
    A failure (a CosimError: fmi2Error, a non-finite output; a bad parameter; a missing
    output) is the row's status and message (as `hydroleg simulate` prints it), not an
    exception.  'warning' / 'diverged': the run's verdict (masters/verdict.py), its reasons in 'error'.
    Cases in a row with one cached Simulation: CaseRunner.run_case."""
    runner = CaseRunner()
    try:
        return runner.run_case(path, params, stop, step, master, outputs, options, window, reference)
    finally:
        runner.close()
