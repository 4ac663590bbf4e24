"""Our ECCO mode (ssp/masters/ecco.py) against OSP libcosim's ECCO (libcosimpy, run by
ssp/interop_ecco.py in its own process on the native FMUs), for cosim-accuracy: leg-position,
STOP s, largest step STEP, the transmission lines with the fixed delay T_line = STEP and the
impedances of that step (leg_accuracy.tlm_overrides), joint-angle NRMSE of the worse joint
against the monolithic reference at its 1 ms samples (the co-simulations interpolated
linearly), number of steps and wall time (the master's loop / libcosim's simulate_until; in the notes).

libcosim runs twice: with libcosimpy's EccoParams defaults (rel / abs tolerance 1e-4) and with
our mode's tolerances (rel 1e-2, abs 1e-6 J, smallest step STEP / 32, change of the step per
step 0.2 .. 1.5).  Checked: at our tolerances ours is at least as accurate as libcosim's in no
more steps (the issue's "at least as accurate at the same number of steps")."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from .. import packing
from ..archive import open_ssp
from ..master import Simulation
from ..reader import read_ssd
from ..recorder import read_csv
from . import common
from .leg_accuracy import tlm_overrides

SYSTEM, STOP, STEP = "leg-position", 1.0, 1e-3
OUTPUTS = ("leg.q_hip", "leg.q_knee")
LINES = ("valve_hip", "valve_knee", "cyl_hip", "cyl_knee")
OUR_TOLERANCES = {"rel_tolerance": 1e-2, "abs_tolerance": 1e-6, "min_step_size": STEP / 32,
                  "min_change_rate": 0.2, "max_change_rate": 1.5}


def _overrides() -> dict:
    return {**tlm_overrides(STEP), **{f"{c}.T_line": STEP for c in LINES}}


def _nrmse(t, cols: dict, ref: dict) -> float:
    return max(common.nrmse_pct(np.interp(ref["time"], t, cols[o]), ref[o]) for o in OUTPUTS)


def _ours(ref: dict) -> dict:
    with open_ssp(packing.ssp_path(SYSTEM, common.FMU_BUILD["build"])) as folder:
        r = Simulation(read_ssd(folder), parameters=_overrides()).run(STOP, STEP, master="ecco")
    return {"nrmse_pct": _nrmse(r.time, {o: r[o] for o in OUTPUTS}, ref),
            "steps": len(r.stats["step_sizes"]), "wall_s": r.loop_time_s}


def _libcosim(ref: dict, params: dict) -> dict:
    """libcosim's ECCO in its own process (it loads the native FMUs into libcosim's process)."""
    ov: dict = {}
    for k, v in _overrides().items():
        comp, var = k.split(".", 1)
        ov.setdefault(comp, {})[var] = v
    with tempfile.TemporaryDirectory(prefix="hydroleg_ecco_cmp_") as td:
        csv = Path(td) / "ecco.csv"
        p = subprocess.run([sys.executable, "-m", "hydroleg.ssp.interop_ecco", str(packing.ssp_path(SYSTEM, "native")),
                            "--stop", str(STOP), "--step", str(STEP), "--columns", ",".join(OUTPUTS),
                            "--overrides", json.dumps(ov), "--params", json.dumps(params), "--out", str(csv)],
                           capture_output=True, text=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
                           timeout=600)
        if p.returncode != 0:
            raise RuntimeError(f"libcosim ECCO: {p.stderr.strip().splitlines()[-1] if p.stderr.strip() else p.returncode}")
        info = json.loads(p.stdout.strip().splitlines()[-1])
        r = read_csv(csv)
        return {"nrmse_pct": _nrmse(r.time, {o: r[o] for o in OUTPUTS}, ref), "steps": info["steps"],
                "wall_s": info["wall_time_s"]}


def compare(ref: dict) -> tuple[dict, dict, dict]:
    """(metrics, tolerances, notes); ``ref``: leg-position's monolithic reference (1 s).  A
    missing libcosimpy or a failing libcosim run is a note, not an error of cosim-accuracy."""
    runs = {"ours": _ours(ref)}
    notes = {"ecco": f"{SYSTEM}, {STOP:g} s, largest step {STEP * 1e3:g} ms, T_line = {STEP * 1e3:g} ms: our ECCO "
                     "mode (rtol 1e-2, atol 1e-6 J) and libcosim's (libcosimpy EccoParams defaults; and our "
                     "tolerances: rel 1e-2, abs 1e-6, smallest step 31.25 us, change 0.2 .. 1.5); worse joint's NRMSE"}
    try:
        for tag, params in (("libcosim_defaults", {}), ("libcosim", OUR_TOLERANCES)):
            runs[tag] = _libcosim(ref, params)
    except (ImportError, RuntimeError, subprocess.TimeoutExpired, OSError) as e:
        notes["ecco_libcosim"] = f"not run: {e}"
    # wall times vary from run to run: notes, not metrics (the metrics repeat bit for bit)
    notes["ecco_wall_s"] = {tag: r.pop("wall_s") for tag, r in runs.items()}
    m = {f"leg_ecco_{tag}_{k}": v for tag, r in runs.items() for k, v in r.items()}
    if "libcosim" not in runs:
        return m, {}, notes
    m["leg_ecco_ours_over_libcosim_nrmse"] = m["leg_ecco_ours_nrmse_pct"] / m["leg_ecco_libcosim_nrmse_pct"]
    m["leg_ecco_ours_over_libcosim_steps"] = m["leg_ecco_ours_steps"] / m["leg_ecco_libcosim_steps"]
    tol = {"leg_ecco_ours_over_libcosim_nrmse": (0.0, 1.0), "leg_ecco_ours_over_libcosim_steps": (0.0, 1.0)}
    return m, tol, notes
