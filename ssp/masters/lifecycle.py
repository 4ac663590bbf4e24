"""The life cycle of the FMU instances, the same for every master: instantiate, initialise
(parameters, then the initial exchange inside initialization mode), free.

A :class:`Unit` is one FMU instance: what the model description says of it, and while a run
lasts its :class:`~hydroleg.ssp.binding.Instance` (ssp/binding: the FMI calls, FMI 2.0 or 3.0)
and its ports in the signal array (layout.UnitPorts).
"""
from __future__ import annotations

import collections
import ctypes
import hashlib
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import fmpy
import numpy as np

from .. import binding
from ..archive import check_archive
from ..binding import BOOLEAN, INTEGER, REAL, WARNING, ValueReference, kind, status_name
from ..reader import Component

if TYPE_CHECKING:
    from .base import Execution
    from .failures import Failures
    from .layout import UnitPorts

LOG_KEEP = 20          # FMU log messages kept per instance (quoted by CosimError)
_STATUS_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal")


class Unit:
    """One FMU instance of the system."""

    def __init__(self, comp: Component, md, fmu_path: Path, start_of_step: frozenset[str] = frozenset()):
        self.comp = comp
        self.name = comp.name
        self.md = md
        self.version = 2 if md.fmiVersion == "2.0" else 3   # FMI 2.0 or 3.0
        self.fmu_path = fmu_path
        self.vars = {v.name: v for v in md.modelVariables}
        # inputs the FMU takes as their value at the start of the step (it extrapolates them):
        # the iterative master holds them at t (fmus/model_description.py, start_of_step_inputs)
        self.start_of_step = start_of_step
        self.conn_types: dict[str, str] = {}    # connector -> Real / Integer / Boolean / String
        # during a run
        self.instance: binding.Instance | None = None   # its FMI calls (loaded and instantiated)
        self.ports: UnitPorts | None = None     # its slots in the signal array (layout.py)
        self.logs: collections.deque[str] = collections.deque(maxlen=LOG_KEEP)
        self.warnings: list[str] = []           # the fmi2Warning messages of this run
        self.user_logger = None                 # the run's logger(unit name, status, category, message)
        self.instantiated = False
        self.initialized = False
        self.failed_hard = False  # returned Error/Fatal: no fmi2Terminate
        self.kept = False         # reset (fmi2Reset) after a run, for the next run to reuse

    def log(self, instance_name: str, status: int, category: str, message: str) -> None:
        """A message of its FMU (the instance's logger): into ``logs``, a warning (a component's
        plausibility warning, hl_core.h HL_WARN) into ``warnings``, then to the run's logger."""
        text = f"{category}: {message}" if category else message
        self.logs.append(f"[{status_name(status, self.version)}] {text}")
        if status == WARNING:
            self.warnings.append(message)
        if self.user_logger is not None:
            self.user_logger(self.name, status, category, message)


# ------------------------------------------------------------------------ instantiate
def instantiate(units: list[Unit], logger, failures: Failures, t: float) -> None:
    """Load and instantiate every unit (loggingOn=False; the standard status categories on)."""
    for u in units:
        u.logs.clear()
        u.warnings.clear()
        u.user_logger = logger
        if u.instantiated and u.instance is not None and u.kept:   # reset by reset_all: reuse it
            u.initialized = u.failed_hard = u.kept = False
            _enable_status_logging(u, t, failures)
            continue
        u.instantiated = u.initialized = u.failed_hard = u.kept = False
        try:
            u.instance = binding.load(extracted(u.fmu_path), u.md, u.name, u.log)
        except Exception as e:
            u.instance = None
            raise failures.load(u, e) from e
        if u.instance.instantiate(visible=False, logging_on=False) > WARNING:
            raise failures.instantiate(u, RuntimeError("it returned NULL"), t)
        u.instantiated = True
        _enable_status_logging(u, t, failures)


