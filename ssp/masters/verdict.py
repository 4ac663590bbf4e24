"""Whether a finished run can be trusted: its status 'ok', 'warning' or 'diverged' and the
reasons (docs/energy.md, "Verdict").

- diverged: a recorded output is not finite, or it oscillates with a growing amplitude (the
  closed loop is unstable): over the last half of the run, in GROWTH_WINDOWS consecutive windows
  of a tenth of the run each, its peak-to-peak never falls by more than GROWTH_SLACK, grows by
  at least GROWTH_MIN in all (FORCED_GROWTH when the system's excitation, the outputs of its
  components without inputs, still changes in the last half: a stable response to a sine
  started from rest grows by at most 1/0.6 between the first and the last of those windows),
  the signal crosses its window mean at least CROSSINGS times in each window (it turns back: an
  accumulator such as an energy integral, or a ramp, crosses once), and the last window's
  peak-to-peak is at least GROWTH_SHARE of the output's whole range;
- warning: a component's plausibility warning (a state beyond its physically plausible bound,
  hl_core.h HL_WARN) or a power bond's energy residual above the tolerance (energy.py);
- ok: none of these.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

WINDOWS = 10           # the run cut into tenths
GROWTH_WINDOWS = 5     # the last half
GROWTH_SLACK = 0.005   # a window's peak-to-peak may fall by this fraction of the one before
GROWTH_MIN = 0.05      # and must grow by this fraction over the last half (constant excitation)
FORCED_GROWTH = 1.0    # or by this fraction (2x) while the excitation changes
GROWTH_SHARE = 0.1     # of the output's whole range, in the last window
CROSSINGS = 2          # mean crossings per window: it turns back (an accumulator or a ramp crosses once)


@dataclass(frozen=True)
class Verdict:
    status: str                       # "ok" | "warning" | "diverged"
    reasons: list = field(default_factory=list)

    @property
    def message(self) -> str:
        return "; ".join(self.reasons)


def growing_oscillation(y: np.ndarray, growth: float = GROWTH_MIN) -> str:
    """The reason ``y`` is a growing oscillation by at least ``growth`` (see the module), or ''."""
    y = np.asarray(y, dtype=float)
    if len(y) < WINDOWS * 8:
        return ""
    parts = np.array_split(y, WINDOWS)[-GROWTH_WINDOWS:]
    ptp = np.array([np.ptp(p) for p in parts])
    whole = float(np.ptp(y))
    if whole <= 0 or ptp[-1] < GROWTH_SHARE * whole or ptp[0] <= 0:
        return ""
    if np.any(ptp[1:] < ptp[:-1] * (1 - GROWTH_SLACK)) or ptp[-1] < ptp[0] * (1 + growth):
        return ""
    if any(np.count_nonzero(np.diff(np.signbit(p - p.mean()))) < CROSSINGS for p in parts):
        return ""
    return f"oscillates with a growing amplitude (peak-to-peak {ptp[0]:.4g} -> {ptp[-1]:.4g} over the last half)"


def _changing(result, sources) -> bool:
    """Whether any excitation signal changes over the last half of the run."""
    half = len(result.time) // 2
    for name in sources:
        y = np.asarray(result[name][half:], dtype=float)
        if len(y) and np.ptp(y) > 1e-12 * max(1.0, float(np.max(np.abs(y)))):
            return True
    return False


def assess(result, outputs, sources=()) -> Verdict:
    """The verdict of ``result`` (recorder.Result with its energy and plausibility filled in);
    ``outputs``: the recorded columns that are the components' outputs; ``sources``: those of
    the components without inputs (the excitation)."""
    growth = FORCED_GROWTH if _changing(result, sources) else GROWTH_MIN
    diverged = []
    for name in outputs:
        y = result[name]
        if not np.all(np.isfinite(y)):
            diverged.append(f"{name} is not finite")
            continue
        why = growing_oscillation(y, growth)
        if why:
            diverged.append(f"{name} {why}")
    if diverged:
        return Verdict("diverged", diverged[:3] + ([f"and {len(diverged) - 3} more outputs"] if len(diverged) > 3 else []))
    warned = [f"plausibility: component '{p['component']}': {p['message']}" for p in result.plausibility]
    above = (result.energy or {}).get("above_tolerance") or []
    if above:
        warned.append(f"energy residual above tolerance on the power bond(s) {', '.join(map(str, above))}")
    return Verdict("warning", warned) if warned else Verdict("ok")
