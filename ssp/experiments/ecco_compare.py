"""Our ECCO mode (ssp/masters/ecco.py) against OSP libcosim's ECCO (libcosimpy, run by
ssp/interop_ecco.py in its own process on the native FMUs), for cosim-accuracy, on two systems
(CASES): leg-position (1 s, largest step 1 ms, the transmission lines with the fixed delay
T_line = STEP and the impedances of that step, leg_accuracy.tlm_overrides; its rod bonds) and
hdu-step-split (0.3 s, largest step 1 ms; the HDU split at its bonds: port A, port B, rod).
Accuracy: NRMSE of the worse output against the monolithic reference at its 1 ms samples (the
co-simulations interpolated linearly); number of steps and wall time (the master's loop /
libcosim's simulate_until; in the notes).

Ours runs twice (its defaults rtol 1e-2, atol 1e-6 J; libcosimpy's default tolerances, rel / abs
1e-4), libcosim twice: with libcosimpy's EccoParams defaults (rel / abs tolerance 1e-4, first
step STEP / 10, as ssp/interop_ecco.py sets it) and with our mode's settings (rel 1e-2, abs
1e-6 J, our smallest step, change of the step per step 0.2 .. 1.5, first step STEP x
ECCO_FIRST = STEP / 10 as ours).  Checked: with our settings
ours is at least as accurate as libcosim's in no more steps (the issue's "at least as accurate
at the same number of steps"), on each system; and ours at libcosim's default tolerances
against libcosim at its defaults in no more steps and at least as accurate at equal work (the
NRMSE ratio times the steps ratio: with the steady start, issue 25, ours there is 1.14 times
libcosim's NRMSE on the leg in 0.44 of its steps, ratio 0.50)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .. import packing
from ..archive import open_ssp
from ..master import Simulation
from ..masters.step_control import ECCO_FIRST
from ..reader import read_ssd
from ..recorder import read_csv
from . import common
from .leg_accuracy import tlm_overrides

STEP = 1e-3
LINES = ("valve_hip", "valve_knee", "cyl_hip", "cyl_knee")


def _leg_overrides() -> dict:
    return {**tlm_overrides(STEP), **{f"{c}.T_line": STEP for c in LINES}}


@dataclass(frozen=True)
class Case:
    key: str                           # metric prefix: <key>_ecco_...
    system: str
    stop: float                        # s
    outputs: tuple                     # compared connectors
    overrides: Callable[[], dict]
    min_step: float                    # libcosim's smallest step with our settings: hdu, ours by default
                                       # (1e-3 step_size); leg, T_line / 32, the smallest ours allows
    label: str


CASES = (
    Case("leg", "leg-position", 1.0, ("leg.q_hip", "leg.q_knee"), _leg_overrides, STEP / 32,
         "leg-position (1 s, largest step 1 ms, T_line 1 ms), worse joint"),
    Case("hdu", "hdu-step-split", 0.3, ("load.F_out",), dict, STEP * 1e-3,
         "hdu-step-split (0.3 s, largest step 1 ms), output force"),
)
STOP = sum(c.stop for c in CASES)   # simulated per comparison run
# libcosimpy's EccoParams defaults: tolerances rel / abs 1e-4; also min_step_size 1e-4 s and the
# change of the step per step clamped to [0.01, 0.2], so that its step only shrinks, to 0.1 ms
LIBCOSIM_TOLERANCES = {"rtol": 1e-4, "atol": 1e-4}


def our_settings(case: Case) -> dict:
    """libcosim's EccoParams with our mode's settings (tolerances, step bounds and change, first step)."""
    return {"rel_tolerance": 1e-2, "abs_tolerance": 1e-6, "min_step_size": case.min_step,
            "min_change_rate": 0.2, "max_change_rate": 1.5, "step_size": STEP * ECCO_FIRST}


def _nrmse(case: Case, t, cols: dict, ref: dict) -> float:
    return max(common.nrmse_pct(np.interp(ref["time"], t, cols[o]), ref[o]) for o in case.outputs)


def _ours(ctx, case: Case, ref: dict, **tolerances) -> dict:
    """Our ECCO mode on the case (in ``ctx``'s FMU build) with ``tolerances``."""
    with open_ssp(ctx.ssp_path(case.system)) as folder:
        r = Simulation(read_ssd(folder), parameters=case.overrides()).run(case.stop, STEP, "ecco", **tolerances)
    return {"nrmse_pct": _nrmse(case, r.time, {o: r[o] for o in case.outputs}, ref),
            "steps": len(r.stats["step_sizes"]), "wall_s": r.loop_time_s}


def _libcosim(case: Case, ref: dict, params: dict) -> dict:
    """libcosim's ECCO in its own process (it loads the native FMUs into libcosim's process)."""
    ov: dict = {}
    for k, v in case.overrides().items():
        comp, var = k.split(".", 1)
        ov.setdefault(comp, {})[var] = v
    with tempfile.TemporaryDirectory(prefix="hydroleg_ecco_cmp_") as td:
        csv = Path(td) / "ecco.csv"
        p = subprocess.run([sys.executable, "-m", "hydroleg.ssp.interop_ecco", str(packing.ssp_path(case.system, "native")),
                            "--stop", str(case.stop), "--step", str(STEP), "--columns", ",".join(case.outputs),
                            "--overrides", json.dumps(ov), "--params", json.dumps(params), "--out", str(csv)],
                           capture_output=True, text=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
                           timeout=600)
        if p.returncode != 0:
            raise RuntimeError(f"libcosim ECCO: {p.stderr.strip().splitlines()[-1] if p.stderr.strip() else p.returncode}")
        info = json.loads(p.stdout.strip().splitlines()[-1])
        r = read_csv(csv)
        return {"nrmse_pct": _nrmse(case, r.time, {o: r[o] for o in case.outputs}, ref), "steps": info["steps"],
                "wall_s": info["wall_time_s"]}


def compare_case(ctx, case: Case, ref: dict) -> tuple[dict, dict, dict]:
    """(metrics, tolerances, notes) of one case in ``ctx`` (a common.RunContext: its FMU build);
    ``ref``: its monolithic reference.  A missing libcosimpy or a failing libcosim run is a
    note, not an error of cosim-accuracy."""
    k = case.key
    runs = {"ours": _ours(ctx, case, ref), "ours_libcosim_tolerances": _ours(ctx, case, ref, **LIBCOSIM_TOLERANCES)}
    notes = {f"{k}_ecco": f"{case.label}: our ECCO mode (rtol 1e-2, atol 1e-6 J) and libcosim's (libcosimpy "
                          f"EccoParams defaults; and our settings: rel 1e-2, abs 1e-6, smallest step "
                          f"{case.min_step * 1e6:g} us, change 0.2 .. 1.5, first step {STEP * ECCO_FIRST * 1e3:g} ms)"}
    try:
        for tag, params in (("libcosim_defaults", {}), ("libcosim", our_settings(case))):
            runs[tag] = _libcosim(case, ref, params)
    except (ImportError, RuntimeError, subprocess.TimeoutExpired, OSError) as e:
        notes[f"{k}_ecco_libcosim"] = f"not run: {e}"
    # wall times vary from run to run: notes, not metrics (the metrics repeat bit for bit)
    notes[f"{k}_ecco_wall_s"] = {tag: r.pop("wall_s") for tag, r in runs.items()}
    m = {f"{k}_ecco_{tag}_{q}": v for tag, r in runs.items() for q, v in r.items()}
    if "libcosim" not in runs:
        return m, {}, notes
    tol = {}
    # ours against libcosim with the same settings: no less accurate in no more steps; ours at
    # libcosim's default tolerances against libcosim at its defaults (0.1 ms steps in effect):
    # no more steps, and no less accurate at equal work (NRMSE x steps: a first-order coupling's
    # error is proportional to its step); the bare NRMSE ratio is reported, not checked
    for ours, theirs, checked in (("ours", "libcosim", ("nrmse", "steps")),
                                  ("ours_libcosim_tolerances", "libcosim_defaults", ("nrmse_x_steps", "steps"))):
        a, b = f"{k}_ecco_{ours}", f"{k}_ecco_{theirs}"
        ratios = {"nrmse": m[f"{a}_nrmse_pct"] / m[f"{b}_nrmse_pct"], "steps": m[f"{a}_steps"] / m[f"{b}_steps"]}
        ratios["nrmse_x_steps"] = ratios["nrmse"] * ratios["steps"]
        for q in ("nrmse", "steps", "nrmse_x_steps") if ours != "ours" else ("nrmse", "steps"):
            m[f"{a}_over_{theirs}_{q}"] = ratios[q]
            if q in checked:
                tol[f"{a}_over_{theirs}_{q}"] = (0.0, 1.0)
    return m, tol, notes


def compare(ctx, refs: dict) -> tuple[dict, dict, dict]:
    """(metrics, tolerances, notes) of every case in ``ctx`` (compare_case); ``refs``: case key
    -> its monolithic reference."""
    m, tol, notes = {}, {}, {}
    for case in CASES:
        cm, ct, cn = compare_case(ctx, case, refs[case.key])
        m.update(cm)
        tol.update(ct)
        notes.update(cn)
    return m, tol, notes
