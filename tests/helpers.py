"""Helpers the tests import (`from helpers import ...`): paths, a raw FMI driver over our
binding (ssp/binding, the masters' own), table defaults, the interop systems' stop times and
steps. Fixtures live in conftest.py."""
from __future__ import annotations

import ctypes
import shutil
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description

from hydroleg.fmus import build
from hydroleg.ssp import binding

ROOT = Path(__file__).resolve().parent.parent

# The systems as the interop tests run them: stop time and communication step
LEG_SYSTEMS = ("leg-position", "leg-position-fl", "leg-position-lqr")
# the leg on paper 000's rig, dropped onto the ground: libcosim only (fmpy.ssp's zero start
# throws the joints as for the other leg systems, and the contact makes that transient chaotic)
SUPPORT_SYSTEMS = ("leg-support", "leg-support-pid", "leg-support-imc", "leg-support-improved-imc",
                   "leg-support-phases")
STOP = {"hdu-step": 0.3, "hdu-compensation": 0.3, "hdu-variable-load": 2.0, "hdu-step-split": 0.3,
        **{n: 0.3 for n in LEG_SYSTEMS + SUPPORT_SYSTEMS}}
STEP: dict[str, float] = {n: 2.5e-4 for n in LEG_SYSTEMS + SUPPORT_SYSTEMS + ("hdu-step-split",)}
# fmpy.ssp: the HDU systems (it starts every connector at 0 instead of the connected outputs)
FMPY_SYSTEMS = sorted(set(STOP) - set(LEG_SYSTEMS) - set(SUPPORT_SYSTEMS))


class RawFMU:
    """One FMU instance driven call by call through the binding the masters use
    (``inst``: its hydroleg.ssp.binding.Instance); ``log``: its (status, message) pairs."""

    def __init__(self, model: str, params: dict | None = None, instance: str = "x", init: bool = True,
                 path: Path | None = None):
        path = path or build.FMU_DIR / f"{model}.fmu"
        self.md = read_model_description(path)
        self.dir = extract(path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.inst = binding.load(self.dir, self.md, instance,
                                 lambda name, status, category, message: self.log.append((status, message)))
        assert self.inst.instantiate() == 0, self.log
        assert self.inst.enter_initialization_mode(0.0) == 0, self.log
        self.status = 0
        for k, v in (params or {}).items():
            self.status = max(self.status, self.set(k, v))
        if init:
            self.status = max(self.status, self.inst.exit_initialization_mode())
        self.t = 0.0

    def set(self, name: str, value) -> int:
        v = self.vars[name]
        vr = (binding.ValueReference * 1)(v.valueReference)
        if v.type == "Boolean":
            return self.inst.set_boolean(vr, [1 if value else 0])
        return self.inst.set_real(vr, (ctypes.c_double * 1)(float(value)))

    def get(self, *names):
        vr = (binding.ValueReference * len(names))(*[self.vars[n].valueReference for n in names])
        out = (ctypes.c_double * len(names))()
        st = self.inst.get_real(vr, out)
        assert st == 0, st
        return list(out) if len(names) > 1 else out[0]

    def step(self, h: float) -> int:
        st = self.inst.do_step(self.t, h)
        if st in (0, 1):   # fmi2Warning: the step was taken (a plausibility warning, hl_core.h)
            self.t += h
        return st

    def run(self, inputs: dict, duration: float, h: float, record=()):
        """Hold inputs, step for duration, return time and recorded outputs."""
        for k, v in inputs.items():
            assert self.set(k, v) == 0
        n = int(round(duration / h))
        rows = []
        for _ in range(n):
            assert self.step(h) in (0, 1), self.log   # 1: a plausibility warning, logged once
            if record:
                rows.append([self.t] + ([self.get(*record)] if len(record) == 1 else self.get(*record)))
        return np.array(rows)

    def close(self):
        try:
            self.inst.terminate()
        except Exception:
            pass
        self.inst.free_instance()
        self.inst.unload()
        shutil.rmtree(self.dir, ignore_errors=True)


def table_defaults(model: str) -> dict:
    from hydroleg.fmus import table  # noqa: PLC0415
    return table.defaults(model)
