"""The FMI status codes and names the masters' messages use (ssp/binding/status.py).

The FMI calls themselves are ssp/binding's (an :class:`~hydroleg.ssp.binding.Instance` per
unit); below, TEMPORARILY, the view of a unit the C kernel of before issue 28 reads.
"""
from __future__ import annotations

import ctypes

from ..binding import DISCARD, ERROR, FATAL, OK, PENDING, STATUS_NAMES, WARNING, status_name  # noqa: F401

# ------------------------------------------------------------------------------------------
# TEMPORARY (issue 28 item 2): ssp/kernel/__init__.py of before the kernel rewrite reads a
# unit's fmpy-style table of FMI 2.0 functions (``u.fn["fmi2SetReal"]``, ``functions(fmu)``) and
# its component (``u.handle``, ``fmu.component``).  The rewritten kernel reads
# ``u.instance.handle``, ``.version`` and ``.pointers()``; once it is merged, delete this block,
# the base class of lifecycle.Unit and the bench's use of it.
_FMI2_NAMES = {"set_real": "fmi2SetReal", "get_real": "fmi2GetReal", "do_step": "fmi2DoStep",
               "get_state": "fmi2GetFMUstate", "set_state": "fmi2SetFMUstate", "free_state": "fmi2FreeFMUstate",
               "set_integer": "fmi2SetInteger", "get_integer": "fmi2GetInteger",
               "set_boolean": "fmi2SetBoolean", "get_boolean": "fmi2GetBoolean"}


class LegacyKernelView:
    """TEMPORARY: ``handle`` / ``component`` and ``fn`` of ``self.instance`` (FMI 2.0 only:
    the old kernel calls FMI 2.0 signatures)."""
    instance = None

    @property
    def handle(self):
        return self.instance.handle if self.instance is not None else None

    component = handle

    @property
    def fn(self) -> dict:
        inst = self.instance
        if inst.version != 2:
            raise RuntimeError("FMI 3.0 FMUs need the C kernel of issue 28 (not merged here yet): "
                               "run with HYDROLEG_PY_MASTER=1")
        return {_FMI2_NAMES[k]: ctypes.c_void_p(a) for k, a in inst.pointers().items() if a}


def legacy_view(instance) -> LegacyKernelView:
    """TEMPORARY: the old kernel's view of a bare instance (the bench's)."""
    v = LegacyKernelView()
    v.instance = instance
    return v


def functions(unit) -> dict:
    """TEMPORARY: the old kernel's ``functions(fmu)``."""
    return unit.fn
# ------------------------------------------------------------------------------------------
