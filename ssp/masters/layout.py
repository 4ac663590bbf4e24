"""The signal layout: every connected value of the system in one float64 array.

    signals = [outputs of all FMUs | constant sources | inputs of all FMUs | held copy]

Per FMU (in SSD order) the Real outputs are contiguous, then its Integer / Boolean outputs;
the parameters and calculated parameters that feed inputs ("constant sources") follow; then
per FMU its connected Real inputs, its other connected inputs and its unconnected inputs
(recorded, never set).  get_real / set_real (ssp/binding) read and write the numpy memory directly.
Gauss-Seidel feeds a delay line (org.hydroleg.delay-line) the value of the start of the
step, as Jacobi does: a copy of the outputs at t after the signals ("held copy").
"""
from __future__ import annotations

import ctypes
from ctypes import POINTER, c_double
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from ..binding import BOOLEAN, INTEGER, REAL, ValueReference

if TYPE_CHECKING:
    from .lifecycle import Unit
    from .simulation import Simulation

# the connectors' kinds (u.conn_types: ssp/binding/variables.py kind) moved one value at a time
_SLOW_TYPES = (INTEGER, BOOLEAN)
_RECORDED_KINDS = ("input", "output")


@dataclass
class Port:
    """A value moved one at a time (the slow path): Integer / Boolean connectors, constant
    sources, unconnected inputs."""
    name: str
    var: object                 # fmpy ScalarVariable
    slot: int                   # its place in the signal array
    source: int | None = None   # a connected input: the slot it is fed from


@dataclass
class UnitPorts:
    """One FMU's place in the signal array."""
    real_out: list[str]         # Real outputs, at signals[out_start:out_start + n_real_out]
    out_start: int
    n_real_out: int
    out_vr: ctypes.Array        # their value references
    out_ptr: object             # double* to signals[out_start]
    out_view: np.ndarray        # signals[out_start:out_start + n_real_out]
    out_zero: np.ndarray        # zeros: out_view.dot(out_zero) is nan iff an output is not finite
    real_in: list[str]          # connected Real inputs, at signals[in_start:in_start + n_real_in]
    in_start: int
    n_real_in: int
    in_vr: ctypes.Array
    in_idx: np.ndarray          # the slot feeding each Real input
    in_buf: np.ndarray          # signals[in_start:in_start + n_real_in]
    in_ptr: object              # double* to signals[in_start]
    other_out_ports: list[Port]  # Integer / Boolean outputs
    other_in_ports: list[Port]   # Integer / Boolean connected inputs
    const_ports: list[Port]      # its parameters feeding inputs
    free_in_ports: list[Port]    # unconnected inputs

    @property
    def slow(self) -> bool:
        """Needs the per-value path (Integer / Boolean connections): no C loop."""
        return bool(self.other_in_ports or self.other_out_ports)


