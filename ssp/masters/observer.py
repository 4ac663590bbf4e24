"""Observers of a run (after OSP libcosim's cosim::observer): told when the system is
initialised and when each communication point is reached.

:class:`RecordingObserver` feeds a :class:`~hydroleg.ssp.recorder.Recorder`: row k of its
buffer is [time, recorded signals...] of communication point k * every.  The C loop
(ssp/kernel) writes those rows itself, into the same buffer (``rows``, ``perm``, ``every``),
and reports how many it wrote (:meth:`RecordingObserver.rows_recorded`, ``rows_written``).
"""
from __future__ import annotations

import time as _time

import numpy as np

from ..recorder import Recorder, Result
from .layout import SignalLayout


class Observer:
    """The events of a run; the defaults do nothing."""

    def simulation_initialized(self, t0: float) -> None:
        """The FMUs left initialization mode; the signals hold the values at ``t0``."""

    def step_complete(self, k: int, t: float) -> None:
        """Communication point ``k`` (time ``t``) reached; the signals hold its values."""


class RecordingObserver(Observer):
    def __init__(self, recorder: Recorder, layout: SignalLayout, n_steps: int):
        self.recorder = recorder
        self.signals, self.perm = layout.signals, layout.perm
        self.every = max(1, int(getattr(recorder, "every", 1)))
        self.on_row = getattr(recorder, "on_row", None)
        self.rows = recorder.allocate(layout.columns, n_steps // self.every + 1)
        self.n_rows = 0
        self.t_wall0 = _time.perf_counter()

    def simulation_initialized(self, t0: float) -> None:
        self.step_complete(0, t0)

    def step_complete(self, k: int, t: float) -> None:
        if k % self.every:
            return
        row = self.rows[k // self.every]
        row[0] = t
        np.take(self.signals, self.perm, out=row[1:], mode="clip")
        self.n_rows = k // self.every + 1
        if self.on_row is not None:
            self.on_row(t, row)

    def rows_recorded(self, n_rows: int) -> None:
        """The C loop has recorded rows up to ``n_rows`` (what ``result`` holds from now on, e.g.
        the rows a CosimError carries when the chunk stopped at a failure)."""
        self.n_rows = n_rows

    def rows_written(self, n_rows: int, k: int) -> None:
        """The C loop recorded rows up to ``n_rows`` and reached point ``k``."""
        self.rows_recorded(n_rows)
        if self.on_row is not None and k % self.every == 0:
            row = self.rows[k // self.every]
            self.on_row(float(row[0]), row)

    def result(self) -> Result:
        """The rows recorded so far (the whole run at its end)."""
        self.recorder.n_rows = self.n_rows
        return self.recorder.result(self.n_rows, _time.perf_counter() - self.t_wall0)
