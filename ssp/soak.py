"""`hydroleg soak`: one long run of a system, memory watched while it runs.

Records one communication point per simulated second (so the result itself stays small)
and samples the resident set size at each recorded row; prints and writes
OUT/soak.json with the RSS at 1 min and at the end of simulated time and the
peak over the run.  Not a test: it reports.
"""
from __future__ import annotations

import json
import resource
import time
from pathlib import Path

from . import packing
from .archive import open_ssp
from .master import Simulation
from .reader import read_ssd
from .recorder import Recorder


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * resource.getpagesize() / 2 ** 20


def main(out: Path, system: str = "hdu-step", minutes: float = 60.0, step: float = 1e-3) -> int:
    samples: list[tuple[float, float]] = []
    every = max(1, int(round(1.0 / step)))        # one recorded row per simulated second
    rec = Recorder(every=every, on_row=lambda t, row: samples.append((t, rss_mib())))
    t0 = time.perf_counter()
    with open_ssp(packing.ssp_path(system)) as folder:
        r = Simulation(read_ssd(folder)).run(minutes * 60.0, step, recorder=rec)
    wall = time.perf_counter() - t0

    def at(t_s):
        return next((m for t, m in samples if t >= t_s), samples[-1][1])
    res = {"system": system, "simulated_s": minutes * 60.0, "step_s": step, "wall_s": wall,
           "rss_mib_at_1min": at(60.0), "rss_mib_at_end": samples[-1][1],
           "rss_mib_peak_during_run": max(m for _, m in samples),
           "rss_growth_mib_1min_to_end": samples[-1][1] - at(60.0),
           "peak_rss_mib_process": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
           "rows_recorded": len(r.time)}
    out.mkdir(parents=True, exist_ok=True)
    (out / "soak.json").write_text(json.dumps(res, indent=2) + "\n")
    for k, v in res.items():
        print(f"{k:30s} {v:.4g}" if isinstance(v, float) else f"{k:30s} {v}")
    return 0