@dataclass
class SignalLayout:
    signals: np.ndarray
    slot: dict[tuple[str, str], int]               # (component, connector) -> index in signals
    feeds: dict[tuple[str, str], tuple[str, str]]  # connected input -> its source
    n_out_region: int                              # outputs and constant sources: signals[:n_out_region]
    n_signals: int                                 # without the held copy
    hold_off: int                                  # the held copy: signals[hold_off:hold_off + n_hold]
    n_hold: int
    columns: list[str]                             # recorded connectors, "component.connector"
    perm: np.ndarray                               # their slots
    real: frozenset = frozenset()                  # the (component, connector)s of type Real
    outputs: frozenset = frozenset()               # the (component, connector)s that are outputs

    @property
    def out_region(self) -> np.ndarray:
        return self.signals[:max(self.n_out_region, 1)]

    def is_real(self, component: str, connector: str) -> bool:
        """Whether the connector is Real (else Integer / Boolean)."""
        return (component, connector) in self.real

    def is_output(self, component: str, connector: str) -> bool:
        """Whether the connector is an output (a connection's source may be a parameter too: a
        constant source)."""
        return (component, connector) in self.outputs

    def coupling_outputs(self) -> list[int]:
        """The slots of the connected Real outputs (the coupling signals), ascending."""
        return sorted({self.slot[src] for src in self.feeds.values() if src in self.real and src in self.outputs})

    @cached_property
    def slot_names(self) -> dict[int, str]:
        return {v: f"{a}.{b}" for (a, b), v in self.slot.items()}

    @classmethod
    def build(cls, sim: Simulation, held_delay_lines: bool = False) -> SignalLayout:
        """The layout of ``sim``'s units; sets each unit's ``ports``.  ``held_delay_lines``:
        the delay-line inputs read the held copy of the outputs (Gauss-Seidel)."""
        system, units = sim.system, sim.units
        slot: dict[tuple[str, str], int] = {}
        start: dict[tuple[str, str], int] = {}   # (unit, "out" / "in") -> its first slot
        for u in units:  # outputs, SSD order
            start[(u.name, "out")] = len(slot)
            for cname in sum(_outputs(u), []):
                slot[(u.name, cname)] = len(slot)
        const_src: dict[str, list[str]] = {u.name: [] for u in units}
        for conn in system.connections:   # constant sources (parameters feeding inputs)
            k = (conn.start_element, conn.start_connector)
            if k not in slot:
                slot[k] = len(slot)
                const_src[conn.start_element].append(conn.start_connector)
        n_out_region = len(slot)
        feeds = {(c.end_element, c.end_connector): (c.start_element, c.start_connector)
                 for c in system.connections}
        for u in units:  # inputs
            start[(u.name, "in")] = len(slot)
            for cname in sum(_inputs(u, feeds), []):
                slot[(u.name, cname)] = len(slot)
        n_signals = len(slot)
        held_in = ({(c.end_element, c.end_connector) for c in system.connections if c.delay_line}
                   if held_delay_lines else set())
        hold_off, n_hold = max(n_signals, 1), (n_out_region if held_in else 0)
        signals = np.zeros(hold_off + n_hold, dtype=np.float64)
        columns, perm = [], []
        for u in units:
            for c in u.comp.connectors:
                if c.kind in _RECORDED_KINDS and u.conn_types[c.name] != "String":
                    columns.append(f"{u.name}.{c.name}")
                    perm.append(slot[(u.name, c.name)])
        real = frozenset((u.name, c.name) for u in units for c in u.comp.connectors if u.conn_types[c.name] == REAL)
        outputs = frozenset((u.name, c.name) for u in units for c in u.comp.connectors if c.kind == "output")
        layout = cls(signals, slot, feeds, n_out_region, n_signals, hold_off, n_hold, columns,
                     np.asarray(perm, dtype=np.intp), real, outputs)
        for u in units:
            u.ports = layout._ports(u, start[(u.name, "out")], start[(u.name, "in")], const_src[u.name],
                                    held_in)
        if any(np.shares_memory(layout.out_region, u.ports.in_buf) for u in units if u.ports.n_real_in):
            raise AssertionError("internal error: signal layout overlap")  # pragma: no cover
        return layout

    def _ports(self, u: Unit, out_start: int, in_start: int, const_src: list[str], held_in: set) -> UnitPorts:
        signals, slot, feeds = self.signals, self.slot, self.feeds
        real_out, other_out = _outputs(u)
        real_in, other_in, free_in = _inputs(u, feeds)
        base, dptr = signals.ctypes.data, POINTER(c_double)

        def vr_array(cnames):
            return (ValueReference * max(len(cnames), 1))(*[u.vars[c].valueReference for c in cnames])

        def ports(cnames, fed=False):
            return [Port(c, u.vars[c], slot[(u.name, c)], slot[feeds[(u.name, c)]] if fed else None)
                    for c in cnames]
        return UnitPorts(
            real_out=real_out, out_start=out_start, n_real_out=len(real_out), out_vr=vr_array(real_out),
            out_ptr=ctypes.cast(base + 8 * out_start, dptr),
            out_view=signals[out_start:out_start + len(real_out)], out_zero=np.zeros(len(real_out)),
            real_in=real_in, in_start=in_start, n_real_in=len(real_in), in_vr=vr_array(real_in),
            in_idx=np.asarray([slot[feeds[(u.name, c)]] + (self.hold_off if (u.name, c) in held_in else 0)
                               for c in real_in], dtype=np.intp),
            in_buf=signals[in_start:in_start + len(real_in)], in_ptr=ctypes.cast(base + 8 * in_start, dptr),
            other_out_ports=ports(other_out), other_in_ports=ports(other_in, fed=True),
            const_ports=ports(const_src), free_in_ports=ports(free_in))


def _outputs(u: Unit) -> tuple[list[str], list[str]]:
    """Its Real outputs and its Integer / Boolean outputs (SSD order)."""
    c_out = [c.name for c in u.comp.connectors if c.kind == "output"]
    return ([c for c in c_out if u.conn_types[c] == REAL],
            [c for c in c_out if u.conn_types[c] in _SLOW_TYPES])


def _inputs(u: Unit, feeds) -> tuple[list[str], list[str], list[str]]:
    """Its connected Real inputs, its other connected inputs, its unconnected inputs."""
    c_in = [c.name for c in u.comp.connectors if c.kind == "input" and u.conn_types[c.name] != "String"]
    conn_in = [c for c in c_in if (u.name, c) in feeds]
    return ([c for c in conn_in if u.conn_types[c] == REAL],
            [c for c in conn_in if u.conn_types[c] != REAL],
            [c for c in c_in if (u.name, c) not in feeds])
