"""The components' plausibility warnings (components/common/hl_core.h, HL_WARN): what each
core knows to be physically impossible for it (a chamber pressure above k_p_max x supply,
the piston at an end stop, the valve saturated longer than t_sat_max), logged once per
instance as fmi2Warning and collected here from the units' log callbacks (lifecycle.py).

``collect`` gives Result.plausibility; ``warn`` raises one RuntimeWarning per message (the
CLI prints them, `hydroleg run` records them in summary.json's notes); ``strict_guard`` makes
a recorder's on_row stop the run (CosimError) at the first communication point after one.
"""
from __future__ import annotations

import warnings

from .errors import CosimError


def collect(units) -> list[dict]:
    """[{"component", "message"}] of every warning the units logged in this run, in order."""
    return [{"component": u.name, "message": m} for u in units for m in u.warnings]


def warning_text(item: dict) -> str:
    return f"plausibility: component '{item['component']}': {item['message']}"


def warn(items: list[dict]) -> None:
    for it in items:
        warnings.warn(warning_text(it), RuntimeWarning, stacklevel=3)


def strict_guard(units, result, on_row=None):
    """An on_row callback that raises CosimError (with the rows so far, ``result()``) once any
    unit has logged a plausibility warning; chains ``on_row``."""
    def guard(t, row):
        if on_row is not None:
            on_row(t, row)
        items = collect(units)
        if items:
            raise CosimError(f"--strict: stopped at t={t!r} on a plausibility warning: "
                             f"{warning_text(items[0])}", result=result(), component=items[0]["component"],
                             time=t, log=[it["message"] for it in items])
    return guard
