"""The one path by which the masters (in Python) move values and step the FMUs: outputs into
the signal array, the signal array into inputs, doStep, and the FMU states of the rollback
masters, through each unit's binding instance (ssp/binding).  The C loop (ssp/kernel) makes the
same calls in the same order."""
from __future__ import annotations

import ctypes
import math

import numpy as np

from ..binding import BOOLEAN, REAL, WARNING, ValueReference, kind
from .failures import Failures
from .layout import Port, SignalLayout
from .lifecycle import Unit

_WARNING = WARNING


class UnitIO:
    def __init__(self, layout: SignalLayout, failures: Failures):
        self.signals = layout.signals
        self.failures = failures

    def get_outputs(self, u: Unit, t: float, check_finite: bool = True) -> None:
        """Its outputs at ``t`` into the signal array; a non-finite one raises (unless not
        ``check_finite``: the adaptive master judges those itself)."""
        p = u.ports
        if p.n_real_out:
            st = u.instance.get_real(p.out_vr, p.out_ptr, p.n_real_out)
            if st > _WARNING:
                raise self.failures.fmi(u, u.instance.function_name("get_real"), st, t)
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
            st = u.instance.set_real(p.in_vr, p.in_ptr, p.n_real_in)
            if st > _WARNING:
                raise self.failures.fmi(u, u.instance.function_name("set_real"), st, t)
        if p.other_in_ports:
            self.set_ports(u, t)

    def do_step(self, u: Unit, t: float, h: float) -> None:
        st = u.instance.do_step(t, h)
        if st > _WARNING:
            raise self.failures.fmi(u, u.instance.function_name("do_step"), st, t)

    # ----------------------------------------------------------- one value at a time
    def get_ports(self, u: Unit, ports: list[Port], t: float) -> None:
        inst, signals = u.instance, self.signals
        for port in ports:
            v = port.var
            vr = (ValueReference * 1)(v.valueReference)
            k = kind(v.type)
            if k == REAL:
                buf, key = (ctypes.c_double * 1)(), "get_real"
            elif k == BOOLEAN:
                buf, key = (inst.BOOLEAN * 1)(), "get_boolean"
            else:
                buf, key = (inst.INTEGER * 1)(), "get_integer"
            st = getattr(inst, key)(vr, buf, 1)
            if st > _WARNING:
                raise self.failures.fmi(u, inst.function_name(key), st, t)
            val = float(buf[0])
            if not math.isfinite(val):
                raise self.failures.nonfinite(u, port.name, val, t)
            signals[port.slot] = val

    def set_ports(self, u: Unit, t: float) -> None:
        inst, signals = u.instance, self.signals
        for port in u.ports.other_in_ports:
            v = port.var
            val = signals[port.source]
            signals[port.slot] = val
            vr = (ValueReference * 1)(v.valueReference)
            if kind(v.type) == BOOLEAN:
                key, st = "set_boolean", inst.set_boolean(vr, [1 if val else 0])
            else:
                key, st = "set_integer", inst.set_integer(vr, [int(val)])
            if st > _WARNING:
                raise self.failures.fmi(u, inst.function_name(key), st, t)


class SavedStates:
    """The FMU states at the start of a step, for the masters that roll back
    (get_state / set_state / free_state: fmi2GetFMUstate ..., fmi3GetFMUState ...)."""

    def __init__(self, units: list[Unit], failures: Failures):
        self.units = units
        self.failures = failures
        self.states = [ctypes.c_void_p() for _ in units]

    def save(self, t: float) -> None:
        for u, st in zip(self.units, self.states):
            rc = u.instance.get_state(st)
            if rc > _WARNING:
                raise self.failures.fmi(u, u.instance.function_name("get_state"), rc, t)

    def restore(self, t: float) -> None:
        for u, st in zip(self.units, self.states):
            rc = u.instance.set_state(st)
            if rc > _WARNING:
                raise self.failures.fmi(u, u.instance.function_name("set_state"), rc, t)

    def free(self) -> None:
        for u, st in zip(self.units, self.states):
            if st:
                u.instance.free_state(st)
