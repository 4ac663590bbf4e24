"""Co-simulation masters for FMI 2.0 CS FMUs: Jacobi, Gauss-Seidel, multirate, iterative, adaptive."""

from __future__ import annotations

import collections
import ctypes
import math
import tempfile
import time as _time
import types
import warnings
from ctypes import POINTER, byref, c_double
from pathlib import Path
from typing import Callable

import numpy as np
import fmpy
from fmpy import read_model_description
from fmpy.fmi2 import (fmi2FMUstate, FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE, fmi2Integer, fmi2Real, fmi2String,
                       fmi2ValueReference)
from fmpy.fmi1 import calloc, free

from . import kernel as _kernel
from .archive import check_archive, open_ssp
from .reader import Component, SSPError, System, component_path, read_ssd
from .recorder import Recorder, Result
from .masters import MASTERS, canonical
from .masters import fmi as _fmi
from .masters.errors import AlgebraicLoopError, CosimError
from .masters.fmi import STATUS_NAMES, status_name

_FMI2_WARNING = _fmi.WARNING
_FMI2_ERROR = _fmi.ERROR
_LOG_KEEP = 20
_REAL = "Real"
_INT_TYPES = ("Integer", "Enumeration")
_RECORDED_KINDS = ("input", "output")
_SOURCE_KINDS = ("output", "parameter", "calculatedParameter")
_STATUS_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal")

try:  # native proxy that formats the variadic logger arguments
    from fmpy.logging import addLoggerProxy as _addLoggerProxy
except Exception:  # pragma: no cover
    _addLoggerProxy = None


# defaults of rtol / atol per master (run(..., rtol=None, atol=None))
_TOLERANCES = {"iterative": (1e-8, 1e-10), "adaptive": (1e-3, 1e-6)}
# step controller of the adaptive master: H_new = H clamp(SAFETY err^-1/2, FMIN, FMAX)
_SAFETY, _FMIN, _FMAX = 0.9, 0.2, 2.0
# IQN-ILS accelerator of the iterative master (see Simulation.run): the first update of a step
# is an under-relaxation by _IQN_OMEGA0; then the secant pairs of the step, at most the newest
# _IQN_MAX_COLUMNS (the map is far from linear in the cylinders' Stribeck friction: older pairs,
# or pairs of earlier steps, made it stall or diverge on the leg-support systems); singular values
# below _IQN_RCOND times the largest are dropped in the least-squares solve (dependent columns)
_IQN_OMEGA0, _IQN_MAX_COLUMNS, _IQN_RCOND = 0.5, 4, 1e-10
# its acceptance of a stalled step: the change has not halved for _STALL_ITERS iterations and each
# iterated signal agrees with its input to _STALL_REL of its magnitude (see run_iterative)
_STALL_REL, _STALL_ITERS = 1e-3, 5
# communication points a fixed-delay transmission line keeps (HL_LINE_HIST, components/common/hl_line.h)
_LINE_HISTORY = 128
_LINE_MIN_STEP_DIV = 32   # the adaptive master's smallest step on line systems: T_line / 32


# which options of Simulation.run each tolerance-driven master reads
_OPTION_MASTERS = {"rtol": ("iterative", "adaptive"), "atol": ("iterative", "adaptive"),
                   "min_step": ("adaptive",), "max_step": ("adaptive",)}


def options_for(master: str, options: dict) -> dict:
    """The subset of ``options`` (rtol, atol, min_step, max_step; None = default) that
    ``master`` uses, so one set of command-line options can serve runs of several masters."""
    return {k: v for k, v in options.items()
            if v is not None and master in _OPTION_MASTERS.get(k, ())}


class _Unit:
    """Runtime state of one FMU instance."""

    def __init__(self, comp: Component, md, fmu_path: Path):
        self.comp = comp
        self.name = comp.name
        self.md = md
        self.fmu_path = fmu_path
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu: FMU2Slave | None = None
        self.handle = None
        self.logs: collections.deque[str] = collections.deque(maxlen=_LOG_KEEP)
        self.instantiated = False
        self.initialized = False
        self.failed_hard = False  # returned Error/Fatal: no fmi2Terminate
        self.conn_types: dict[str, str] = {}


def _split_override(key: str, names: list[str]) -> tuple[str, str]:
    best = None
    for n in names:
        if key.startswith(n + ".") and (best is None or len(n) > len(best)):
            best = n
    if best is None:
        raise SSPError(f"parameter override {key!r}: expected '<component>.<variable>' with a known component")
    return best, key[len(best) + 1:]


