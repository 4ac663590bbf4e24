"""The FMI 2.0 calls as the masters make them: fmpy's table of an FMU's C functions.

fmpy's FMU2Slave keeps the C functions it loaded in the private ``_functions``
(name -> ctypes function); the masters (and the C hot loop, ssp/kernel) call
them directly, for speed and for the raw status codes.  :func:`functions` is the
one place that reaches into it: should fmpy rename it, only this changes.
"""
from __future__ import annotations

from typing import Callable, Mapping

# fmi2Status
OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")


def functions(fmu) -> Mapping[str, Callable[..., int]]:
    """fmpy's FMU2Slave ``fmu``: its FMI functions by name ("fmi2DoStep", ...)."""
    return fmu._functions


def status_name(status: int) -> str:
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else f"status {status}"
