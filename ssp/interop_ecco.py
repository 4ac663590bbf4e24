"""OSP libcosim's ECCO (``ecco_algorithm``, Sadjina et al.) on one of our SSP archives,
for the comparison with our ECCO mode (ssp/masters/ecco.py, docs/masters.md "ecco").

libcosimpy builds an ECCO execution only from an empty one
(``CosimExecution.from_algorithm``), so the archive's components, parameter values
(ssp/reader.py, with ``overrides``), Real connections and power bonds
(org.hydroleg.power-bonds, the ones outside a TLM line: ``add_power_bond`` with each side's
output and input) are added one by one.  Run it in its own process (as ssp/interop.py:
`python -m hydroleg.ssp.interop_ecco ARCHIVE --stop T --step H --out CSV`), best on the
native FMUs (no Python slave in libcosim's process).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .archive import extract_archive
from .masters import energy
from .masters.step_control import ECCO_FIRST
from .reader import component_path, read_ssd
from .recorder import Result, write_csv


def _add_slaves(ex, system, overrides: dict):
    from libcosimpy.CosimSlave import CosimLocalSlave
    idx, refs = {}, {}
    for comp in system.components:
        slave = CosimLocalSlave(fmu_path=str(component_path(system, comp)), instance_name=comp.name)
        idx[comp.name] = ex.add_local_slave(slave)
        refs[comp.name] = {(v.name.decode() if isinstance(v.name, bytes) else v.name): (v.reference, v.type)
                           for v in ex.slave_variables(idx[comp.name])}
    for comp in system.components:
        values = {**comp.parameter_values, **overrides.get(comp.name, {})}
        for name, value in values.items():
            vr, vtype = refs[comp.name][name]
            if vtype == 3:        # CosimVariableType.BOOLEAN
                ex.boolean_initial_value(idx[comp.name], vr, bool(value))
            elif vtype == 1:
                ex.integer_initial_value(idx[comp.name], vr, int(value))
            else:
                ex.real_initial_value(idx[comp.name], vr, float(value))
    return idx, refs


def _connect(ex, algo, system, idx, refs, parameters) -> list[str]:
    for c in system.connections:
        vr_a, t_a = refs[c.start_element][c.start_connector]
        vr_b, _ = refs[c.end_element][c.end_connector]
        if t_a == 0:
            ex.connect_real_variables(idx[c.start_element], vr_a, idx[c.end_element], vr_b)
        elif t_a == 3:
            ex.connect_boolean_variables(idx[c.start_element], vr_a, idx[c.end_element], vr_b)
        else:
            ex.connect_integer_variables(idx[c.start_element], vr_a, idx[c.end_element], vr_b)
    kinds = {(c.name, k.name): k.kind for c in system.components for k in c.connectors}
    bonds = []
    for b in system.power_bonds:
        if energy.line_params(system, b, parameters) is not None:
            continue
        sides = []
        for s in (b.a, b.b):
            out, inp = (s.effort, s.flow) if kinds[(s.element, s.effort)] == "output" else (s.flow, s.effort)
            sides += [idx[s.element], refs[s.element][out][0], refs[s.element][inp][0]]
        if algo.add_power_bond(*sides) != 0:
            raise RuntimeError(f"libcosim: cosim_ecco_add_power_bond failed for bond {b.name!r}")
        bonds.append((b.name, sides))
    return bonds


def run_libcosim_ecco(path, stop_time: float, step_size: float, columns: list[str],
                      overrides: dict | None = None, params: dict | None = None) -> Result:
    """libcosim's ECCO on the archive; ``columns`` ('<component>.<output>') sampled at every
    step libcosim takes.  ``params``: EccoParams fields (default: libcosimpy's, with
    max_step_size = step_size and the first step our ECCO mode takes, step_size x ECCO_FIRST)."""
    from libcosimpy.CosimAlgorithm import CosimAlgorithm, EccoParams
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.WARNING)
    p = EccoParams()
    for k, v in {"step_size": step_size * ECCO_FIRST, "max_step_size": step_size, **(params or {})}.items():
        setattr(p, k, v)
    with tempfile.TemporaryDirectory(prefix="hydroleg_ecco_") as td:
        (Path(td) / "ssp").mkdir()
        system = read_ssd(extract_archive(path, Path(td) / "ssp"))
        algo = CosimAlgorithm.create_ecco_algorithm(p)
        ex = CosimExecution.from_algorithm(algo)
        idx, refs = _add_slaves(ex, system, overrides or {})
        bonds = _connect(ex, algo, system, idx, refs, overrides)
        obs = CosimObserver.create_time_series(buffer_size=10_000_000)
        ex.add_observer(obs)
        series = [(col, idx[col.split(".")[0]], refs[col.split(".")[0]][col.split(".", 1)[1]][0]) for col in columns]
        for _, i, vr in series:
            obs.start_time_series(i, vr, CosimVariableType.REAL)
        for _, (ia, oa, na, ib, ob, nb) in bonds:   # ECCO reads them: exposed through the observer
            for i, vr in ((ia, oa), (ia, na), (ib, ob), (ib, nb)):
                obs.start_time_series(i, vr, CosimVariableType.REAL)
        bonds = [name for name, _ in bonds]
        t0 = time.perf_counter()
        if not ex.simulate_until(int(round(stop_time * 1e9))):
            raise RuntimeError(f"libcosim ECCO failed to simulate {path}: {_last_error()}")
        wall = time.perf_counter() - t0
        cols, t = [], None
        for _, i, vr in series:
            t_ns, steps, vals = obs.time_series_real_samples(i, vr, 1, 10_000_000)
            cols.append(np.asarray(vals, float))
            t = np.asarray(t_ns, float) / 1e9 if t is None else t
        return Result(time=t, columns=[s[0] for s in series], data=np.column_stack(cols), wall_time_s=wall,
                      meta={"bonds": bonds, "steps": int(len(t) - 1)})


def _last_error() -> str:
    try:
        from libcosimpy._internal import get_last_error_message
        return str(get_last_error_message())
    except Exception:   # noqa: BLE001
        return "(no message)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hydroleg.ssp.interop_ecco")
    ap.add_argument("system")
    ap.add_argument("--stop", type=float, required=True)
    ap.add_argument("--step", type=float, required=True, help="the largest step (EccoParams.max_step_size)")
    ap.add_argument("--columns", required=True, help="comma-separated <component>.<output>")
    ap.add_argument("--overrides", default="{}", help="JSON {component: {parameter: value}}")
    ap.add_argument("--params", default="{}", help="JSON of EccoParams fields")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    r = run_libcosim_ecco(a.system, a.stop, a.step, a.columns.split(","), json.loads(a.overrides),
                          json.loads(a.params))
    write_csv(a.out, r.time, r.columns, r.data)
    print(json.dumps({"rows": len(r.time), "steps": r.meta["steps"], "bonds": r.meta["bonds"],
                      "wall_time_s": r.wall_time_s}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