class Simulation:
    """Fixed-step co-simulation of a flat SSP :class:`System`."""

    def __init__(self, system: System, parameters: dict[str, float] | None = None,
                 logger: Callable[[str, int, str, str], None] | None = None):
        self.system = system
        self.logger = logger
        names = [c.name for c in system.components]
        if len(set(names)) != len(names):
            raise SSPError("duplicate component names")
        if not names:
            raise SSPError(f"system {system.name!r} has no components")
        self.units: list[_Unit] = []
        md_cache: dict[Path, object] = {}
        for comp in system.components:
            path = component_path(system, comp)
            if path not in md_cache:
                try:
                    md_cache[path] = read_model_description(str(path), validate=False)
                except Exception as e:
                    raise SSPError(f"component {comp.name!r}: cannot read modelDescription of "
                                   f"{comp.source}: {e}") from e
            md = md_cache[path]
            if md.fmiVersion != "2.0":
                raise SSPError(f"component {comp.name!r}: FMI version {md.fmiVersion} is not supported")
            if md.coSimulation is None:
                raise SSPError(f"component {comp.name!r}: FMU does not support co-simulation")
            self.units.append(_Unit(comp, md, path))
        self._by_name = {u.name: u for u in self.units}

        # resolve connector types against the model descriptions
        for u in self.units:
            for c in u.comp.connectors:
                v = u.vars.get(c.name)
                if v is None:
                    raise SSPError(f"component {u.name!r}: connector {c.name!r} is not a variable of "
                                   f"the FMU {u.comp.source}")
                vtype = "Integer" if v.type == "Enumeration" else v.type
                ctype = "Integer" if c.type == "Enumeration" else c.type
                if ctype is not None and ctype != vtype:
                    raise SSPError(f"component {u.name!r}: connector {c.name!r} declared {c.type} "
                                   f"but the FMU variable is {v.type}")
                u.conn_types[c.name] = vtype
        for conn in system.connections:
            a = self._by_name[conn.start_element].conn_types[conn.start_connector]
            b = self._by_name[conn.end_element].conn_types[conn.end_connector]
            if a != b:
                raise SSPError(f"connection {conn}: type mismatch ({a} -> {b})")
            if a == "String":
                raise SSPError(f"connection {conn}: String connections are not supported")

        # parameter values: SSD bindings, then overrides
        self.parameter_values: dict[str, dict[str, object]] = {
            u.name: dict(u.comp.parameter_values) for u in self.units}
        for key, value in (parameters or {}).items():
            cname, vname = _split_override(key, names)
            self.parameter_values[cname][vname] = value
        for u in self.units:
            for vname, value in self.parameter_values[u.name].items():
                self._check_parameter(u, vname, value)

        self.order: list[str] = self.topological_order()

    # ------------------------------------------------------------------ helpers
    def _line_delays(self, max_step: float) -> dict[str, float]:
        """Adaptive master: the delays T_line of the transmission-line components (those at an end
        of an org.hydroleg.delay-line connection with a T_line parameter).  A line whose T_line is 0
        (its delay is the communication step, for fixed-step masters) gets T_line = max_step for
        the run: under a varying step its delay stays fixed (the component keeps the waves it
        received, components/common/hl_line.h).  Returns {component: T_line}."""
        ends = {e for c in self.system.connections if c.delay_line
                for e in (c.start_element, c.end_element)}
        out = {}
        for name in sorted(ends):
            u = self._by_name[name]
            if "T_line" not in u.vars or not self.parameter_values[name].get("tlm", False):
                continue
            T = float(self.parameter_values[name].get("T_line", u.vars["T_line"].start or 0.0))
            out[name] = T if T > 0.0 else float(max_step)
        return out

    def _check_parameter(self, u: _Unit, vname: str, value):
        v = u.vars.get(vname)
        if v is None:
            raise SSPError(f"component {u.name!r}: unknown variable {vname!r} in parameter binding")
        if v.variability == "constant":
            raise SSPError(f"component {u.name!r}: variable {vname!r} is a constant and cannot be set")
        if v.type == "Real":
            if isinstance(value, str):
                raise SSPError(f"component {u.name!r}: variable {vname!r} is Real, got {value!r}")
        elif v.type in _INT_TYPES:
            if isinstance(value, str) or (isinstance(value, float) and not value.is_integer()):
                raise SSPError(f"component {u.name!r}: variable {vname!r} is {v.type}, got {value!r}")
        elif v.type == "Boolean":
            if not isinstance(value, (bool, int)) or value not in (0, 1, True, False):
                raise SSPError(f"component {u.name!r}: variable {vname!r} is Boolean, got {value!r}")
        elif v.type == "String":
            if not isinstance(value, str):
                raise SSPError(f"component {u.name!r}: variable {vname!r} is String, got {value!r}")

    def feedthrough(self, u: _Unit) -> dict[str, set[str] | None]:
        """Output name -> the input names it depends on directly, from the FMU's
        ModelStructure <Outputs> ``dependencies`` (None: the attribute is absent, the
        dependency is not declared)."""
        out: dict[str, set[str] | None] = {}
        for unk in u.md.outputs or []:
            deps = unk.dependencies
            out[unk.variable.name] = (None if deps is None else
                                      {d.name for d in deps if d.causality == "input"})
        return out

    def algebraic_loops(self) -> list[list[str]]:
        """Algebraic loops of the connection graph: cycles in which every FMU's output
        depends directly (declared ModelStructure dependencies) on the input the cycle
        enters it by.  Each loop is the list of its component names in SSD order.
        Outputs without a ``dependencies`` attribute count as not feeding through
        (undeclared: the cycle is broken as any other, see topological_order)."""
        succ: dict[tuple[str, str], list[tuple[str, str]]] = collections.defaultdict(list)
        for conn in self.system.connections:
            src = self._by_name[conn.start_element].comp.connector(conn.start_connector)
            if src.kind == "output":
                succ[(conn.start_element, conn.start_connector)].append(
                    (conn.end_element, conn.end_connector))
        for u in self.units:
            for oname, deps in self.feedthrough(u).items():
                for iname in deps or ():
                    succ[(u.name, iname)].append((u.name, oname))
        # strongly connected components (iterative Tarjan) of the port graph
        index: dict = {}
        low: dict = {}
        on_stack: set = set()
        stack: list = []
        sccs: list[list[tuple[str, str]]] = []
        counter = 0
        nodes = list(succ) + [w for vs in list(succ.values()) for w in vs]
        for root in nodes:
            if root in index:
                continue
            work = [(root, iter(succ.get(root, ())))]
            index[root] = low[root] = counter
            counter += 1
            stack.append(root)
            on_stack.add(root)
            while work:
                v, it = work[-1]
                for w in it:
                    if w not in index:
                        index[w] = low[w] = counter
                        counter += 1
                        stack.append(w)
                        on_stack.add(w)
                        work.append((w, iter(succ.get(w, ()))))
                        break
                    if w in on_stack:
                        low[v] = min(low[v], index[w])
                else:
                    work.pop()
                    if work:
                        low[work[-1][0]] = min(low[work[-1][0]], low[v])
                    if low[v] == index[v]:
                        comp = []
                        while True:
                            w = stack.pop()
                            on_stack.discard(w)
                            comp.append(w)
                            if w == v:
                                break
                        if len(comp) > 1 or v in succ.get(v, ()):
                            sccs.append(comp)
        pos = {u.name: i for i, u in enumerate(self.units)}
        return [sorted({c for c, _ in comp}, key=pos.__getitem__) for comp in sccs]

    def topological_order(self) -> list[str]:
        """Kahn's algorithm over the component graph; cycles are broken by SSD order;
        components annotated as sampled first (see below).

        Only cycles without direct feedthrough can be broken (each FMU in it then
        sees one input a step late, which is what Gauss-Seidel does with any
        cycle); an algebraic loop (see algebraic_loops) has no such order, and
        run(master="gauss-seidel") refuses it by name."""
        names = [u.name for u in self.units]
        pos = {n: i for i, n in enumerate(names)}
        succ: dict[str, set[str]] = {n: set() for n in names}
        ft_pred: dict[str, set[str]] = {n: set() for n in names}  # a -> b enters b's feedthrough
        fed = {u.name: {i for deps in self.feedthrough(u).values() for i in deps or ()}
               for u in self.units}
        for conn in self.system.connections:
            src = self._by_name[conn.start_element].comp.connector(conn.start_connector)
            if src.kind != "output":
                continue  # parameters are constant after initialization
            if conn.start_element != conn.end_element:
                succ[conn.start_element].add(conn.end_element)
                if conn.end_connector in fed[conn.end_element]:
                    ft_pred[conn.end_element].add(conn.start_element)
        indeg = {n: 0 for n in names}
        for a in names:
            for b in succ[a]:
                indeg[b] += 1
        remaining = set(names)
        order: list[str] = []
        while remaining:
            ready = [n for n in remaining if indeg[n] == 0]
            if not ready:  # a cycle: break it where no direct feedthrough is waiting
                ready = [n for n in remaining if not (ft_pred[n] & remaining)]
            pick = min(ready or remaining, key=pos.__getitem__)
            remaining.discard(pick)
            order.append(pick)
            for b in succ[pick]:
                if b in remaining:
                    indeg[b] -= 1
        # Sampled-data components (SSD annotation org.hydroleg.sampled) step first, in this
        # order among themselves: a digital controller samples its inputs at the START of the
        # step, so it must see its producers' values at t, not the t + h values they publish
        # after their own step; its output (a sample held over the step) then reaches the
        # components stepped after it within the same step, as in the monolithic system.
        # Kept in place when a non-sampled component feeds it through directly.
        sampled = {u.name for u in self.units if u.comp.sampled and not (ft_pred[u.name] - {
            v.name for v in self.units if v.comp.sampled})}
        return [n for n in order if n in sampled] + [n for n in order if n not in sampled]

    def _make_callbacks(self, u: _Unit) -> fmi2CallbackFunctions:
        user_logger = self.logger

        by_name = self._by_name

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
                if user_logger is not None:
                    user_logger(w.name, status, cat, msg)
            except Exception:  # never propagate into the FMU
                pass

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        if _addLoggerProxy is not None:
            _addLoggerProxy(byref(cb))
        u._log_fn = log  # keep alive
        return cb

    def _enable_status_logging(self, u: _Unit, t: float, result_fn):
        """Instances are created with loggingOn=False; if the FMU declares the standard
        per-status log categories (logStatusWarning/Discard/Error/Fatal) enable just those,
        so that error messages reach the callback without any chatty debug output."""
        cats = [c.name for c in (u.md.logCategories or []) if c.name in _STATUS_CATEGORIES]
        if not cats:
            return
        arr = (fmi2String * len(cats))(*[c.encode("utf-8") for c in cats])
        st = _fmi.functions(u.fmu)["fmi2SetDebugLogging"](u.handle, 1, len(cats), arr)
        self._check(u, "fmi2SetDebugLogging", st, t, result_fn)

    def _fail(self, u: _Unit, function: str, status: int, t: float, result_fn) -> CosimError:
        if status >= _FMI2_ERROR:
            u.failed_hard = True
        log = list(u.logs)
        msg = f"component {u.name!r}: {function} returned {status_name(status)} at t={t!r}"
        if log:
            msg += "; last FMU log messages:\n  " + "\n  ".join(log)
        return CosimError(msg, result=result_fn(), component=u.name, function=function,
                          status=status, time=t, log=log)

    def _check(self, u: _Unit, function: str, status: int, t: float, result_fn):
        if status > _FMI2_WARNING:
            raise self._fail(u, function, status, t, result_fn)

    def _set_parameter(self, u: _Unit, vname: str, value, t: float, result_fn):
        v = u.vars[vname]
        vr = (fmi2ValueReference * 1)(v.valueReference)
        f = _fmi.functions(u.fmu)
        if v.type == "Real":
            fn, st = "fmi2SetReal", f["fmi2SetReal"](u.handle, vr, 1, (fmi2Real * 1)(float(value)))
        elif v.type in _INT_TYPES:
            fn, st = "fmi2SetInteger", f["fmi2SetInteger"](u.handle, vr, 1, (fmi2Integer * 1)(int(value)))
        elif v.type == "Boolean":
            fn, st = "fmi2SetBoolean", f["fmi2SetBoolean"](u.handle, vr, 1, (fmi2Boolean * 1)(1 if value else 0))
        else:
            fn, st = "fmi2SetString", f["fmi2SetString"](u.handle, vr, 1,
                                                          (fmi2String * 1)(str(value).encode("utf-8")))
        if st > _FMI2_WARNING:
            err = self._fail(u, fn, st, t, result_fn)
            raise CosimError(f"{err} (setting parameter {u.name}.{vname} = {value!r})",
                             result=err.result, component=u.name, function=fn, status=st, time=t,
                             log=err.log)

    # ---------------------------------------------------------------------- run
    def run(self, stop_time: float, step_size: float, master: str = "jacobi", start_time: float = 0.0,
            recorder: Recorder | None = None, order: list[str] | None = None,
            multipliers: dict[str, int] | None = None, rtol: float | None = None,
            atol: float | None = None, max_iterations: int = 30, min_step: float | None = None,
            max_step: float | None = None) -> Result:
        """Co-simulation at a fixed communication step (or on the adaptive master's grid).

        master: "jacobi", "gauss-seidel" (in topological_order; an algebraic loop,
        see algebraic_loops, raises AlgebraicLoopError naming its components),
        or "multirate" = Jacobi in which component i
        steps only at every m_i-th communication point, over m_i steps (m_i from its
        SSD annotation org.hydroleg.multirate, overridden by ``multipliers``), and
        publishes its outputs right after its step.  For a sampled component whose
        sample time is m_i x step_size that is the same result as single rate;
        or "iterative" = each macro step repeated from the saved FMU states
        (fmi2GetFMUstate / fmi2SetFMUstate) until every input equals, to
        atol + rtol |y|, the output at t + h it is connected to (a fixed point:
        the coupling is implicit); more than max_iterations iterations raise
        CosimError naming the worst signal (rtol, atol default 1e-8, 1e-10).
        Connections annotated org.hydroleg.delay-line (transmission lines whose
        delay is the communication step) are not iterated: they carry the
        value of the start of the step, as in Jacobi.  An iteration steps the
        FMUs in Gauss-Seidel's order (``topological_order``: components
        annotated org.hydroleg.sampled first; or ``order``), each with the
        outputs this iteration already gave; a sampled component samples at
        t, so its inputs from components stepped after it also carry their
        value at t (stats["sampled_held"]; in the HDU systems every loop runs
        through a sampled controller and iterative is Gauss-Seidel bit for
        bit).  The values that enter a non-sampled FMU stepped before their
        source are the unknowns x, and
        x = H(x) is solved by IQN-ILS (interface quasi-Newton with least
        squares, Degroote et al. 2009, as in preCICE) on the residual
        (H(x) - x) / (atol + rtol |x|): first an under-relaxed step
        (x + 0.5 (H(x) - x)), then x = H(x) + W alpha with alpha the least
        squares solution of V alpha = -r over the newest 4 secant pairs
        (differences of residuals V and of H(x) W within the step).  It
        converges where plain fixed-point iteration diverges (loop gain > 1,
        e.g. the cylinder friction slope x h / mass of the leg systems, about
        1.1); Integer / Boolean couplings are iterated plainly.  A step where
        the change then does not halve for 5 iterations while every iterated
        signal agrees with its input to 1e-3 of its magnitude (its largest so
        far) is accepted: the iteration has stalled at the FMUs' noise floor
        (an FMU with an adaptive integrator moves its outputs by its solver
        tolerance when its inputs move by less) or at a discontinuity of the
        coupled map (a switching law, where H(x) jumps across x; tested with
        one in tests/test_masters_analytic.py); counted in stats["stalled"]
        with the worst change and signals (stalled_worst, stalled_on) and
        warned once per run.  Result.stats
        holds iterations (total), max_iterations_used, delay_lines,
        sampled_held, iterated_signals, stalled;
        or "adaptive" = error-controlled Jacobi macro steps with rejection and
        rollback (fmi2GetFMUstate / fmi2SetFMUstate), see below.

        Adaptive master.  ``step_size`` is the output interval and the
        communication grid: results are recorded at start_time + k step_size
        (the same rows as the fixed-step masters) and no macro step crosses a
        grid point, so a sampled controller whose sample time is a multiple of
        step_size always samples at a communication point, with fresh inputs.
        Inside each interval the macro step H adapts within
        [min_step, max_step] (defaults 1e-3 x step_size and step_size; max_step
        may not exceed step_size); the first H is max_step, later ones carry
        over from the controller, and a step that would leave a sliver before
        the next grid point is split into two equal ones.  Step doubling: from
        the states saved at t, one Jacobi step of H (outputs y_H), roll back,
        two Jacobi steps of H/2 (outputs y_H/2, kept if accepted).  Error over
        the connected Real outputs (the coupling signals):
            err = max_i |y_H,i - y_H/2,i| / (atol + rtol max(|y_H/2,i|, peak_i)),
        peak_i = largest |y_i| at accepted points so far (so that the zero
        crossings of an oscillating signal do not ask for tiny steps; atol is
        in each signal's own unit).  err <= 1 accepts; otherwise (also when an
        output is non-finite) the FMUs are rolled back to t and H shrinks.
        Controller H_new = H clamp(0.9 err^(-1/2), 0.2, 2): with the inputs
        held (zero-order hold), the coupling error of one step in the states is
        O(H^2) (the input error O(H) integrated over H), the global one O(H);
        step doubling estimates the O(H^2) term, hence exponent -1/(1+1).
        Outputs with direct feedthrough carry an O(H) error, for which the
        exponent under-corrects: one more rejection, never an oscillation.
        At min_step with err > 1 the step is accepted and counted
        (stats["forced"], one RuntimeWarning per run): a discontinuity inside
        a step (a source jumping between grid points) would otherwise stop the
        run; a non-finite output at min_step raises CosimError.  An error that
        does not fall when H shrinks (twice in a row less than with sqrt of the
        step ratio, i.e. an empirical order below 1/2) is no step-size error
        either: typically a sampled controller's output jumps at a grid point
        and a component passes it on within the step (the compensator), which
        y_H sees a step later than y_H/2 whatever H; such a step is accepted
        and counted (stats["stalled"], warned).  After a step accepted above
        tolerance the next H is the first one tried at that point (or twice the
        accepted one), so that an unmeetable error does not pin H at min_step.
        Multipliers are not used; each Jacobi attempt runs in the C hot loop (ssp/kernel) when the
        fixed-step masters would (no Integer/Boolean connections).
        Transmission lines (the components at the ends of org.hydroleg.delay-line
        connections, ServoValve / AsymmetricCylinder with tlm = true): a line
        whose T_line is 0 takes the communication step as its delay, which
        would vary here; for the run it gets the fixed delay T_line = max_step
        (its Zc unchanged, as in a fixed-step run at max_step), and the
        components interpolate the waves they received over that delay
        (components/common/hl_line.h).  Steps then stay within
        [T_line / 32, T_line] (the default min_step there is T_line / 16; a
        line keeps 127 FMU steps of history and a step H is judged by two
        FMU steps of H / 2); a max_step above a given T_line or a min_step
        below T_line / 32 is a ValueError.
        ``Result.stats`` holds accepted, rejected, forced, stalled,
        do_steps, h_min, h_max (of accepted steps), line_delay (the lines'
        T_line, or None), the tolerances and
        ``limiting``: the coupling signals that most often had the largest error
        in rejected or forced steps, with their counts.
        """
        master = canonical(master)
        mult = {c.name: c.step_multiplier for c in self.system.components}
        for name, m in (multipliers or {}).items():
            if name not in mult:
                raise ValueError(f"multiplier for unknown component {name!r}")
            if not (isinstance(m, int) and m >= 1):
                raise ValueError(f"multiplier of {name!r} must be an integer >= 1, got {m!r}")
            mult[name] = m
        if not (step_size > 0 and math.isfinite(step_size)):
            raise ValueError(f"step_size must be positive and finite, got {step_size!r}")
        if not (math.isfinite(start_time) and math.isfinite(stop_time)) or stop_time < start_time:
            raise ValueError(f"invalid time range [{start_time!r}, {stop_time!r}]")
        n_steps = int(round((stop_time - start_time) / step_size))
        if abs(start_time + n_steps * step_size - stop_time) > 1e-9 * max(1.0, abs(stop_time)):
            raise ValueError(f"(stop_time - start_time) = {stop_time - start_time!r} is not a multiple "
                             f"of step_size {step_size!r}")
        names = [u.name for u in self.units]
        rtol_d, atol_d = _TOLERANCES.get(master, (1e-8, 1e-10))
        rtol = rtol_d if rtol is None else float(rtol)
        atol = atol_d if atol is None else float(atol)
        if not (rtol >= 0 and atol >= 0 and rtol + atol > 0 and math.isfinite(rtol + atol)):
            raise ValueError(f"rtol, atol must be finite, >= 0 and not both 0, got {rtol!r}, {atol!r}")
        if master == "adaptive":
            max_step = float(step_size if max_step is None else max_step)
            line_delay = self._line_delays(max_step)
            T_min = min(line_delay.values()) if line_delay else None
            if min_step is None:   # with transmission lines: T_line / 16 (their history, below)
                min_step = max(1e-3 * step_size, T_min / 16) if line_delay else 1e-3 * step_size
            min_step = float(min_step)
            if not (0 < min_step <= max_step and math.isfinite(max_step)):
                raise ValueError(f"adaptive master: need 0 < min_step <= max_step, got {min_step!r}, {max_step!r}")
            if max_step > step_size * (1 + 1e-12):
                raise ValueError(f"adaptive master: max_step {max_step!r} exceeds step_size {step_size!r}, "
                                 "the output interval and communication grid: use a larger step_size")
            if line_delay and max_step > T_min * (1 + 1e-9):
                raise ValueError(f"adaptive master: max_step {max_step!r} exceeds the delay T_line = {T_min!r} "
                                 "of a transmission line: steps up to the line delay only")
            # a step H is judged by two FMU steps of H/2 (step doubling), and a line keeps the
            # waves of _LINE_HISTORY - 1 FMU steps within its delay: H >= T_line / 32 leaves room
            if line_delay and min_step < T_min / _LINE_MIN_STEP_DIV * (1 - 1e-9):
                raise ValueError(f"adaptive master: min_step {min_step!r} is below T_line / {_LINE_MIN_STEP_DIV} = "
                                 f"{T_min / _LINE_MIN_STEP_DIV!r}: a transmission line keeps the waves of "
                                 f"{_LINE_HISTORY - 1} FMU steps (half steps of the adaptive master) within its delay")
        elif min_step is not None or max_step is not None:
            raise ValueError(f"min_step / max_step apply to the adaptive master, not to {master!r}")
        if master != "adaptive":
            line_delay = {}
        if master in ("iterative", "adaptive"):
            lacking = [u.name for u in self.units if not u.md.coSimulation.canGetAndSetFMUstate]
            if lacking:
                raise ValueError(f"{master} master: {', '.join(lacking)} cannot get and set its FMU state")
        if master == "gauss-seidel":
            loops = self.algebraic_loops()
            if loops:
                desc = "; ".join(" -> ".join(f"'{c}'" for c in lp + lp[:1]) for lp in loops)
                raise AlgebraicLoopError(
                    f"gauss-seidel: algebraic loop (direct feedthrough declared in every FMU of the "
                    f"cycle) through components {desc}: a sequential master cannot order it; use "
                    f"--master iterative (fixed point) or jacobi", loops)
        if master in ("jacobi", "multirate", "adaptive"):
            run_order = list(names) if order is None else list(order)
        else:
            run_order = self.topological_order() if order is None else list(order)
        if sorted(run_order) != sorted(names) or len(set(run_order)) != len(names):
            raise ValueError(f"order must be a permutation of the component names {names}, got {run_order}")
        self.order = run_order
        units = [self._by_name[n] for n in run_order]
        recorder = recorder or Recorder()

        # ---------------------------------------------------------- signal layout
        # signals = [outputs of all FMUs | inputs of all FMUs]; per FMU the Real
        # outputs (and Real connected inputs) are contiguous so that fmi2GetReal /
        # fmi2SetReal can read/write the numpy memory directly.
        slot: dict[tuple[str, str], int] = {}
        n = 0
        for u in self.units:  # outputs, SSD order
            c_out = [c for c in u.comp.connectors if c.kind == "output"]
            u.real_out = [c.name for c in c_out if u.conn_types[c.name] == _REAL]
            u.other_out = [c.name for c in c_out if u.conn_types[c.name] in _INT_TYPES + ("Boolean",)]
            u.out_start = n
            for cname in u.real_out + u.other_out:
                slot[(u.name, cname)] = n
                n += 1
        # constant sources (parameter / calculatedParameter connectors feeding inputs)
        const_src: dict[str, list[str]] = {u.name: [] for u in self.units}
        for conn in self.system.connections:
            k = (conn.start_element, conn.start_connector)
            if k not in slot:
                slot[k] = n
                n += 1
                const_src[conn.start_element].append(conn.start_connector)
        n_out_region = n
        feeds = {(c.end_element, c.end_connector): (c.start_element, c.start_connector)
                 for c in self.system.connections}
        for u in self.units:  # inputs
            c_in = [c.name for c in u.comp.connectors if c.kind == "input"
                    and u.conn_types[c.name] != "String"]
            conn_in = [c for c in c_in if (u.name, c) in feeds]
            u.real_in = [c for c in conn_in if u.conn_types[c] == _REAL]
            u.other_in = [c for c in conn_in if u.conn_types[c] != _REAL]
            u.free_in = [c for c in c_in if (u.name, c) not in feeds]
            u.in_start = n
            for cname in u.real_in + u.other_in + u.free_in:
                slot[(u.name, cname)] = n
                n += 1
        n_signals = n
        columns, perm = [], []
        for u in self.units:
            for c in u.comp.connectors:
                if c.kind in _RECORDED_KINDS and u.conn_types[c.name] != "String":
                    columns.append(f"{u.name}.{c.name}")
                    perm.append(slot[(u.name, c.name)])
        perm_a = np.asarray(perm, dtype=np.intp)

        # Gauss-Seidel feeds a delay line (org.hydroleg.delay-line) the value of the start of the
        # step, as Jacobi does: a copy of the outputs at t after the signals ([..| held]).  Else
        # the component stepped second would see the line's wave without delay (the line then
        # holds half its oil: its one-way delays are 0 and h instead of h and h)
        held_in = ({(c.end_element, c.end_connector) for c in self.system.connections if c.delay_line}
                   if master == "gauss-seidel" else set())
        hold_off, n_hold = max(n_signals, 1), (n_out_region if held_in else 0)
        signals = np.zeros(hold_off + n_hold, dtype=np.float64)
        out_region = signals[:max(n_out_region, 1)]
        base = signals.ctypes.data
        dptr = POINTER(c_double)

        def vr_array(u, cnames):
            return (fmi2ValueReference * max(len(cnames), 1))(*[u.vars[c].valueReference for c in cnames])

        for u in self.units:
            u.n_real_out = len(u.real_out)
            u.out_vr = vr_array(u, u.real_out)
            u.out_ptr = ctypes.cast(base + 8 * u.out_start, dptr)
            u.out_view = signals[u.out_start:u.out_start + u.n_real_out]
            u.out_zero = np.zeros(u.n_real_out)
            u.n_real_in = len(u.real_in)
            u.in_vr = vr_array(u, u.real_in)
            u.in_idx = np.asarray([slot[feeds[(u.name, c)]] + (hold_off if (u.name, c) in held_in else 0)
                                   for c in u.real_in], dtype=np.intp)
            u.in_buf = signals[u.in_start:u.in_start + u.n_real_in]
            u.in_ptr = ctypes.cast(base + 8 * u.in_start, dptr)
            # slow paths (Integer / Boolean, constant sources, unconnected inputs)
            u.other_out_spec = [(c, u.vars[c], slot[(u.name, c)]) for c in u.other_out]
            u.other_in_spec = [(c, u.vars[c], slot[(u.name, c)], slot[feeds[(u.name, c)]])
                               for c in u.other_in]
            u.const_spec = [(c, u.vars[c], slot[(u.name, c)]) for c in const_src[u.name]]
            u.free_in_spec = [(c, u.vars[c], slot[(u.name, c)]) for c in u.free_in]
        if any(np.shares_memory(out_region, u.in_buf) for u in self.units if u.n_real_in):
            raise AssertionError("internal error: signal layout overlap")  # pragma: no cover

        every = max(1, int(getattr(recorder, "every", 1)))
        on_row = getattr(recorder, "on_row", None)
        rec = recorder.allocate(columns, n_steps // every + 1)
        rows_done = [0]

        def result_fn():
            recorder.n_rows = rows_done[0]
            return recorder.result(rows_done[0], _time.perf_counter() - t_wall0)

        def record(k, t):
            if k % every:
                return
            row = rec[k // every]
            row[0] = t
            np.take(signals, perm_a, out=row[1:], mode="clip")
            rows_done[0] = k // every + 1
            if on_row is not None:
                on_row(t, row)

        def get_slow(u, spec, t, fn_real="fmi2GetReal"):
            f = _fmi.functions(u.fmu)
            for cname, v, s in spec:
                vr = (fmi2ValueReference * 1)(v.valueReference)
                if v.type == _REAL:
                    buf, fn = (fmi2Real * 1)(), "fmi2GetReal"
                elif v.type == "Boolean":
                    buf, fn = (fmi2Boolean * 1)(), "fmi2GetBoolean"
                else:
                    buf, fn = (fmi2Integer * 1)(), "fmi2GetInteger"
                st = f[fn](u.handle, vr, 1, buf)
                if st > _FMI2_WARNING:
                    raise self._fail(u, fn, st, t, result_fn)
                val = float(buf[0])
                if not math.isfinite(val):
                    raise nonfinite(u, cname, val, t)
                signals[s] = val

        def set_slow(u, t):
            f = _fmi.functions(u.fmu)
            for cname, v, s, src in u.other_in_spec:
                val = signals[src]
                signals[s] = val
                vr = (fmi2ValueReference * 1)(v.valueReference)
                if v.type == "Boolean":
                    st, fn = f["fmi2SetBoolean"](u.handle, vr, 1, (fmi2Boolean * 1)(1 if val else 0)), "fmi2SetBoolean"
                else:
                    st, fn = f["fmi2SetInteger"](u.handle, vr, 1, (fmi2Integer * 1)(int(val))), "fmi2SetInteger"
                if st > _FMI2_WARNING:
                    raise self._fail(u, fn, st, t, result_fn)

        def nonfinite(u, cname, val, t):
            return CosimError(f"component {u.name!r}: output {u.name}.{cname} is {val!r} at t={t!r}",
                              result=result_fn(), component=u.name, function="fmi2GetReal",
                              status=None, time=t, log=list(u.logs))

        def check_outputs(u, t):
            if u.n_real_out and u.out_view.dot(u.out_zero) != 0.0:
                for cname, val in zip(u.real_out, u.out_view.tolist()):
                    if not math.isfinite(val):
                        raise nonfinite(u, cname, val, t)

        def get_outputs(u, t):
            if u.n_real_out:
                st = _fmi.functions(u.fmu)["fmi2GetReal"](u.handle, u.out_vr, u.n_real_out, u.out_ptr)
                if st > _FMI2_WARNING:
                    raise self._fail(u, "fmi2GetReal", st, t, result_fn)
                check_outputs(u, t)
            if u.other_out_spec:
                get_slow(u, u.other_out_spec, t)

        def set_inputs(u, t):
            if u.n_real_in:
                np.take(signals, u.in_idx, out=u.in_buf, mode="clip")
                st = _fmi.functions(u.fmu)["fmi2SetReal"](u.handle, u.in_vr, u.n_real_in, u.in_ptr)
                if st > _FMI2_WARNING:
                    raise self._fail(u, "fmi2SetReal", st, t, result_fn)
            if u.other_in_spec:
                set_slow(u, t)

        t_wall0 = _time.perf_counter()
        t = start_time
        # inf * 0 in the finiteness probe is meant to give nan: no warning for it
        np_err = np.seterr(invalid="ignore")
        try:
            # ------------------------------------------------------ instantiate
            for u in self.units:
                u.logs.clear()
                u.instantiated = u.initialized = u.failed_hard = False
                try:
                    unzipdir = _extracted(u.fmu_path)
                    u.fmu = FMU2Slave(guid=u.md.guid, unzipDirectory=str(unzipdir),
                                      modelIdentifier=u.md.coSimulation.modelIdentifier,
                                      instanceName=u.name)
                except Exception as e:
                    u.fmu = None
                    raise CosimError(f"component {u.name!r}: cannot load FMU {u.comp.source}: {e}",
                                     result=result_fn(), component=u.name) from e
                try:
                    u.fmu.instantiate(loggingOn=False, callbacks=self._make_callbacks(u))
                except Exception as e:
                    raise CosimError(f"component {u.name!r}: fmi2Instantiate failed: {e}"
                                     + ("; last FMU log messages:\n  " + "\n  ".join(u.logs) if u.logs else ""),
                                     result=result_fn(), component=u.name, function="fmi2Instantiate",
                                     time=t, log=list(u.logs)) from e
                u.handle = u.fmu.component
                u.instantiated = True
                self._enable_status_logging(u, t, result_fn)
            # --------------------------------------------------- initialization
            for u in self.units:
                f = _fmi.functions(u.fmu)
                self._check(u, "fmi2SetupExperiment",
                            f["fmi2SetupExperiment"](u.handle, 0, 0.0, float(start_time), 0, 0.0), t, result_fn)
                self._check(u, "fmi2EnterInitializationMode",
                            f["fmi2EnterInitializationMode"](u.handle), t, result_fn)
                values = self.parameter_values[u.name]
                if u.name in line_delay:   # adaptive master: the lines' fixed delay (_line_delays)
                    values = {**values, "T_line": line_delay[u.name]}
                for vname, value in values.items():
                    self._set_parameter(u, vname, value, t, result_fn)
            # Initial exchange inside initialization mode (FMI 2.0 lets a master
            # get outputs and set inputs there), repeated until the connected
            # values stop changing: every FMU leaves initialization with inputs
            # consistent with the outputs at t0 they are connected to, as in
            # OSP libcosim.  At most one pass per FMU plus one (a chain of
            # direct feedthrough settles in that many; a loop that does not
            # settle keeps the last pass, to be resolved by the first step).
            def exchange():   # every output (and constant source) to the inputs it feeds
                for u in self.units:
                    get_outputs(u, t)
                    get_slow(u, u.const_spec, t)
                    get_slow(u, u.free_in_spec, t)
                if n_hold:
                    signals[hold_off:] = out_region
                for u in units:
                    set_inputs(u, t)

            for it in range(len(self.units) + 1):
                before = signals.copy()
                exchange()
                if it and np.array_equal(signals, before):
                    break
            for u in self.units:
                self._check(u, "fmi2ExitInitializationMode",
                            _fmi.functions(u.fmu)["fmi2ExitInitializationMode"](u.handle), t, result_fn)
                u.initialized = True
            exchange()
            record(0, t)

            # ---------------------------------------------------------- hot loop
            plan = [(u, u.handle, _fmi.functions(u.fmu)["fmi2SetReal"], _fmi.functions(u.fmu)["fmi2DoStep"],
                     _fmi.functions(u.fmu)["fmi2GetReal"], u.n_real_in, u.in_idx, u.in_buf, u.in_vr, u.in_ptr,
                     u.n_real_out, u.out_vr, u.out_ptr, u.out_view, u.out_zero,
                     bool(u.other_in_spec), bool(u.other_out_spec)) for u in units]
            take = np.take
            h = float(step_size)
            gs = master == "gauss-seidel"
            multirate = master == "multirate"
            iterative = master == "iterative"
            adaptive = master == "adaptive"
            fmu_states = [fmi2FMUstate() for _ in units] if iterative or adaptive else []

            def save_states(t):
                for p, st_ in zip(plan, fmu_states):
                    rc = _fmi.functions(p[0].fmu)["fmi2GetFMUstate"](p[1], ctypes.byref(st_))
                    if rc > 1:
                        raise self._fail(p[0], "fmi2GetFMUstate", rc, t, result_fn)

            def restore_states(t):
                for p, st_ in zip(plan, fmu_states):
                    rc = _fmi.functions(p[0].fmu)["fmi2SetFMUstate"](p[1], st_)
                    if rc > 1:
                        raise self._fail(p[0], "fmi2SetFMUstate", rc, t, result_fn)

            def free_states():
                for p, st_ in zip(plan, fmu_states):
                    if st_:
                        _fmi.functions(p[0].fmu)["fmi2FreeFMUstate"](p[1], ctypes.byref(st_))
            plan_mult = [mult[u.name] if multirate else 1 for u in units]
            if multirate:
                for u, m in zip(units, plan_mult):
                    if n_steps % m:
                        raise ValueError(f"multirate: {n_steps} steps are not a multiple of {u.name}'s "
                                         f"multiplier {m}")

            def set_inputs(p, t):
                u, c, setr, nin, idx, ibuf, ivr, iptr, slow_in = p[0], p[1], p[2], p[5], p[6], p[7], p[8], p[9], p[15]
                if nin:
                    take(signals, idx, out=ibuf, mode="clip")
                    st = setr(c, ivr, nin, iptr)
                    if st > 1:
                        raise self._fail(u, "fmi2SetReal", st, t, result_fn)
                if slow_in:
                    set_slow(u, t)

            def do_step(p, t, hh=h):
                st = p[3](p[1], t, hh, 1)
                if st > 1:
                    raise self._fail(p[0], "fmi2DoStep", st, t, result_fn)

            def get_outputs(p, t):
                u, c, getr, nout, ovr, optr, oview, ozero, slow_out = (p[0], p[1], p[4], p[10], p[11], p[12],
                                                                     p[13], p[14], p[16])
                if nout:
                    st = getr(c, ovr, nout, optr)
                    if st > 1:
                        raise self._fail(u, "fmi2GetReal", st, t, result_fn)
                    if oview.dot(ozero) != 0.0:
                        check_outputs(u, t)
                if slow_out:
                    get_slow(u, u.other_out_spec, t)

            def run_adaptive():
                """Step doubling with rollback on the grid start_time + k h (see run)."""
                err_slots = sorted({slot[(c.start_element, c.start_connector)]
                                    for c in self.system.connections
                                    if self._by_name[c.start_element].comp.connector(c.start_connector).kind
                                    == "output" and self._by_name[c.start_element].conn_types[
                                        c.start_connector] == _REAL})
                err_idx = np.asarray(err_slots, dtype=np.intp)
                real_out = np.asarray([s_ for u in units for s_ in range(u.out_start, u.out_start + u.n_real_out)],
                                      dtype=np.intp)
                peak = np.abs(out_region[err_idx])
                y_t = out_region.copy()
                hmin, hmax = min_step, max_step
                tiny = 1e-9 * hmin
                st_ = {"accepted": 0, "rejected": 0, "forced": 0, "stalled": 0, "do_steps": 0,
                       "h_min": math.inf, "h_max": 0.0, "rtol": rtol, "atol": atol,
                       "min_step": hmin, "max_step": hmax,
                       "line_delay": min(line_delay.values()) if line_delay else None}
                nu = len(plan)
                slot_name = {v: f"{a}.{b}" for (a, b), v in slot.items()}
                limiting: dict[str, int] = {}

                # the Jacobi step in C (ssp/kernel: the same calls, order and arithmetic) when it can
                akern = None if any(p[15] or p[16] for p in plan) else _kernel.prepare_step(units, signals, "jacobi")

                def jacobi(t0, hh):
                    if akern is not None:
                        _, fail = akern.run(t0, hh, 0, 1, 0)
                        if fail.unit >= 0 and fail.function != _kernel.FAIL_NON_FINITE:   # the caller judges
                            raise self._fail(units[fail.unit], _kernel.FUNCTIONS[fail.function], fail.status,
                                             t0 + hh if fail.function == _kernel.FAIL_GET_REAL else t0, result_fn)
                        return
                    for p in plan:
                        set_inputs(p, t0)
                    for p in plan:
                        do_step(p, t0, hh)
                    for p in plan:   # finiteness is judged by the caller
                        if p[10]:
                            rc = p[4](p[1], p[11], p[10], p[12])
                            if rc > 1:
                                raise self._fail(p[0], "fmi2GetReal", rc, t0 + hh, result_fn)
                        if p[16]:
                            get_slow(p[0], p[0].other_out_spec, t0 + hh)

                H = hmax   # the controller's proposal, carried across grid points
                t_ = start_time
                for k in range(n_steps):
                    t_next = start_time + (k + 1) * h
                    while True:
                        rem = t_next - t_
                        if H >= rem - tiny:
                            hh, land = rem, True
                        elif H > 0.5 * rem:
                            hh, land = 0.5 * rem, False   # two equal steps, no sliver
                        else:
                            hh, land = H, False
                        y_t[:] = out_region
                        save_states(t_)
                        prev_err, prev_hh, stalls, h_first = math.inf, hh, 0, hh
                        while True:
                            jacobi(t_, hh)
                            y_big = out_region[err_idx]
                            restore_states(t_)
                            out_region[:] = y_t
                            half = 0.5 * hh
                            jacobi(t_, half)
                            jacobi(t_ + half, hh - half)
                            st_["do_steps"] += 3 * nu
                            y_half = out_region[err_idx]
                            finite = bool(np.isfinite(out_region[real_out]).all())
                            if len(err_idx):
                                e = np.abs(y_big - y_half) / (atol + rtol * np.maximum(np.abs(y_half), peak))
                                err = float(e.max())
                            else:
                                err = 0.0
                            finite = finite and math.isfinite(err)
                            at_min = hh <= hmin * (1 + 1e-9)
                            # an error that does not fall with H (order < 1/2 between two tries:
                            # a jump passed through within the step) is not a step-size error
                            stalls = stalls + 1 if finite and err >= prev_err * math.sqrt(hh / prev_hh) else 0
                            if err > 1.0 and len(err_idx):   # which signal limits the step
                                worst = slot_name[err_slots[int(np.nanargmax(e)) if finite else
                                                            int(np.argmax(~np.isfinite(e)))]]
                                limiting[worst] = limiting.get(worst, 0) + 1
                            if finite and (err <= 1.0 or at_min or stalls >= 2):
                                if err > 1.0:
                                    st_["forced" if at_min else "stalled"] += 1
                                break
                            if not finite and at_min:
                                for p in plan:
                                    check_outputs(p[0], t_ + hh)
                                raise CosimError(f"adaptive master: non-finite coupling error at t={t_!r} "
                                                 f"with the minimum step {hmin!r}", result=result_fn(), time=t_)
                            st_["rejected"] += 1
                            restore_states(t_)
                            out_region[:] = y_t
                            prev_err, prev_hh = err, hh
                            f = _FMIN if not finite else min(1.0, max(_FMIN, _SAFETY * err ** -0.5))
                            hh, land = max(hmin, hh * f), False
                            H = hh
                        free_states()
                        st_["accepted"] += 1
                        st_["h_min"] = min(st_["h_min"], hh)
                        st_["h_max"] = max(st_["h_max"], hh)
                        np.maximum(peak, np.abs(y_half), out=peak)
                        f = _FMAX if err == 0.0 else min(_FMAX, max(_FMIN, _SAFETY * err ** -0.5))
                        H_new = min(hmax, max(hmin, hh * f))
                        if land and hh < H and err <= 1.0:
                            H_new = max(H_new, H)   # cut short by the grid, not by the error
                        elif err > 1.0:   # the estimate said nothing about H: back to the first try, or up
                            H_new = min(hmax, max(h_first, _FMAX * hh))
                        H = H_new
                        if land:
                            t_ = t_next
                            break
                        t_ = t_ + hh
                    record(k + 1, t_next)
                st_["limiting"] = dict(sorted(limiting.items(), key=lambda kv: -kv[1])[:5])
                if st_["forced"]:
                    warnings.warn(f"adaptive master: {st_['forced']} step(s) accepted at min_step "
                                  f"{hmin!r} with the error above tolerance", RuntimeWarning, stacklevel=3)
                if st_["stalled"]:
                    warnings.warn(f"adaptive master: {st_['stalled']} step(s) accepted with the error above "
                                  "tolerance because shrinking the step did not reduce it (a jump passed "
                                  "through within a step)", RuntimeWarning, stacklevel=3)
                return st_

            def run_iterative():
                """Implicit coupling: each macro step repeated from the FMU states saved at t
                until the iterated inputs equal the outputs at t + h; IQN-ILS (see run)."""
                n_o = n_out_region
                pos = {p[0].name: i for i, p in enumerate(plan)}
                def is_real(c):
                    return self._by_name[c.start_element].conn_types[c.start_connector] == _REAL

                def from_output(c):
                    return self._by_name[c.start_element].comp.connector(c.start_connector).kind == "output"
                # held at the value of the start of the step (not iterated): the delay lines, and the
                # Real inputs of a sampled component (org.hydroleg.sampled) from a component stepped
                # at or after it -- a digital controller samples at t, as in Gauss-Seidel, whose
                # order (sampled first) the pass uses
                sampled_held = {id(c) for c in self.system.connections
                                if from_output(c) and is_real(c) and not c.delay_line
                                and self._by_name[c.end_element].comp.sampled
                                and pos[c.end_element] <= pos[c.start_element]}
                # iterated: the other connections from an output that enter an FMU stepped before
                # (or as) their source within an iteration; the rest see this iteration's value
                it_conns = [c for c in self.system.connections if not c.delay_line and from_output(c)
                            and id(c) not in sampled_held]
                x_slots = np.asarray(sorted({slot[(c.start_element, c.start_connector)] for c in it_conns
                                             if is_real(c) and pos[c.end_element] <= pos[c.start_element]}),
                                     dtype=np.intp)
                o_slots = np.asarray(sorted({slot[(c.start_element, c.start_connector)] for c in it_conns
                                             if not is_real(c)}), dtype=np.intp)
                # Real inputs read feed = [this iteration's values | the outputs at t (delay lines)]
                feed = np.zeros(2 * max(n_o, 1))
                held_in = {(c.end_element, c.end_connector) for c in self.system.connections
                           if c.delay_line or id(c) in sampled_held}
                for c in self.system.connections:
                    if c.delay_line and not is_real(c):
                        raise SSPError(f"connection {c}: a delay line (org.hydroleg.delay-line) must be Real")
                idx_it = [np.asarray([slot[feeds[(p[0].name, cn)]] + (n_o if (p[0].name, cn) in held_in else 0)
                                      for cn in p[0].real_in], dtype=np.intp) for p in plan]
                slot_name = {v: f"{a}.{b}" for (a, b), v in slot.items()}
                y_t = np.empty(n_o)
                stalled_on: dict[str, int] = {}
                peak = np.zeros(len(x_slots))     # largest |value| of each iterated signal so far
                st_ = {"accepted": n_steps, "rejected": 0, "iterations": 0, "max_iterations_used": 0,
                       "stalled": 0, "stalled_worst": 0.0,
                       "rtol": rtol, "atol": atol, "max_iterations": max_iterations,
                       "delay_lines": sum(1 for c in self.system.connections if c.delay_line),
                       "sampled_held": len(sampled_held), "iterated_signals": len(x_slots) + len(o_slots)}

                # the pass in C (ssp/kernel, Gauss-Seidel over one step) when it can: its own signal
                # array [outputs | inputs | outputs at t], the delay lines reading the last part
                n_sig = len(signals)
                ikern = None
                if not any(p[15] or p[16] for p in plan):
                    sig2 = np.zeros(n_sig + n_o)
                    wrapped = [types.SimpleNamespace(
                        fmu=p[0].fmu, handle=p[0].handle, n_real_in=p[0].n_real_in, in_vr=p[0].in_vr,
                        in_start=p[0].in_start, n_real_out=p[0].n_real_out, out_vr=p[0].out_vr,
                        out_start=p[0].out_start,
                        in_idx=np.asarray([slot[feeds[(p[0].name, cn)]] + (n_sig if (p[0].name, cn) in held_in else 0)
                                           for cn in p[0].real_in], dtype=np.intp)) for p in plan]
                    ikern = _kernel.prepare_step(wrapped, sig2, "gauss-seidel")

                def evaluate_c(t, x, o):
                    out_region[x_slots] = x
                    sig2[:n_o] = out_region
                    sig2[n_sig:] = y_t
                    _, fail = ikern.run(t, h, 0, 1, 0)
                    signals[:] = sig2[:n_sig]
                    if fail.unit >= 0:
                        u = units[fail.unit]
                        if fail.function == _kernel.FAIL_NON_FINITE:
                            raise nonfinite(u, u.real_out[fail.slot], float(signals[u.out_start + fail.slot]), t + h)
                        raise self._fail(u, _kernel.FUNCTIONS[fail.function], fail.status,
                                         t + h if fail.function == _kernel.FAIL_GET_REAL else t, result_fn)
                    return out_region[x_slots].copy(), out_region[o_slots].copy()

                def evaluate(t, x, o):
                    """One pass over the FMUs in order from the states at t, the iterated values x, o."""
                    if ikern is not None:
                        return evaluate_c(t, x, o)
                    out_region[x_slots] = x
                    out_region[o_slots] = o
                    feed[:n_o] = out_region
                    for p, ix in zip(plan, idx_it):
                        if p[5]:
                            take(feed, ix, out=p[7], mode="clip")
                            rc = p[2](p[1], p[8], p[5], p[9])
                            if rc > 1:
                                raise self._fail(p[0], "fmi2SetReal", rc, t, result_fn)
                        if p[15]:
                            set_slow(p[0], t)
                        do_step(p, t)
                        get_outputs(p, t + h)
                        u = p[0]
                        feed[u.out_start:u.out_start + u.n_real_out] = p[13]
                    return out_region[x_slots].copy(), out_region[o_slots].copy()

                for k in range(n_steps):
                    t = start_time + k * h
                    y_t[:] = out_region
                    feed[n_o:n_o + n_o] = y_t
                    save_states(t)
                    x, o = y_t[x_slots], y_t[o_slots]    # first guess: the values at t (Jacobi)
                    dR: collections.deque = collections.deque(maxlen=_IQN_MAX_COLUMNS)   # columns of V
                    dX: collections.deque = collections.deque(maxlen=_IQN_MAX_COLUMNS)   # columns of W
                    s = r_prev = xt_prev = None
                    converged = False
                    best = math.inf
                    since_best = 0
                    np.maximum(peak, np.abs(y_t[x_slots]), out=peak)
                    for it in range(max_iterations):
                        xt, ot = evaluate(t, x, o)
                        change = np.abs(xt - x) / (atol + rtol * np.abs(xt))
                        o_change = np.where(ot == o, 0.0, np.inf)
                        if np.all(change <= 1.0) and np.all(o_change <= 1.0):
                            converged = True
                            break
                        if not np.all(np.isfinite(change)):
                            break
                        # a step the iteration cannot resolve further: the FMUs' own noise floor (an FMU
                        # with an adaptive integrator moves its outputs by its solver tolerance when its
                        # inputs move by less) or a discontinuity of the coupled map (a switching law:
                        # H(x) jumps across x).  Accepted when the change has not halved for
                        # _STALL_ITERS iterations and every iterated signal agrees with its input to
                        # _STALL_REL of its magnitude (its largest so far); counted and warned
                        c_max = float(change.max()) if len(change) else 0.0
                        if c_max < 0.5 * best:
                            best, since_best = c_max, 0
                        else:
                            since_best += 1
                        if (since_best >= _STALL_ITERS and np.all(o_change <= 1.0) and np.all(
                                np.abs(xt - x) <= _STALL_REL * np.maximum(np.abs(xt), peak))):
                            worst = slot_name.get(int(x_slots[int(np.argmax(change))]), "?")
                            st_["stalled"] += 1
                            st_["stalled_worst"] = max(st_["stalled_worst"], c_max)
                            stalled_on[worst] = stalled_on.get(worst, 0) + 1
                            converged = True
                            break
                        restore_states(t)
                        # IQN-ILS on the residual r = (H(x) - x) / s, s = atol + rtol |x| per signal
                        if s is None:
                            s = atol + rtol * np.maximum(np.abs(x), np.abs(xt))
                        r = (xt - x) / s
                        if r_prev is not None:
                            dR.append(r - r_prev)
                            dX.append(xt - xt_prev)
                        r_prev, xt_prev = r, xt
                        if dR:
                            alpha = np.linalg.lstsq(np.array(dR).T, -r, rcond=_IQN_RCOND)[0]
                            x = xt + np.array(dX).T @ alpha
                        else:
                            x = x + _IQN_OMEGA0 * (xt - x)
                        o = ot
                    if not converged:
                        allc = np.full(n_o, -np.inf)
                        allc[x_slots] = change
                        allc[o_slots] = o_change
                        allc = np.where(np.isnan(allc), np.inf, allc)
                        worst = int(np.argmax(allc))
                        raise CosimError(f"iterative master: no fixed point after {it + 1} iterations at t={t!r} "
                                         f"(largest change relative to atol + rtol |y|: "
                                         f"{slot_name.get(worst, str(worst))}, {float(allc[worst]):.3g})",
                                         result=result_fn(), time=t)
                    st_["iterations"] += it + 1
                    st_["max_iterations_used"] = max(st_["max_iterations_used"], it + 1)
                    free_states()
                    record(k + 1, start_time + (k + 1) * h)
                if st_["stalled"]:
                    st_["stalled_on"] = dict(sorted(stalled_on.items(), key=lambda kv: -kv[1])[:5])
                    warnings.warn(f"iterative master: {st_['stalled']} step(s) accepted where the iteration stalled "
                                  f"(noise floor of the FMUs or a discontinuity; change up to "
                                  f"{st_['stalled_worst']:.3g} x atol + rtol |y|, within {_STALL_REL:g} of the "
                                  f"signal; on {', '.join(st_['stalled_on'])})", RuntimeWarning, stacklevel=3)
                return st_

            # the fixed-step masters run their hot loop in C (ssp/kernel) when they can:
            # same calls, same order, same arithmetic as the Python loop below
            kern = None if adaptive or iterative else _kernel.prepare(units, plan_mult, signals, master, rec, perm_a, every,
                                   slow=any(p[15] or p[16] for p in plan),
                                   hold=(hold_off, n_hold))
            if kern is not None:
                chunk = every if on_row is not None else 2048
                k = 0
                while k < n_steps:
                    k1 = min(n_steps, k + chunk)
                    rows_done[0], fail = kern.run(start_time, h, k, k1, rows_done[0])
                    if fail.unit >= 0:
                        u = units[fail.unit]
                        t = start_time + fail.k * h
                        if fail.function == _kernel.FAIL_NON_FINITE:
                            raise nonfinite(u, u.real_out[fail.slot], float(signals[u.out_start + fail.slot]), t + h)
                        raise self._fail(u, _kernel.FUNCTIONS[fail.function], fail.status,
                                         t + h if fail.function == _kernel.FAIL_GET_REAL else t, result_fn)
                    if on_row is not None and k1 % every == 0:
                        row = rec[k1 // every]
                        on_row(float(row[0]), row)
                    k = k1
                n_loop = 0
            else:
                n_loop = 0 if adaptive or iterative else n_steps
            if adaptive:
                stats = run_adaptive()
            elif iterative:
                stats, n_loop = run_iterative(), 0
            else:
                stats = {"accepted": n_steps, "rejected": 0}
            for k in range(n_loop):
                t = start_time + k * h
                if gs:   # each FMU sees the outputs its predecessors computed in this step
                    if n_hold:   # the delay lines: the outputs at t
                        signals[hold_off:] = out_region
                    for p in plan:
                        set_inputs(p, t)
                        do_step(p, t)
                        get_outputs(p, t + h)
                elif multirate:   # Jacobi over the FMUs due at this point, each over its own step
                    due = [(p, m) for p, m in zip(plan, plan_mult) if k % m == 0]
                    for p, m in due:
                        set_inputs(p, t)
                    for p, m in due:
                        do_step(p, t, m * h)
                    for p, m in due:
                        get_outputs(p, t + h)
                else:    # Jacobi: every FMU sees the outputs of the previous communication point
                    for p in plan:
                        set_inputs(p, t)
                    for p in plan:
                        do_step(p, t)
                    for p in plan:
                        get_outputs(p, t + h)
                record(k + 1, start_time + (k + 1) * h)
            t = stop_time
            wall = _time.perf_counter() - t_wall0
            recorder.n_rows = rows_done[0]
            res = recorder.result(rows_done[0], wall)
            res.stats = dict(stats, master=master)
            return res
        finally:
            np.seterr(**np_err)
            self._free_all()

    def _free_all(self):
        for u in reversed(self.units):
            fmu = u.fmu
            if fmu is None:
                continue
            try:
                if u.instantiated:
                    if u.initialized and not u.failed_hard:
                        try:
                            _fmi.functions(fmu)["fmi2Terminate"](u.handle)
                        except Exception:
                            pass
                    try:
                        _fmi.functions(fmu)["fmi2FreeInstance"](u.handle)
                    except Exception:
                        pass
                try:
                    fmu.freeLibrary()
                except Exception:
                    pass
            finally:
                u.fmu = None
                u.handle = None
                u.instantiated = u.initialized = False


# Extracted FMUs, one folder per content (sha256) for the life of the process.  Every FMU
# instance loads the shim, pythonfmu's library (never unloaded: it owns the interpreter state)
# and its C core from its folder; a fresh folder per run would map them anew each time (about
# 18 mappings per FMU), and a long process (the test suite, `hydroleg run all`) would reach the
# kernel's limit of 65530 mappings ("failed to map segment from shared object").  The same
# content in the same folder is mapped once; instances share the libraries, not their state.
_EXTRACT_ROOT: tempfile.TemporaryDirectory | None = None
_EXTRACTED: dict[str, Path] = {}


def _extracted(fmu_path: Path) -> Path:
    global _EXTRACT_ROOT
    import hashlib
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


def simulate_ssp(path, stop_time: float | None = None, step_size: float | None = None,
                 master: str = "jacobi", parameters: dict[str, float] | None = None,
                 out_csv=None, start_time: float | None = None, logger=None,
                 multipliers: dict[str, int] | None = None, rtol: float | None = None,
                 atol: float | None = None, min_step: float | None = None,
                 max_step: float | None = None) -> Result:
    """Extract ``path`` (.ssp), read the SSD, run the co-simulation, optionally write CSV.
    rtol, atol (iterative, adaptive), min_step, max_step (adaptive): see Simulation.run."""
    with open_ssp(path) as folder:
        system = read_ssd(folder)
        de = system.default_experiment
        if start_time is None:
            start_time = de.get("startTime", 0.0)
        if stop_time is None:
            if "stopTime" not in de:
                raise ValueError("stop_time not given and no ssd:DefaultExperiment stopTime")
            stop_time = de["stopTime"]
        if step_size is None:
            if "stepSize" not in de:
                raise ValueError("step_size not given and no stepSize in ssd:DefaultExperiment")
            step_size = de["stepSize"]
        sim = Simulation(system, parameters=parameters, logger=logger)
        result = sim.run(stop_time, step_size, master=master, start_time=start_time, multipliers=multipliers,
                         rtol=rtol, atol=atol, min_step=min_step, max_step=max_step)
    if out_csv is not None:
        result.to_csv(out_csv)
    return result