def _enable_status_logging(u: Unit, t: float, failures: Failures) -> None:
    """Instances are created with loggingOn=False; if the FMU declares the standard
    per-status log categories (logStatusWarning/Discard/Error/Fatal) enable just those,
    so that error messages reach the callback without any chatty debug output."""
    cats = [c.name for c in (u.md.logCategories or []) if c.name in _STATUS_CATEGORIES]
    if not cats:
        return
    inst = u.instance
    failures.check(u, inst.function_name("set_debug_logging"), inst.set_debug_logging(cats), t)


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
    for u in units:   # (FMI 2.0: fmi2SetupExperiment, then fmi2EnterInitializationMode)
        inst = u.instance
        failures.check(u, inst.function_name("enter_initialization_mode"), inst.enter_initialization_mode(float(t)), t)
        for vname, value in {**parameter_values[u.name], **overrides.get(u.name, {})}.items():
            set_parameter(u, vname, value, t, failures)
    for it in range(len(units) + 1):
        before = signals.copy()
        exchange(ex, t)
        if it and np.array_equal(signals, before):
            break
    for u in units:
        failures.check(u, u.instance.function_name("exit_initialization_mode"), u.instance.exit_initialization_mode(), t)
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
    v, inst = u.vars[vname], u.instance
    vr = (ValueReference * 1)(v.valueReference)
    k = kind(v.type)
    if k == REAL:
        key, st = "set_real", inst.set_real(vr, (ctypes.c_double * 1)(float(value)))
    elif k == INTEGER:
        key, st = "set_integer", inst.set_integer(vr, [int(value)])
    elif k == BOOLEAN:
        key, st = "set_boolean", inst.set_boolean(vr, [1 if value else 0])
    else:
        key, st = "set_string", inst.set_string(vr, [str(value)])
    if st > WARNING:
        raise failures.parameter(u, inst.function_name(key), st, t, vname, value)


# ------------------------------------------------------------------------------ reset
def reset_all(units: list[Unit]) -> bool:
    """fmi2Reset / fmi3Reset every instance after a run that succeeded, to be reused by the next
    run (``instantiate`` skips them): the library stays loaded and the FMU goes back to its state
    after instantiation.  False (nothing kept) when an instance is missing or refuses."""
    if not all(u.instantiated and u.instance is not None and not u.failed_hard for u in units):
        return False
    for u in units:
        try:
            st = u.instance.reset()
        except Exception:
            st = binding.ERROR
        if st > WARNING:
            u.failed_hard = True
            return False
        u.initialized, u.kept = False, True
    return True


# ------------------------------------------------------------------------------ free
def free_all(units: list[Unit]) -> None:
    """Terminate (unless it failed hard) and free every instance, and unload its library."""
    for u in reversed(units):
        inst = u.instance
        if inst is None:
            continue
        try:
            if u.instantiated:
                if u.initialized and not u.failed_hard:
                    try:
                        inst.terminate()
                    except Exception:
                        pass
                try:
                    inst.free_instance()
                except Exception:
                    pass
            try:
                inst.unload()
            except Exception:
                pass
        finally:
            u.instance = None
            u.instantiated = u.initialized = u.kept = False


class ExtractedFMUs:
    """Extracted FMUs, one folder per content (sha256) for the life of the process.

    Every FMU instance loads the shim, pythonfmu's library (never unloaded: it owns the
    interpreter state) and its C core from its folder; a fresh folder per run would map them
    anew each time (about 18 mappings per FMU), and a long process (the test suite, `hydroleg
    run all`) would reach the kernel's limit of 65530 mappings ("failed to map segment from
    shared object").  The same content in the same folder is mapped once; instances share the
    libraries, not their state."""

    def __init__(self):
        self._root: tempfile.TemporaryDirectory | None = None
        self._folders: dict[str, Path] = {}

    def __call__(self, fmu_path: Path) -> Path:
        digest = hashlib.sha256(Path(fmu_path).read_bytes()).hexdigest()
        d = self._folders.get(digest)
        if d is not None and d.is_dir():
            return d
        if self._root is None:
            self._root = tempfile.TemporaryDirectory(prefix="ssp_fmus_")
        d = Path(self._root.name) / digest[:24]
        check_archive(fmu_path)  # FMUs inside the SSP are untrusted too
        fmpy.extract(str(fmu_path), unzipdir=str(d))
        self._folders[digest] = d
        return d


extracted = ExtractedFMUs()   # the process's one cache (the mappings limit is the process's)
