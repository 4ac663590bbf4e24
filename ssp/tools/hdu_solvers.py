"""The VariableLoadHDU core under its two integrator schemes (components/common/README.md).

    python -m hydroleg.ssp.tools.hdu_solvers [--systems hdu-step,...] [--stop 3]

For each HDU system: its co-simulation (default master, 1 ms) records the valve command
`hdu.u`; that sequence is replayed through the C core (no FMI) under
  - the explicit Bogacki-Shampine 3(2) scheme (solver_stiff = false, h_max 50 us),
  - the Rosenbrock-W scheme ROS34PW2 (solver_stiff = true, h_max 1 ms: the defaults),
and each against the explicit scheme at rtol 1e-10, h_max 5 us.  Prints sub-steps per
communication step, microseconds per step (hl_step_series, best of 3, one process) and
the NRMSE of F_out and x_piston over their range.
"""
from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from hydroleg.fmus.ccompile import load_core

from ..archive import open_ssp
from ..master import Simulation
from ..packing import ssp_path
from ..reader import read_ssd

H = 1e-3
SCHEMES = (("BS23, rtol 1e-6, h_max 50 us", {"solver_stiff": False, "solver_h_max": 5e-5}),
           ("ROS34PW2, rtol 1e-6, h_max 1 ms", {"solver_stiff": True, "solver_h_max": 1e-3}))
TIGHT = {"solver_stiff": False, "solver_rtol": 1e-10, "solver_h_max": 5e-6}


def recorded(system: str, stop: float) -> tuple[dict, np.ndarray]:
    """The HDU's parameters in ``system`` and the valve command its co-simulation recorded."""
    with warnings.catch_warnings(), open_ssp(ssp_path(system)) as folder:
        warnings.simplefilter("ignore", RuntimeWarning)
        sim = Simulation(read_ssd(folder))
        r = sim.run(stop, H)
        params = dict(sim.parameter_values["hdu"])
    return params, np.ascontiguousarray(r["hdu.u"][1:].reshape(-1, 1))


def replay(params: dict, u: np.ndarray, settings: dict) -> tuple[np.ndarray, float, dict]:
    """Outputs per step, seconds per step (best of 3) and the output indices."""
    p = {**params, **settings}
    core, table = load_core("VariableLoadHDU", p)
    idx = {v.name: v.index for v in table.outputs}
    Y = np.empty((len(u), core.ny))
    for k in range(len(u)):
        core.u[0] = u[k, 0]
        if core.step(k * H, H) > 1:
            raise RuntimeError(core.last_error())
        Y[k] = core.y[:]
    best = np.inf
    for _ in range(3):
        core.create()
        t0 = time.perf_counter()
        if core.step_series(0.0, H, u) > 1:
            raise RuntimeError(core.last_error())
        best = min(best, time.perf_counter() - t0)
    return Y, best / len(u), idx


def nrmse_pct(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - ref) ** 2)) / (np.ptp(ref) or 1.0) * 100.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--systems", default="hdu-step,hdu-compensation,hdu-variable-load")
    ap.add_argument("--stop", type=float, default=3.0)
    a = ap.parse_args(argv)
    print("| system | scheme | sub-steps per ms | us per step | F_out NRMSE | x_piston NRMSE |")
    print("|---|---|---|---|---|---|")
    for system in a.systems.split(","):
        params, u = recorded(system, a.stop)
        ref, _, idx = replay(params, u, TIGHT)
        for label, settings in SCHEMES:
            Y, s, _ = replay(params, u, settings)
            print(f"| {system} | {label} | {Y[-1, idx['solver_steps']] / len(u):.2f} | {s * 1e6:.2f} | "
                  f"{nrmse_pct(Y[:, idx['F_out']], ref[:, idx['F_out']]):.1e} % | "
                  f"{nrmse_pct(Y[:, idx['x_piston']], ref[:, idx['x_piston']]):.1e} % |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
