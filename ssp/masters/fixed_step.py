"""What the fixed-step masters (Jacobi, multirate, Gauss-Seidel) share: their steps run in the
masters' C kernel (ssp/kernel/hl_master.c, hl_master_run), which also records the rows; the
Python side sets it up over the signal layout and reports the rows and failures."""
from __future__ import annotations

from .. import kernel as _kernel
from .base import Algorithm

CHUNK = 2048   # steps per call into C when no one waits for the rows


class FixedStep(Algorithm):
    def decimation(self) -> list[int]:
        """Per unit (in the master's order): it steps at every m-th point, over m steps."""
        return [1] * len(self.ex.units)

    def initialize(self, t0: float) -> None:
        ex = self.ex
        layout, observer = ex.layout, ex.observer
        self.mult = self.decimation()
        self.kernel = _kernel.prepare(ex.units, self.mult, layout.signals, self.name, observer.rows,
                                      layout.perm, observer.every, hold=(layout.hold_off, layout.n_hold))

    def do_step(self, t: float, h: float) -> float:
        """The step from communication point t to the next one, in C (its row recorded)."""
        k = self.grid.index(t)
        self.advance(k, k + 1)
        return h

    def advance(self, k0: int, k1: int) -> None:
        run_in_c(self.kernel, self.grid, self.ex, k0, k1)


def run_in_c(kernel, grid, ex, k0: int, k1: int, after_chunk=None) -> None:
    """Communication points k0 + 1 .. k1 in the C loop (``kernel``: _kernel.prepare's), in
    chunks (one per row when someone waits for the rows), each reported to the observer;
    ``after_chunk()`` runs after each chunk, before a failure is raised."""
    observer, failures = ex.observer, ex.failures
    chunk = observer.every if observer.on_row is not None else CHUNK
    k = k0
    while k < k1:
        k_end = min(k1, k + chunk)
        n_rows, fail = kernel.run(grid.t0, grid.h, k, k_end, observer.n_rows)
        observer.rows_recorded(n_rows)
        if after_chunk is not None:
            after_chunk()
        if fail.unit >= 0:
            raise failures.kernel(fail, ex.units, grid.point(fail.k), grid.h)
        observer.rows_written(n_rows, k_end)
        k = k_end
