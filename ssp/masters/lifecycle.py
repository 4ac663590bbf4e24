"""The life cycle of the FMU instances, the same for every master: instantiate, initialise
(parameters, then the initial exchange inside initialization mode), free.

A :class:`Unit` is one FMU instance: what the model description says of it, and while a run
lasts its fmpy FMU2Slave, its FMI functions (fmi.functions) and its ports in the signal
array (layout.UnitPorts).
"""
from __future__ import annotations

import collections
import hashlib
import itertools
import tempfile
from ctypes import byref
from pathlib import Path
from typing import TYPE_CHECKING

import fmpy
import numpy as np
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                       fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference)

from ..archive import check_archive
from ..reader import Component
from . import fmi
from .fmi import status_name

if TYPE_CHECKING:
    from .base import Execution
    from .failures import Failures
    from .layout import UnitPorts

try:  # native proxy that formats the variadic logger arguments
    from fmpy.logging import addLoggerProxy as _addLoggerProxy
except Exception:  # pragma: no cover
    _addLoggerProxy = None


# fmpy's logger proxy (fmpy.logging.addLoggerProxy) keeps ONE Python logger for the whole
# process, the last one added, and every FMU fmpy loads logs through it (fmpy's own default
# callbacks too). A per-run callback left there dangles once the run is freed: the next
# fmpy.simulate_fmu in the process crashed in its first log message. So the proxy gets one
# router for the life of the process; each of our instances carries its own key as
# componentEnvironment, and messages of any other instance go to fmpy's own printLogMessage.
_ROUTES: dict[int, object] = {}
_KEYS = itertools.count(1)


def _route(env, instance_name, status, category, message):
    fn = _ROUTES.get(env or 0)
    if fn is None:
        fmpy.fmi2.printLogMessage(env, instance_name, status, category, message)
    else:
        fn(env, instance_name, status, category, message)


_ROUTER = fmi2CallbackLoggerTYPE(_route)

LOG_KEEP = 20          # FMU log messages kept per instance (quoted by CosimError)
_INT_TYPES = ("Integer", "Enumeration")
_STATUS_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal")


class Unit:
    """One FMU instance of the system."""

    def __init__(self, comp: Component, md, fmu_path: Path, start_of_step: frozenset[str] = frozenset()):
        self.comp = comp
        self.name = comp.name
        self.md = md
        self.fmu_path = fmu_path
        self.vars = {v.name: v for v in md.modelVariables}
        # inputs the FMU takes as their value at the start of the step (it extrapolates them):
        # the iterative master holds them at t (fmus/model_description.py, start_of_step_inputs)
        self.start_of_step = start_of_step
        self.conn_types: dict[str, str] = {}    # connector -> Real / Integer / Boolean / String
        # during a run
        self.fmu: FMU2Slave | None = None
        self.fn = None                          # its FMI functions (fmi.functions)
        self.handle = None                      # the fmi2Component
        self.ports: UnitPorts | None = None     # its slots in the signal array (layout.py)
        self.logs: collections.deque[str] = collections.deque(maxlen=LOG_KEEP)
        self.warnings: list[str] = []           # the fmi2Warning messages of this run
        self.log_fn = None                      # the logger callback, kept alive
        self.instantiated = False
        self.initialized = False
        self.failed_hard = False  # returned Error/Fatal: no fmi2Terminate
        self.kept = False         # reset (fmi2Reset) after a run, for the next run to reuse


# ------------------------------------------------------------------------ instantiate
def instantiate(units: list[Unit], logger, failures: Failures, t: float) -> None:
    """Load and instantiate every unit (loggingOn=False; the standard status categories on)."""
    by_name = {u.name: u for u in units}
    for u in units:
        u.logs.clear()
        u.warnings.clear()
        if u.instantiated and u.fmu is not None and u.kept:   # reset by reset_all: reuse it
            u.initialized = u.failed_hard = u.kept = False
            _enable_status_logging(u, t, failures)
            continue
        u.instantiated = u.initialized = u.failed_hard = u.kept = False
        try:
            u.fmu = FMU2Slave(guid=u.md.guid, unzipDirectory=str(extracted(u.fmu_path)),
                              modelIdentifier=u.md.coSimulation.modelIdentifier, instanceName=u.name)
        except Exception as e:
            u.fmu = None
            raise failures.load(u, e) from e
        try:
            u.fmu.instantiate(loggingOn=False, callbacks=_callbacks(u, by_name, logger))
        except Exception as e:
            raise failures.instantiate(u, e, t) from e
        u.handle = u.fmu.component
        u.fn = fmi.functions(u.fmu)
        u.instantiated = True
        _enable_status_logging(u, t, failures)


