"""Running our SSP archives in the independent engines: fmpy.ssp and OSP libcosim.

- fmpy: `fmpy.ssp.simulate_ssp` applies no parameter bindings by itself; pass
  them as `parameter_set=fmpy_parameter_set(path)` (names "<component>.<var>",
  Real as float, Boolean as bool: fmpy turns the string "false" into True).
- libcosim (libcosimpy, needs Debian's libtbb12): loads the unpacked archive
  and applies its bindings itself. `run_libcosim` records every output
  connector of the SSD with a time-series observer.
  Two exit-time crashes seen here, neither in the FMUs' run: loading FMUs with
  both fmpy and libcosim in one process, and (1 run in 3 with four different
  FMUs) glibc freeing the thread-local storage of OpenBLAS's worker threads,
  which numpy started before libcosim loaded the FMUs' libraries.  So run
  libcosim in its own process (`python -m hydroleg.ssp.interop libcosim ...`) with
  OPENBLAS_NUM_THREADS=1 (no worker threads): 0 crashes in 12 runs, 4 in 12
  without it.
"""
from __future__ import annotations

import argparse
import gc
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .archive import extract_archive, open_ssp
from .reader import read_ssd
from .recorder import Result, write_csv


def fmpy_parameter_set(path):
    """The archive's parameter bindings as an fmpy ParameterSet."""
    from fmpy.ssp.ssd import Parameter, ParameterSet
    params = []
    with open_ssp(path) as folder:
        for comp in read_ssd(folder).components:
            for name, value in comp.parameter_values.items():
                kind = "Boolean" if isinstance(value, bool) else ("Integer" if isinstance(value, int) else "Real")
                params.append(Parameter(name=f"{comp.name}.{name}", type=kind, value=value))
    return ParameterSet(name="default", parameters=params)


def run_fmpy_ssp(path, stop_time: float, step_size: float) -> Result:
    """fmpy's own fixed-step Jacobi SSP runner, with the archive's bindings passed in.

    fmpy labels each row with the start time of the step whose outputs it
    holds; the result is relabelled with the end time, as ours."""
    from fmpy.ssp.simulation import simulate_ssp
    pset = fmpy_parameter_set(path)
    t_wall = time.perf_counter()
    r = simulate_ssp(str(path), stop_time=stop_time, step_size=step_size, parameter_set=pset)
    wall = time.perf_counter() - t_wall
    names = [n for n in r.dtype.names if n != "time"]
    data = np.column_stack([r[n].astype(float) for n in names])
    return Result(time=r["time"] + step_size, columns=names, data=data, wall_time_s=wall)


def run_libcosim(path, stop_time: float, step_size: float) -> Result:
    """OSP libcosim (libcosimpy) on the unpacked archive; every SSD output connector recorded."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    with tempfile.TemporaryDirectory(prefix="hydroleg_libcosim_") as td:
        (Path(td) / "ssp").mkdir()
        folder = extract_archive(path, Path(td) / "ssp")
        system = read_ssd(folder)
        ns = int(round(step_size * 1e9))
        n_steps = int(round(stop_time / step_size))
        ex = CosimExecution.from_ssp_file(ssp_path=str(folder), step_size=ns)
        obs = CosimObserver.create_time_series(buffer_size=n_steps + 10)
        ex.add_observer(obs)
        series = []
        for comp in system.components:
            idx = ex.slave_index_from_instance_name(comp.name)
            refs = {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference
                    for v in ex.slave_variables(idx)}
            for k in comp.connectors:
                if k.kind == "output" and k.type == "Real":
                    obs.start_time_series(idx, refs[k.name], CosimVariableType.REAL)
                    series.append((f"{comp.name}.{k.name}", idx, refs[k.name]))
        t_wall = time.perf_counter()
        if not ex.simulate_until(int(round(stop_time * 1e9))):
            raise RuntimeError(f"libcosim failed to simulate {path}")
        wall = time.perf_counter() - t_wall
        cols, time_s = [], None
        for name, idx, ref in series:
            t_ns, _, vals = obs.time_series_real_samples(idx, ref, 1, n_steps)
            cols.append(np.asarray(vals, float))
            time_s = np.asarray(t_ns, float) / 1e9 if time_s is None else time_s
        # free the execution (and with it our FMU instances, whose slaves live in this same
        # interpreter) now, not during interpreter shutdown: left to the end it intermittently
        # corrupted the heap at exit ("corrupted double-linked list", about 1 run in 10)
        del obs, ex
        gc.collect()
        return Result(time=time_s, columns=[s[0] for s in series], data=np.column_stack(cols), wall_time_s=wall)


def output_columns(path) -> list[str]:
    with open_ssp(path) as folder:
        return [f"{c.name}.{k.name}" for c in read_ssd(folder).components for k in c.connectors
                if k.kind == "output"]


def nrmse_by_column(other: Result, ours: Result, columns) -> dict[str, float]:
    """Per output: RMS difference / peak-to-peak of ours x 100 (ours interpolated on their times).
    Outputs only: engines label an input before or after the exchange differently."""
    out = {}
    for c in columns:
        o = np.interp(other.time, ours.time, ours[c])
        scale = np.ptp(o) or max(float(np.abs(o).max()), 1.0)
        out[c] = float(np.sqrt(np.mean((other[c] - o) ** 2)) / scale * 100)
    return out


def compare(path, stop_time: float, step_size: float) -> dict[str, dict[str, float]]:
    """Our Jacobi master vs fmpy.ssp (in this process) and libcosim (its own process)."""
    import subprocess
    from .master import simulate_ssp
    from .recorder import read_csv
    ours = simulate_ssp(str(path), stop_time, step_size, master="jacobi")
    cols = output_columns(path)
    res = {"fmpy": nrmse_by_column(run_fmpy_ssp(path, stop_time, step_size), ours, cols)}
    with tempfile.TemporaryDirectory() as td:
        csv = Path(td) / "lc.csv"
        subprocess.run([sys.executable, "-m", "hydroleg.ssp.interop", "libcosim", str(path), "--stop", str(stop_time),
                        "--step", str(step_size), "--out", str(csv)], check=True, capture_output=True)
        res["libcosim"] = nrmse_by_column(read_csv(csv), ours, cols)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hydroleg.ssp.interop")
    ap.add_argument("engine", choices=["libcosim", "fmpy", "compare"])
    ap.add_argument("system")
    ap.add_argument("--stop", type=float, required=True)
    ap.add_argument("--step", type=float, required=True)
    ap.add_argument("--out", help="CSV of the engine's outputs (libcosim, fmpy)")
    a = ap.parse_args(argv)
    if a.engine == "compare":
        for engine, err in compare(a.system, a.stop, a.step).items():
            worst = max(err, key=err.get)
            print(f"{engine:9s} vs ours (jacobi): max NRMSE {err[worst]:.3g} % ({worst}) over {len(err)} outputs")
        return 0
    if not a.out:
        ap.error("--out is required for libcosim and fmpy")
    run = run_libcosim if a.engine == "libcosim" else run_fmpy_ssp
    r = run(a.system, a.stop, a.step)
    write_csv(a.out, r.time, r.columns, r.data)
    print(f"{a.engine}: {len(r.time)} rows, {len(r.columns)} outputs -> {a.out}; wall_time_s={r.wall_time_s!r}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
