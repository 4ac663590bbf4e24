"""The one registry of experiments: name -> Experiment(run, default master, default step).

Each experiment module declares its own (EXPERIMENTS: name -> function(out_dir, master=...,
step=...) -> Outcome; DEFAULT_MASTER, DEFAULT_STEP); this collects them once. EXPERIMENTS,
DEFAULT_MASTER and DEFAULT_STEP are views of REGISTRY."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from . import cosim_accuracy, hdu, leg, leg_accuracy, support, sweep_compensation, sweep_cosim_step, sweep_studies

_MODULES = (hdu, leg, leg_accuracy, cosim_accuracy, support, sweep_studies, sweep_compensation, sweep_cosim_step)


@dataclass(frozen=True)
class Experiment:
    name: str
    run: Callable          # run(out_dir, master=..., step=...) -> common.Outcome
    master: str            # its default master
    step: float            # its default communication step [s]

    @property
    def summary(self) -> str:
        doc = (self.run.__doc__ or "").strip().splitlines()
        return doc[0] if doc else ""


REGISTRY: dict[str, Experiment] = {
    name: Experiment(name, fn, getattr(m, "DEFAULT_MASTER", {}).get(name, "jacobi"),
                     getattr(m, "DEFAULT_STEP", {}).get(name, 1e-3))
    for m in _MODULES for name, fn in m.EXPERIMENTS.items()}
EXPERIMENTS = {n: e.run for n, e in REGISTRY.items()}
DEFAULT_MASTER = {n: e.master for n, e in REGISTRY.items()}
DEFAULT_STEP = {n: e.step for n, e in REGISTRY.items()}