def _callbacks(u: Unit, by_name: dict[str, Unit], user_logger) -> fmi2CallbackFunctions:
    def log(component_environment, instance_name, status, category, message):
        # fmpy's logger proxy (fmpy.logging.addLoggerProxy) keeps ONE Python logger for the
        # process, the last one added: the message belongs to the instance it names
        # (instanceName = the component name), not to the unit this closure was made for
        try:
            name = instance_name.decode("utf-8", "replace") if instance_name else u.name
            w = by_name.get(name, u)
            msg = message.decode("utf-8", "replace") if message else ""
            cat = category.decode("utf-8", "replace") if category else ""
            w.logs.append(f"[{status_name(status)}] {cat}: {msg}" if cat else
                          f"[{status_name(status)}] {msg}")
            if status == fmi.WARNING:   # a component's plausibility warning (hl_core.h HL_WARN)
                w.warnings.append(msg)
            if user_logger is not None:
                user_logger(w.name, status, cat, msg)
        except Exception:  # never propagate into the FMU
            pass

    cb = fmi2CallbackFunctions()
    u.log_key = next(_KEYS)
    _ROUTES[u.log_key] = log
    cb.componentEnvironment = u.log_key
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    if _addLoggerProxy is not None:
        cb.logger = _ROUTER
        _addLoggerProxy(byref(cb))   # the proxy's one logger: _ROUTER, alive as long as the process
    else:
        cb.logger = fmi2CallbackLoggerTYPE(log)
    u.log_fn = (log, cb.logger)  # keep alive
    return cb


def _enable_status_logging(u: Unit, t: float, failures: Failures) -> None:
    """Instances are created with loggingOn=False; if the FMU declares the standard
    per-status log categories (logStatusWarning/Discard/Error/Fatal) enable just those,
    so that error messages reach the callback without any chatty debug output."""
    cats = [c.name for c in (u.md.logCategories or []) if c.name in _STATUS_CATEGORIES]
    if not cats:
        return
    arr = (fmi2String * len(cats))(*[c.encode("utf-8") for c in cats])
    failures.check(u, "fmi2SetDebugLogging", u.fn["fmi2SetDebugLogging"](u.handle, 1, len(cats), arr), t)


# ------------------------------------------------------------------------ initialise
def initialize(ex: Execution, parameter_values: dict[str, dict], overrides: dict[str, dict]) -> None:
    """Set up the experiment, enter initialization mode, set the parameters (the SSD's and the
    user's, then the master's ``overrides``), exchange the initial values, leave it.

    The initial exchange happens inside initialization mode (FMI 2.0 lets a master get
    outputs and set inputs there) and is repeated until the connected values stop changing:
    every FMU leaves initialization with inputs consistent with the outputs at t0 they are
    connected to, as in OSP libcosim.  At most one pass per FMU plus one (a chain of direct
    feedthrough settles in that many; a loop that does not settle keeps the last pass, to be
    resolved by the first step).  A last exchange after leaving it gives the row at t0."""
    t = ex.grid.t0
    failures, units, signals = ex.failures, ex.sim.units, ex.layout.signals
    for u in units:
        failures.check(u, "fmi2SetupExperiment", u.fn["fmi2SetupExperiment"](u.handle, 0, 0.0, float(t), 0, 0.0), t)
        failures.check(u, "fmi2EnterInitializationMode", u.fn["fmi2EnterInitializationMode"](u.handle), t)
        for vname, value in {**parameter_values[u.name], **overrides.get(u.name, {})}.items():
            set_parameter(u, vname, value, t, failures)
    for it in range(len(units) + 1):
        before = signals.copy()
        exchange(ex, t)
        if it and np.array_equal(signals, before):
            break
    for u in units:
        failures.check(u, "fmi2ExitInitializationMode", u.fn["fmi2ExitInitializationMode"](u.handle), t)
        u.initialized = True
    exchange(ex, t)


