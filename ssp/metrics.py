"""The study metrics of control work, the one implementation the experiments (the papers'
figures), `hydroleg sweep --metric` and `hydroleg simulate --metric` share: a step response's
rise time, overshoot, settling time and steady-state error; the tracking error of one signal
against another; the amplitude ratio and phase lag at a frequency.  Plain numpy on sampled
signals (time ``t`` [s], values ``y``); no run, no FMU.

The command line names a metric like a signal (docs/cli.md, "Study metrics"):
    step:SIGNAL@T_STEP=REF[,band=B][,from=Y0]    -> SIGNAL.rise_time_s, .overshoot_pct,
                                                    .settling_time_s, .steady_state_error_pct
    track:SIGNAL~REFERENCE                        -> SIGNAL~REFERENCE.rms_error, .max_error
    sine:SIGNAL~REFERENCE@FREQ_HZ                 -> SIGNAL~REFERENCE.amplitude_ratio, .phase_lag_deg
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

STEP_KEYS = ("rise_time_s", "overshoot_pct", "settling_time_s", "steady_state_error_pct")
TRACK_KEYS = ("rms_error", "max_error")
SINE_KEYS = ("amplitude_ratio", "phase_lag_deg")


def crossing_time(t: np.ndarray, y: np.ndarray, level: float, start: int = 0) -> float:
    """First time y reaches ``level`` from below at or after sample ``start`` (linear
    interpolation between samples); NaN if it never does."""
    above = np.nonzero(y[start:] >= level)[0]
    if len(above) == 0:
        return math.nan
    i = start + above[0]
    if i == 0:
        return float(t[0])
    return float(t[i - 1] + (level - y[i - 1]) / (y[i] - y[i - 1]) * (t[i] - t[i - 1]))


def step_response(t, y, t_step: float, ref: float, start: float = 0.0, band: float = 0.02,
                  tail_s: float = 0.05, rise: tuple[float | None, float] = (0.1, 0.9)) -> dict:
    """A step of ``y`` from ``start`` to ``ref`` at ``t_step``, judged on the normalised response
    z = (y - start) / (ref - start): rise_time_s (z from rise[0] to rise[1], linearly
    interpolated; rise[0] None: from t_step), overshoot_pct (max z - 1, at least 0, in % of the step), settling_time_s
    (from t_step until z stays within 1 +- band; inf if it is outside at the end),
    steady_state_error_pct (mean z over the last tail_s, minus 1, in % of the step)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if ref == start:
        raise ValueError("step_response: the step's final value equals its start")
    z = (y - start) / (ref - start)
    i0 = int(np.searchsorted(t, t_step - 1e-12))
    t_lo = t_step if rise[0] is None else crossing_time(t, z, rise[0], i0)
    t_hi = crossing_time(t, z, rise[1], i0)
    outside = np.nonzero(np.abs(z[i0:] - 1.0) > band)[0]
    if len(outside) == 0:
        settle = 0.0
    elif i0 + outside[-1] + 1 < len(t):
        settle = float(t[i0 + outside[-1] + 1] - t_step)
    else:
        settle = math.inf
    tail = z[t >= t[-1] - tail_s]
    return {"rise_time_s": t_hi - t_lo, "overshoot_pct": max(0.0, float(np.max(z[i0:])) - 1.0) * 100.0,
            "settling_time_s": settle, "steady_state_error_pct": (float(np.mean(tail)) - 1.0) * 100.0}


def tracking(y, y_ref) -> dict:
    """rms_error and max_error (largest |y - y_ref|) of y against y_ref, sample by sample."""
    e = np.asarray(y, float) - np.asarray(y_ref, float)
    return {"rms_error": float(np.sqrt(np.mean(e * e))), "max_error": float(np.max(np.abs(e)))}


def sine_fit(t, y, f: float) -> tuple[float, float]:
    """Amplitude and phase [rad] of the f-component of y: y ~ a sin(w t) + b cos(w t) + c by
    least squares, amplitude hypot(a, b), phase atan2(b, a)."""
    w = 2 * math.pi * f
    t = np.asarray(t, float)
    A = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(A, np.asarray(y, float), rcond=None)
    return float(math.hypot(a, b)), float(math.atan2(b, a))


