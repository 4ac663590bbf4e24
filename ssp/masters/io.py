"""The one path by which the masters (in Python) move values and step the FMUs: outputs into
the signal array, the signal array into inputs, fmi2DoStep, and the FMU states of the
rollback masters.  The C loop (ssp/kernel) makes the same calls in the same order."""
from __future__ import annotations

import ctypes
import math

import numpy as np
from fmpy.fmi2 import fmi2Boolean, fmi2FMUstate, fmi2Integer, fmi2Real, fmi2ValueReference

from . import fmi
from .failures import Failures
from .layout import REAL, Port, SignalLayout
from .lifecycle import Unit

_WARNING = fmi.WARNING


class UnitIO:
    def __init__(self, layout: SignalLayout, failures: Failures):
        self.signals = layout.signals
        self.failures = failures

    def get_outputs(self, u: Unit, t: float, check_finite: bool = True) -> None:
        """Its outputs at ``t`` into the signal array; a non-finite one raises (unless not
        ``check_finite``: the adaptive master judges those itself)."""
        p = u.ports
        if p.n_real_out:
            st = u.fn["fmi2GetReal"](u.handle, p.out_vr, p.n_real_out, p.out_ptr)
            if st > _WARNING:
                raise self.failures.fmi(u, "fmi2GetReal", st, t)
            if check_finite:
                self.check_finite(u, t)
        if p.other_out_ports:
            self.get_ports(u, p.other_out_ports, t)

    def check_finite(self, u: Unit, t: float) -> None:
        p = u.ports
        if p.n_real_out and p.out_view.dot(p.out_zero) != 0.0:   # nan: some output is not finite
            for cname, val in zip(p.real_out, p.out_view.tolist()):
                if not math.isfinite(val):
                    raise self.failures.nonfinite(u, cname, val, t)

    def set_inputs(self, u: Unit, t: float, source: np.ndarray | None = None,
                   idx: np.ndarray | None = None) -> None:
        """Its connected inputs from the signal array (the Real ones: from ``source`` at
        ``idx`` when given, the iterative master's own array)."""
        p = u.ports
        if p.n_real_in:
            np.take(self.signals if source is None else source, p.in_idx if idx is None else idx,
                    out=p.in_buf, mode="clip")
            st = u.fn["fmi2SetReal"](u.handle, p.in_vr, p.n_real_in, p.in_ptr)
            if st > _WARNING:
                raise self.failures.fmi(u, "fmi2SetReal", st, t)
        if p.other_in_ports:
            self.set_ports(u, t)

    def do_step(self, u: Unit, t: float, h: float) -> None:
        st = u.fn["fmi2DoStep"](u.handle, t, h, 1)
        if st > _WARNING:
            raise self.failures.fmi(u, "fmi2DoStep", st, t)

    # ----------------------------------------------------------- one value at a time
    def get_ports(self, u: Unit, ports: list[Port], t: float) -> None:
        f, signals = u.fn, self.signals
        for port in ports:
            v = port.var
            vr = (fmi2ValueReference * 1)(v.valueReference)
            if v.type == REAL:
                buf, fn = (fmi2Real * 1)(), "fmi2GetReal"
            elif v.type == "Boolean":
                buf, fn = (fmi2Boolean * 1)(), "fmi2GetBoolean"
            else:
                buf, fn = (fmi2Integer * 1)(), "fmi2GetInteger"
            st = f[fn](u.handle, vr, 1, buf)
            if st > _WARNING:
                raise self.failures.fmi(u, fn, st, t)
            val = float(buf[0])
            if not math.isfinite(val):
                raise self.failures.nonfinite(u, port.name, val, t)
            signals[port.slot] = val

    def set_ports(self, u: Unit, t: float) -> None:
        f, signals = u.fn, self.signals
        for port in u.ports.other_in_ports:
            v = port.var
            val = signals[port.source]
            signals[port.slot] = val
            vr = (fmi2ValueReference * 1)(v.valueReference)
            if v.type == "Boolean":
                st, fn = f["fmi2SetBoolean"](u.handle, vr, 1, (fmi2Boolean * 1)(1 if val else 0)), "fmi2SetBoolean"
            else:
                st, fn = f["fmi2SetInteger"](u.handle, vr, 1, (fmi2Integer * 1)(int(val))), "fmi2SetInteger"
            if st > _WARNING:
                raise self.failures.fmi(u, fn, st, t)


class SavedStates:
    """The FMU states at the start of a step, for the masters that roll back
    (fmi2GetFMUstate / fmi2SetFMUstate / fmi2FreeFMUstate)."""

    def __init__(self, units: list[Unit], failures: Failures):
        self.units = units
        self.failures = failures
        self.states = [fmi2FMUstate() for _ in units]

    def save(self, t: float) -> None:
        for u, st in zip(self.units, self.states):
            rc = u.fn["fmi2GetFMUstate"](u.handle, ctypes.byref(st))
            if rc > _WARNING:
                raise self.failures.fmi(u, "fmi2GetFMUstate", rc, t)

    def restore(self, t: float) -> None:
        for u, st in zip(self.units, self.states):
            rc = u.fn["fmi2SetFMUstate"](u.handle, st)
            if rc > _WARNING:
                raise self.failures.fmi(u, "fmi2SetFMUstate", rc, t)

    def free(self) -> None:
        for u, st in zip(self.units, self.states):
            if st:
                u.fn["fmi2FreeFMUstate"](u.handle, ctypes.byref(st))
