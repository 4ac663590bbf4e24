"""The masters' exceptions."""
from __future__ import annotations

from ..reader import SSPError
from ..recorder import Result


class AlgebraicLoopError(SSPError):
    """A cycle of direct feedthrough that a sequential (Gauss-Seidel) master cannot order;
    ``loops`` lists each loop's component names."""

    def __init__(self, message: str, loops: list[list[str]]):
        super().__init__(message)
        self.loops = loops


class CosimError(RuntimeError):
    """Co-simulation failure; ``result`` holds the rows recorded before the failure."""

    def __init__(self, message: str, result: Result | None = None, component: str | None = None,
                 function: str | None = None, status: int | None = None, time: float | None = None,
                 log: list[str] | None = None):
        super().__init__(message)
        self.result = result
        self.component = component
        self.function = function
        self.status = status
        self.time = time
        self.log = list(log or [])