def exchange(ex: Execution, t: float) -> None:
    """Every output (and constant source, and unconnected input) to the signal array, then the
    signal array to every input (in the master's order)."""
    io, layout = ex.io, ex.layout
    for u in ex.sim.units:
        io.get_outputs(u, t)
        io.get_ports(u, u.ports.const_ports, t)
        io.get_ports(u, u.ports.free_in_ports, t)
    if layout.n_hold:
        layout.signals[layout.hold_off:] = layout.out_region
    for u in ex.units:
        io.set_inputs(u, t)


def set_parameter(u: Unit, vname: str, value, t: float, failures: Failures) -> None:
    v = u.vars[vname]
    vr = (fmi2ValueReference * 1)(v.valueReference)
    f = u.fn
    if v.type == "Real":
        fn, st = "fmi2SetReal", f["fmi2SetReal"](u.handle, vr, 1, (fmi2Real * 1)(float(value)))
    elif v.type in _INT_TYPES:
        fn, st = "fmi2SetInteger", f["fmi2SetInteger"](u.handle, vr, 1, (fmi2Integer * 1)(int(value)))
    elif v.type == "Boolean":
        fn, st = "fmi2SetBoolean", f["fmi2SetBoolean"](u.handle, vr, 1, (fmi2Boolean * 1)(1 if value else 0))
    else:
        fn, st = "fmi2SetString", f["fmi2SetString"](u.handle, vr, 1,
                                                      (fmi2String * 1)(str(value).encode("utf-8")))
    if st > fmi.WARNING:
        raise failures.parameter(u, fn, st, t, vname, value)


# ------------------------------------------------------------------------------ reset
def reset_all(units: list[Unit]) -> bool:
    """fmi2Reset every instance after a run that succeeded, to be reused by the next run
    (``instantiate`` skips them): the library stays loaded and the FMU goes back to its state
    after fmi2Instantiate.  False (nothing kept) when an instance is missing or refuses."""
    if not all(u.instantiated and u.fmu is not None and not u.failed_hard for u in units):
        return False
    for u in units:
        try:
            st = u.fn["fmi2Reset"](u.handle)
        except Exception:
            st = fmi.ERROR
        if st > fmi.WARNING:
            u.failed_hard = True
            return False
        u.initialized, u.kept = False, True
    return True


# ------------------------------------------------------------------------------ free
def free_all(units: list[Unit]) -> None:
    """Terminate (unless it failed hard) and free every instance, and unload its library."""
    for u in reversed(units):
        fmu = u.fmu
        if fmu is None:
            continue
        try:
            if u.instantiated:
                f = fmi.functions(fmu)
                if u.initialized and not u.failed_hard:
                    try:
                        f["fmi2Terminate"](u.handle)
                    except Exception:
                        pass
                try:
                    f["fmi2FreeInstance"](u.handle)
                except Exception:
                    pass
            try:
                fmu.freeLibrary()
            except Exception:
                pass
        finally:
            _ROUTES.pop(getattr(u, "log_key", None), None)
            u.fmu = None
            u.fn = None
            u.handle = None
            u.instantiated = u.initialized = u.kept = False


# Extracted FMUs, one folder per content (sha256) for the life of the process.  Every FMU
# instance loads the shim, pythonfmu's library (never unloaded: it owns the interpreter state)
# and its C core from its folder; a fresh folder per run would map them anew each time (about
# 18 mappings per FMU), and a long process (the test suite, `hydroleg run all`) would reach the
# kernel's limit of 65530 mappings ("failed to map segment from shared object").  The same
# content in the same folder is mapped once; instances share the libraries, not their state.
_EXTRACT_ROOT: tempfile.TemporaryDirectory | None = None
_EXTRACTED: dict[str, Path] = {}


def extracted(fmu_path: Path) -> Path:
    global _EXTRACT_ROOT
    digest = hashlib.sha256(Path(fmu_path).read_bytes()).hexdigest()
    d = _EXTRACTED.get(digest)
    if d is not None and d.is_dir():
        return d
    if _EXTRACT_ROOT is None:
        _EXTRACT_ROOT = tempfile.TemporaryDirectory(prefix="ssp_fmus_")
    d = Path(_EXTRACT_ROOT.name) / digest[:24]
    check_archive(fmu_path)  # FMUs inside the SSP are untrusted too
    fmpy.extract(str(fmu_path), unzipdir=str(d))
    _EXTRACTED[digest] = d
    return d
