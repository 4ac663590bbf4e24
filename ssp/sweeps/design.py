"""The cases of a sweep: a grid (the product of --vary lists) times a Latin hypercube sample
(--sample ranges, --samples N, --seed S; scipy.stats.qmc), in one fixed order."""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

METRICS = ("final", "min", "max", "mean", "rms")


@dataclass(frozen=True)
class Case:
    index: int
    params: dict            # 'component.variable' -> value (the varied ones)


@dataclass
class Design:
    """What is varied: ``vary`` name -> values (grid), ``sample`` name -> (lo, hi) (Latin
    hypercube of ``samples`` points, seeded by ``seed``); ``fixed`` name -> value for every case."""
    vary: dict = field(default_factory=dict)
    sample: dict = field(default_factory=dict)
    samples: int = 0
    seed: int | None = 0
    fixed: dict = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return list(self.vary) + [n for n in self.sample if n not in self.vary]

    def cases(self) -> list[Case]:
        """Every grid point (the first --vary slowest) with every sample point."""
        grid = [dict(zip(self.vary, vals)) for vals in itertools.product(*self.vary.values())]
        out = []
        for g in grid:
            for s in self._sample_points():
                out.append(Case(len(out), {**g, **s}))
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
                "samples": self.samples, "seed": self.seed, "fixed": dict(self.fixed)}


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
        out[name.strip()] = [_number(v, f"--vary {name}") for v in values.split(",")]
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
