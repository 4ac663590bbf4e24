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
  oscillation (each window less its straight-line fit: a trend such as a falling body's is
  not an oscillation) is at least GROWTH_SHARE of the output's largest magnitude;
- diverged too: a power bond's energy residual above ENERGY_DIVERGED of the energy it transfers
  (ten times the default tolerance: the coupling creates or destroys that much, the result is
  the coupling's, not the physics');
- warning: such a growth at the period of two communication steps (it reverses at CHATTER of
  the samples or more: the coupling's artefact, bounded by it, not a physical mode the step
  resolves), a component's plausibility warning (a state beyond its physically plausible bound,
  hl_core.h HL_WARN) or a power bond's energy residual above the tolerance (energy.py);
- ok: none of these.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MIN_CYCLES = 6         # full cycles in the last half (two thirds of two each compared): fewer cannot show a growth
GROWTH_SLACK = 0.005   # a cycle's peak-to-peak may fall by this fraction of the one before ...
RISING = 0.8           # ... in this share of the cycles at least
GROWTH_MIN = 0.05      # and must grow by this fraction over the last half (constant excitation)
FORCED_GROWTH = 1.0    # or by this fraction (2x) while the excitation changes
GROWTH_SHARE = 0.1     # of the output's largest magnitude, in the last window
ENERGY_DIVERGED = 0.1  # a bond's residual, of the energy transferred (energy.py: residual_rel_system)
CHATTER = 0.5         # reversals per sample from which an oscillation is the step's own (period 2 h)


@dataclass(frozen=True)
class Verdict:
    status: str                       # "ok" | "warning" | "diverged"
    reasons: list = field(default_factory=list)

    @property
    def message(self) -> str:
        return "; ".join(self.reasons)


def _detrended(p: np.ndarray) -> np.ndarray:
    """``p`` less its straight-line fit (a trend, such as a falling body's, is not an oscillation)."""
    x = np.arange(len(p), dtype=float)
    return p - np.polyval(np.polyfit(x, p, 1), x)


def _cycles(y: np.ndarray) -> tuple[np.ndarray, float]:
    """The peak-to-peak of each full cycle of ``y`` (less its straight-line fit and its mean),
    the cycles bounded by every other crossing of zero; and the crossings per sample."""
    z = _detrended(y)
    z = z - z.mean()
    cross = np.nonzero(np.diff(np.signbit(z)))[0] + 1
    bounds = cross[::2]
    ptp = np.array([np.ptp(z[a:b + 1]) for a, b in zip(bounds[:-1], bounds[1:])])
    return ptp, len(cross) / max(1, len(z) - 1)


def growing_oscillation(y: np.ndarray, growth: float = GROWTH_MIN) -> tuple[str, str]:
    """(kind, reason) when ``y`` oscillates over the last half of the run with an amplitude growing
    by at least ``growth`` (see the module): kind 'diverged', or 'chatter' when it reverses at
    nearly every sample (a period of two communication steps: a coupling artefact, not a
    physical mode); ('', '') otherwise."""
    y = np.asarray(y, dtype=float)
    if len(y) < 40:
        return "", ""
    half = y[len(y) // 2:]
    amp, rate = _cycles(half)
    if len(amp) < MIN_CYCLES or amp[0] <= 0:
        return "", ""
    scale = float(np.max(np.abs(y)))
    rising = np.mean(amp[1:] >= amp[:-1] * (1 - GROWTH_SLACK))
    third = max(1, len(amp) // 3)
    first, last = float(np.mean(amp[:third])), float(np.mean(amp[-third:]))
    if amp[-1] < GROWTH_SHARE * scale or rising < RISING or last < first * (1 + growth):
        return "", ""
    what = f"cycle peak-to-peak {amp[0]:.4g} -> {amp[-1]:.4g} over the last half, {len(amp)} cycles"
    if rate >= CHATTER:
        return "chatter", f"chatters at the communication step with a growing amplitude ({what}): a coupling artefact"
    return "diverged", f"oscillates with a growing amplitude ({what})"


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
    found = {"diverged": [], "chatter": []}
    for name in outputs:
        y = result[name]
        if not np.all(np.isfinite(y)):
            found["diverged"].append(f"{name} is not finite")
            continue
        kind, why = growing_oscillation(y, growth)
        if kind:
            found[kind].append(f"{name} {why}")
    worst = float((result.energy or {}).get("worst_rel_system") or 0.0)
    if worst > ENERGY_DIVERGED:
        found["diverged"].append(f"a power bond's energy residual is {100 * worst:.3g} % of the energy it "
                                 f"transfers (above {100 * ENERGY_DIVERGED:g} %): the coupling sets this result")
    if found["diverged"]:
        return Verdict("diverged", _first(found["diverged"]))
    warned = _first(found["chatter"])
    warned += [f"plausibility: component '{p['component']}': {p['message']}" for p in result.plausibility]
    above = (result.energy or {}).get("above_tolerance") or []
    if above:
        warned.append(f"energy residual above tolerance on the power bond(s) {', '.join(map(str, above))}")
    return Verdict("warning", warned) if warned else Verdict("ok")


def _first(reasons: list, n: int = 3) -> list:
    return reasons[:n] + ([f"and {len(reasons) - n} more outputs"] if len(reasons) > n else [])
