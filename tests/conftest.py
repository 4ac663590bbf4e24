"""Shared fixtures: the built FMUs/SSPs and a thin raw-FMI driver over fmpy."""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: see ssp/__init__.py

import shutil
from pathlib import Path

import numpy as np
import pytest
# Bind the installed pythonfmu before any FMU runs in this process: pythonfmu's
# wrapper puts each FMU's resources/ (which holds a copy of pythonfmu without
# its binaries) first on sys.path, and a later `import pythonfmu.builder`
# would pick that copy and build FMUs without binaries.
import pythonfmu.builder  # noqa: F401
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Real, fmi2ValueReference)
from fmpy import calloc, free

from hydroleg.fmus import build
from hydroleg.ssp import packing

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session", autouse=True)
def built():
    """Build every FMU and SSP once if `make build` has not."""
    models = [t.stem for d in build.component_dirs() for t in d.glob("*.toml")]
    if not all((build.FMU_DIR / f"{m}.fmu").exists() for m in models) or \
            not all(packing.ssp_path(n).exists() for n in packing.names()):
        packing.build_everything()
    return build.FMU_DIR


class RawFMU:
    """One FMU instance driven through the raw FMI 2.0 C functions (fmpy's ctypes)."""

    def __init__(self, model: str, params: dict | None = None, instance: str = "x", init: bool = True):
        path = build.FMU_DIR / f"{model}.fmu"
        self.md = read_model_description(path)
        self.dir = extract(path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance)
        self.f = self.fmu._functions
        self.log: list[tuple[int, str]] = []

        def logger(env, name, status, category, message):
            self.log.append((status, message.decode(errors="replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._cb = cb
        self.fmu.instantiate(callbacks=cb)
        self.c = self.fmu.component
        assert self.f["fmi2SetupExperiment"](self.c, 0, 0.0, 0.0, 0, 0.0) == 0
        assert self.f["fmi2EnterInitializationMode"](self.c) == 0
        self.status = 0
        for k, v in (params or {}).items():
            self.status = max(self.status, self.set(k, v))
        if init:
            self.status = max(self.status, self.f["fmi2ExitInitializationMode"](self.c))
        self.t = 0.0

    def set(self, name: str, value) -> int:
        v = self.vars[name]
        vr = (fmi2ValueReference * 1)(v.valueReference)
        if v.type == "Boolean":
            return self.f["fmi2SetBoolean"](self.c, vr, 1, (fmi2Boolean * 1)(1 if value else 0))
        return self.f["fmi2SetReal"](self.c, vr, 1, (fmi2Real * 1)(float(value)))

    def get(self, *names):
        vr = (fmi2ValueReference * len(names))(*[self.vars[n].valueReference for n in names])
        out = (fmi2Real * len(names))()
        st = self.f["fmi2GetReal"](self.c, vr, len(names), out)
        assert st == 0, st
        return list(out) if len(names) > 1 else out[0]

    def step(self, h: float) -> int:
        st = self.f["fmi2DoStep"](self.c, self.t, h, 1)
        if st == 0:
            self.t += h
        return st

    def run(self, inputs: dict, duration: float, h: float, record=()):
        """Hold inputs, step for duration, return time and recorded outputs."""
        for k, v in inputs.items():
            assert self.set(k, v) == 0
        n = int(round(duration / h))
        rows = []
        for _ in range(n):
            assert self.step(h) == 0, self.log
            if record:
                rows.append([self.t] + ([self.get(*record)] if len(record) == 1 else self.get(*record)))
        return np.array(rows)

    def close(self):
        try:
            self.fmu.terminate()
        except Exception:
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def raw_fmu():
    made = []

    def make(model, params=None, **kw):
        f = RawFMU(model, params, **kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.close()


def table_defaults(model: str) -> dict:
    from hydroleg.fmus import table
    d = next(p for p in (ROOT / "components").glob(f"*/{model}.toml"))
    return {v.name: v.start for v in table.load(d).parameters}


# -- process exit --------------------------------------------------------------------
# glibc has aborted this process at exit ("corrupted double-linked list", freeing the
# thread-local storage of threads started before later FMU libraries were loaded:
# OpenBLAS's workers, pythonfmu's interpreter threads) after every test had passed.
# The test run's result is known by then: leave without the C-level teardown.
_EXIT = {"status": 0}


def pytest_sessionfinish(session, exitstatus):
    _EXIT["status"] = int(exitstatus)


def pytest_unconfigure(config):
    import sys
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_EXIT["status"])
