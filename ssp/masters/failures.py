"""The one mapping of what goes wrong in a run to :class:`CosimError`.

An FMI status above fmi2Warning, a non-finite output, an FMU that cannot be loaded or
instantiated, a parameter it refuses, and the C loop's report of where it stopped
(ssp/kernel/hl_master.h: FAIL_SET_REAL, FAIL_DO_STEP, ...) all become a
CosimError carrying the component, the FMI function, the status, the time, the FMU's last log
messages and the rows recorded so far (``result``).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .. import kernel
from ..recorder import Result
from ..binding import ERROR, WARNING, function_name, status_name
from .errors import CosimError
from .lifecycle import Unit


def _name(u: Unit, key: str) -> str:
    """The FMI name of the call ``key`` of the unit's version ("fmi2GetReal", "fmi3GetFloat64")."""
    return function_name(key, u.version)


def _with_log(msg: str, log) -> str:
    return msg + ("; last FMU log messages:\n  " + "\n  ".join(log) if log else "")


class Failures:
    """Builds the CosimErrors of one run; ``result()`` gives the rows recorded so far."""

    def __init__(self, result: Callable[[], Result], signals: np.ndarray):
        self.result = result
        self.signals = signals

    def fmi(self, u: Unit, function: str, status: int, t: float) -> CosimError:
        """``function`` returned ``status`` (above fmi2Warning) at ``t``."""
        if status >= ERROR:
            u.failed_hard = True
        log = list(u.logs)
        msg = _with_log(f"component {u.name!r}: {function} returned {status_name(status, u.version)} at t={t!r}", log)
        return CosimError(msg, result=self.result(), component=u.name, function=function,
                          status=status, time=t, log=log)

    def check(self, u: Unit, function: str, status: int, t: float) -> None:
        if status > WARNING:
            raise self.fmi(u, function, status, t)

    def nonfinite(self, u: Unit, cname: str, value: float, t: float) -> CosimError:
        return CosimError(f"component {u.name!r}: output {u.name}.{cname} is {value!r} at t={t!r}",
                          result=self.result(), component=u.name, function=_name(u, "get_real"),
                          status=None, time=t, log=list(u.logs))

    def kernel(self, fail: kernel.Fail, units: list[Unit], t: float, h: float,
               nonfinite: bool = True) -> CosimError | None:
        """Where the C loop stopped in a step from ``t`` over ``h``; None for a non-finite
        output when ``nonfinite`` is False (the master judges those itself)."""
        u = units[fail.unit]
        if fail.function == kernel.FAIL_NON_FINITE:
            if not nonfinite:
                return None
            p = u.ports
            return self.nonfinite(u, p.real_out[fail.slot], float(self.signals[p.out_start + fail.slot]), t + h)
        return self.fmi(u, kernel.function_name(fail.function, u.instance.version), fail.status, t + h if fail.function == kernel.FAIL_GET_REAL else t)

    def parameter(self, u: Unit, function: str, status: int, t: float, vname: str, value) -> CosimError:
        err = self.fmi(u, function, status, t)
        return CosimError(f"{err} (setting parameter {u.name}.{vname} = {value!r})", result=err.result,
                          component=u.name, function=function, status=status, time=t, log=err.log)

    def load(self, u: Unit, e: Exception) -> CosimError:
        return CosimError(f"component {u.name!r}: cannot load FMU {u.comp.source}: {e}",
                          result=self.result(), component=u.name)

    def instantiate(self, u: Unit, e: Exception, t: float) -> CosimError:
        fn = _name(u, "instantiate")
        return CosimError(_with_log(f"component {u.name!r}: {fn} failed: {e}", u.logs),
                          result=self.result(), component=u.name, function=fn,
                          time=t, log=list(u.logs))
