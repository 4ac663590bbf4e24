"""The cases of a sweep: a grid (the product of --vary lists) times a Latin hypercube sample
(--sample ranges, --samples N, --seed S; scipy.stats.qmc), or one parameter at a time around a
baseline (--oat, for a tornado chart), in one fixed order.

Two design names are run settings, not parameters: ``step`` (the communication step) and
``master`` (a master's name), so a sweep can vary them too."""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

METRICS = ("final", "min", "max", "mean", "rms")
REFERENCE_METRIC = "nrmse_pct"    # with a reference: RMS(output - reference) / peak-to-peak(reference) x 100
SETTINGS = ("step", "master")     # design names that are run settings


@dataclass(frozen=True)
class Case:
    index: int
    params: dict            # 'component.variable' -> value (the varied ones)


@dataclass
class Design:
    """What is varied: ``vary`` name -> values (grid), ``sample`` name -> (lo, hi) (Latin
    hypercube of ``samples`` points, seeded by ``seed``); ``fixed`` name -> value for every case;
    ``oat`` name -> (lo, base, hi): instead, one at a time (case 0 every name at its base, then
    per name its lo and its hi with the others at their bases)."""
    vary: dict = field(default_factory=dict)
    sample: dict = field(default_factory=dict)
    samples: int = 0
    seed: int | None = 0
    fixed: dict = field(default_factory=dict)
    oat: dict = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return list(self.vary) + [n for n in self.sample if n not in self.vary] + list(self.oat)

    def cases(self) -> list[Case]:
        """Every grid point (the first --vary slowest) with every sample point; or the OAT cases."""
        if self.oat:
            return self._oat_cases()
        grid = [dict(zip(self.vary, vals)) for vals in itertools.product(*self.vary.values())]
        out = []
        for g in grid:
            for s in self._sample_points():
                out.append(Case(len(out), {**g, **s}))
        return out

    def _oat_cases(self) -> list[Case]:
        if self.vary or self.sample:
            raise ValueError("--oat (one at a time) cannot be combined with --vary or --sample")
        base = {n: b for n, (_, b, _) in self.oat.items()}
        out = [Case(0, dict(base))]
        for n, (lo, _, hi) in self.oat.items():
            for v in (lo, hi):
                out.append(Case(len(out), {**base, n: v}))
        return out

    def _sample_points(self) -> list[dict]:
        if not self.sample:
            return [{}]
        if self.samples < 1:
            raise ValueError("--sample needs --samples N (N >= 1)")
        from scipy.stats import qmc
        u = qmc.LatinHypercube(d=len(self.sample), seed=self.seed).random(self.samples)
        lo = np.array([r[0] for r in self.sample.values()], dtype=float)
        hi = np.array([r[1] for r in self.sample.values()], dtype=float)
        x = qmc.scale(u, lo, hi) if np.all(hi > lo) else lo + u * (hi - lo)
        return [dict(zip(self.sample, map(float, row))) for row in x]

    def to_json(self) -> dict:
        return {"vary": {k: list(v) for k, v in self.vary.items()},
                "sample": {k: list(v) for k, v in self.sample.items()},
                "samples": self.samples, "seed": self.seed, "fixed": dict(self.fixed),
                **({"oat": {k: list(v) for k, v in self.oat.items()}} if self.oat else {})}


def _number(text: str, what: str):
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a number or true/false") from None


def parse_vary(items: list[str]) -> dict:
    """['comp.var=v1,v2', ...] -> {'comp.var': [v1, v2]}."""
    out = {}
    for item in items or []:
        name, sep, values = item.partition("=")
        if not sep or not name.strip() or not values.strip():
            raise ValueError(f"--vary wants component.variable=v1,v2,..., got {item!r}")
        name = name.strip()
        if name == "master":
            out[name] = [v.strip() for v in values.split(",")]
        else:
            out[name] = [_number(v, f"--vary {name}") for v in values.split(",")]
    return out


def parse_sample(items: list[str]) -> dict:
    """['comp.var=lo:hi', ...] -> {'comp.var': (lo, hi)}."""
    out = {}
    for item in items or []:
        name, sep, rng = item.partition("=")
        lo, colon, hi = rng.partition(":")
        if not sep or not colon or not name.strip():
            raise ValueError(f"--sample wants component.variable=lo:hi, got {item!r}")
        lo_v, hi_v = _number(lo, f"--sample {name}"), _number(hi, f"--sample {name}")
        if not hi_v >= lo_v:
            raise ValueError(f"--sample {name}: lo {lo_v!r} > hi {hi_v!r}")
        out[name.strip()] = (lo_v, hi_v)
    return out


def parse_oat(items: list[str]) -> dict:
    """['comp.var=lo:hi' or 'comp.var=lo:base:hi', ...] -> {'comp.var': (lo, base, hi)}
    (base: the middle of lo and hi when not given)."""
    out = {}
    for item in items or []:
        name, sep, rng = item.partition("=")
        parts = rng.split(":")
        if not sep or not name.strip() or len(parts) not in (2, 3):
            raise ValueError(f"--oat wants component.variable=lo:hi or lo:base:hi, got {item!r}")
        vals = [_number(v, f"--oat {name}") for v in parts]
        lo, hi = vals[0], vals[-1]
        base = vals[1] if len(vals) == 3 else 0.5 * (lo + hi)
        if not lo <= base <= hi:
            raise ValueError(f"--oat {name}: want lo <= base <= hi, got {lo!r}, {base!r}, {hi!r}")
        out[name.strip()] = (lo, base, hi)
    return out