def sine_response(t, y, y_ref, f: float) -> dict:
    """amplitude_ratio (|Y| / |R|) and phase_lag_deg (R's phase minus Y's, in (-180, 180]: positive
    when y lags) of the f-components of y and of its reference y_ref (sine_fit)."""
    ay, py = sine_fit(t, y, f)
    ar, pr = sine_fit(t, y_ref, f)
    lag = (math.degrees(pr - py) + 180.0) % 360.0 - 180.0
    return {"amplitude_ratio": ay / ar if ar else math.nan, "phase_lag_deg": lag}


# ---------------------------------------------------------------------- named metrics
@dataclass(frozen=True)
class Metric:
    """A metric named on the command line (the module docstring): ``kind`` step / track / sine,
    its ``signal``, a ``reference`` signal (track, sine), and its numbers."""
    kind: str
    signal: str
    reference: str | None = None
    t_step: float | None = None
    ref: float | None = None
    start: float = 0.0
    band: float = 0.02
    freq: float | None = None

    @property
    def prefix(self) -> str:
        return self.signal if self.reference is None else f"{self.signal}~{self.reference}"

    @property
    def keys(self) -> list[str]:
        names = {"step": STEP_KEYS, "track": TRACK_KEYS, "sine": SINE_KEYS}[self.kind]
        return [f"{self.prefix}.{k}" for k in names]

    @property
    def signals(self) -> list[str]:
        return [self.signal] + ([self.reference] if self.reference else [])

    def compute(self, t, series) -> dict:
        """The metric's values ({key: value}) from ``series(name)`` -> samples at times t."""
        y = series(self.signal)
        if self.kind == "step":
            v = step_response(t, y, self.t_step, self.ref, self.start, self.band)
        elif self.kind == "track":
            v = tracking(y, series(self.reference))
        else:
            v = sine_response(t, y, series(self.reference), self.freq)
        return {f"{self.prefix}.{k}": float(x) for k, x in v.items()}


_SPEC = re.compile(r"^(step|track|sine):([^~@,]+)(?:~([^@,]+))?(?:@([^=,]+))?(?:=([^,]+))?((?:,\w+=[^,]+)*)$")


def parse(text: str) -> Metric:
    """A metric from its command-line name; ValueError saying the forms for a bad one."""
    forms = "step:SIGNAL@T_STEP=REF[,band=B][,from=Y0], track:SIGNAL~REFERENCE or sine:SIGNAL~REFERENCE@FREQ_HZ"
    m = _SPEC.match(text.strip())
    if not m:
        raise ValueError(f"metric {text!r}: expected {forms}")
    kind, signal, reference, at, value, extra = m.groups()
    opts = dict(kv.split("=", 1) for kv in extra.split(",")[1:]) if extra else {}
    try:
        if kind == "step" and at is not None and value is not None and reference is None \
                and set(opts) <= {"band", "from"}:
            return Metric(kind, signal, None, float(at), float(value), float(opts.get("from", 0.0)),
                          float(opts.get("band", 0.02)))
        if kind == "track" and reference and at is None and value is None and not opts:
            return Metric(kind, signal, reference)
        if kind == "sine" and reference and at is not None and value is None and not opts:
            return Metric(kind, signal, reference, freq=float(at))
    except ValueError:
        pass
    raise ValueError(f"metric {text!r}: expected {forms}")


def is_metric(name: str) -> bool:
    """Whether an --output name is a metric (step:..., track:..., sine:...) rather than a signal."""
    return name.split(":", 1)[0] in ("step", "track", "sine") and ":" in name


def signals_of(outputs) -> list[str]:
    """The signals a list of --output names reads: the signals themselves and each metric's."""
    out = []
    for o in outputs:
        out += parse(o).signals if is_metric(o) else [o]
    return list(dict.fromkeys(out))


def units_of(name: str, unit) -> str:
    """The unit of a metric key or signal column ('hdu.F_out.rise_time_s' -> 's'; ``unit(signal)``
    gives a signal's; a ratio or percentage as such)."""
    base, _, key = name.rpartition(".")
    if key.endswith("_s"):
        return "s"
    if key.endswith("_pct"):
        return "%"
    if key.endswith("_deg"):
        return "deg"
    if key == "amplitude_ratio":
        return "1"
    signal = base.split("~", 1)[0] if key in ("rms_error", "max_error", "final", "min", "max", "mean", "rms") else name
    return unit(signal) or ""
