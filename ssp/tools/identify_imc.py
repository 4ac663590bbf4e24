"""Least-squares identification of the IMC's plant model M(s) = K / (tau s + 1) (paper 000, sec. 3.2).

    python ssp/tools/identify_imc.py data.csv --u COLUMN --y COLUMN [--out set.ssv]

Fits the first-order ARX model sampled at the data's step Ts,

    y_{k+1} = a y_k + b u_k + c        (c absorbs a constant force offset)

by linear least squares (numpy.linalg.lstsq), and converts it to continuous
time exactly (ZOH): tau = -Ts / ln a, K = b / (1 - a).  Also reports the fit
error (RMS of the one-step residual over the RMS of y - mean(y)) and the
simulation fit (the model run open loop on u, NRMSE against y), and writes
an SSP parameter set with K_m and tau_m for the IMC / ImprovedIMC FMUs.

The data are produced by our own simulation of the compensated plant
(`hydroleg identify`, see ssp/experiments/imc.py) or by anything else that
writes a CSV with a time column.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np


def fit_first_order(u, y, Ts: float) -> dict:
    """K, tau (and the offset) of y = K/(tau s + 1) u + offset from sampled data, by least squares."""
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1 or len(u) < 10:
        raise ValueError("u and y must be 1-D arrays of the same length (at least 10 samples)")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise ValueError("u and y must be finite")
    X = np.column_stack([y[:-1], u[:-1], np.ones(len(u) - 1)])
    theta, *_ = np.linalg.lstsq(X, y[1:], rcond=None)
    a, b, c = (float(v) for v in theta)
    if not (0.0 < a < 1.0):
        raise ValueError(f"identified pole a = {a!r} is not that of a stable first-order lag (0 < a < 1)")
    K = b / (1.0 - a)
    tau = -Ts / math.log(a)
    offset = c / (1.0 - a)
    resid = y[1:] - X @ theta
    # the model alone (open loop) on the same input, from the first sample
    ym = np.empty_like(y)
    ym[0] = y[0]
    for k in range(len(y) - 1):
        ym[k + 1] = a * ym[k] + b * u[k] + c
    span = np.ptp(y) or 1.0
    return {"K": K, "tau": tau, "offset": offset, "a": a, "b": b, "c": c, "Ts": Ts,
            "one_step_fit_pct": float(np.sqrt(np.mean(resid ** 2)) / (np.std(y) or 1.0) * 100),
            "simulation_nrmse_pct": float(np.sqrt(np.mean((ym - y) ** 2)) / span * 100)}


def fit_integrator(u, y, Ts: float, delay: int = 0) -> dict:
    """The limit tau -> inf of the first-order model: y_{k+1} - y_k = b u_{k-delay} + c, least squares.

    Returns Ki = b / Ts [unit of y per unit of u per second] and, for the IMC's first-order
    model, K_m = Ki tau_m for a chosen large tau_m (see as_first_order)."""
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1 or len(u) < 10 + delay:
        raise ValueError("u and y must be 1-D arrays of the same length (at least 10 samples)")
    uu, yy = u[:len(u) - delay - 1], y[delay:]
    dy = np.diff(yy)
    X = np.column_stack([uu, np.ones(len(uu))])
    (b, c), *_ = np.linalg.lstsq(X, dy, rcond=None)
    resid = dy - X @ np.array([b, c])
    return {"Ki": float(b / Ts), "c": float(c), "Ts": Ts, "delay": delay,
            "one_step_fit_pct": float(np.sqrt(np.mean(resid ** 2)) / (np.std(dy) or 1.0) * 100)}


def as_first_order(fit: dict, tau: float = 10.0) -> dict:
    """An integrator fit as the IMC's first-order model with a long time constant tau."""
    return {"K": fit["Ki"] * tau, "tau": tau, "simulation_nrmse_pct": math.nan, **fit}


def parameter_set(fit: dict, name: str = "identified") -> str:
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<!-- IMC plant model identified by ssp/tools/identify_imc.py: K = {fit["K"]!r} N/V, '
            f'tau = {fit["tau"]!r} s, simulation NRMSE {fit["simulation_nrmse_pct"]:.3g} % -->\n'
            '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
            f'version="1.0" name="{name}">\n  <ssv:Parameters>\n'
            f'    <ssv:Parameter name="K_m"><ssv:Real value="{fit["K"]!r}"/></ssv:Parameter>\n'
            f'    <ssv:Parameter name="tau_m"><ssv:Real value="{fit["tau"]!r}"/></ssv:Parameter>\n'
            '  </ssv:Parameters>\n</ssv:ParameterSet>\n')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="identify.py", description=__doc__.splitlines()[0])
    ap.add_argument("csv")
    ap.add_argument("--u", required=True, help="input column (valve flow command, V)")
    ap.add_argument("--y", required=True, help="output column (force, N)")
    ap.add_argument("--out", help="write the K_m / tau_m parameter set here")
    a = ap.parse_args(argv)
    data = np.genfromtxt(a.csv, delimiter=",", names=True)
    t = data["time"]
    Ts = float(np.median(np.diff(t)))
    fit = fit_first_order(data[a.u.replace(".", "")] if a.u not in data.dtype.names else data[a.u],
                          data[a.y.replace(".", "")] if a.y not in data.dtype.names else data[a.y], Ts)
    for k, v in fit.items():
        print(f"{k:22s} {v:.6g}")
    if a.out:
        Path(a.out).write_text(parameter_set(fit))
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
