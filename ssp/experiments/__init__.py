"""The one registry of experiments: name -> Experiment(run, default master, default step).

Each experiment module declares its own (EXPERIMENTS: name -> function(ctx, master=...,
step=...) -> Outcome, ctx the common.RunContext it runs in: output folder, FMU build, master
options, sweep size and cluster, trust collector) and, per experiment, either the system whose defaults it runs at
(DEFAULTS_FROM: name -> one of ssp/systems/; its master and step are that system's, written once in
its SSD's org.hydroleg.default-experiment annotation) or its own (DEFAULT_MASTER,
DEFAULT_STEP: the studies that run several systems or masters on purpose); this collects
them once. EXPERIMENTS, DEFAULT_MASTER and DEFAULT_STEP are views of REGISTRY.  An Experiment
is called with its context: ``REGISTRY["hdu-step"](RunContext(out_dir))`` runs it at its
defaults."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .. import packing
from ..names import first_sentence
from . import cosim_accuracy, hdu, leg, leg_accuracy, support, sweep_compensation, sweep_cosim_step, sweep_studies
from .common import Outcome, RunContext, Sweeps

_MODULES = (hdu, leg, leg_accuracy, cosim_accuracy, support, sweep_studies, sweep_compensation, sweep_cosim_step)


@dataclass(frozen=True)
class Experiment:
    name: str
    run: Callable          # run(ctx, master=..., step=...) -> common.Outcome
    master: str            # its default master
    step: float            # its default communication step [s]
    system: str | None = None   # the system whose defaults these are (None: the study's own)

    def __call__(self, ctx: RunContext, master: str | None = None, step: float | None = None) -> Outcome:
        """The experiment run in ``ctx`` by ``master`` at ``step`` (None: its own defaults)."""
        return self.run(ctx, master=master or self.master, step=step or self.step)

    @property
    def summary(self) -> str:
        """The first sentence of its docstring, whole."""
        return first_sentence(self.run.__doc__ or "")


def _experiment(m, name: str, fn) -> Experiment:
    system = getattr(m, "DEFAULTS_FROM", {}).get(name)
    if system is not None:
        d = packing.defaults(system)
        return Experiment(name, fn, d.master, d.step, system)
    return Experiment(name, fn, m.DEFAULT_MASTER[name], m.DEFAULT_STEP[name])


REGISTRY: dict[str, Experiment] = {name: _experiment(m, name, fn) for m in _MODULES for name, fn in m.EXPERIMENTS.items()}
EXPERIMENTS = {n: e.run for n, e in REGISTRY.items()}
DEFAULT_MASTER = {n: e.master for n, e in REGISTRY.items()}
DEFAULT_STEP = {n: e.step for n, e in REGISTRY.items()}

__all__ = ["DEFAULT_MASTER", "DEFAULT_STEP", "EXPERIMENTS", "REGISTRY", "Experiment", "RunContext", "Sweeps"]
