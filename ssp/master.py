"""Co-simulation masters for FMI 2.0 and 3.0 CS FMUs: Jacobi, Gauss-Seidel, multirate, iterative, adaptive.

The public entry points, kept here; the masters themselves live in ssp/masters/ (one module
each behind one interface, base.Algorithm; ``create(name, **options)`` builds one) and are
described in docs/masters.md.
"""
from __future__ import annotations

from .masters import MASTERS, create, options_for
from .masters.errors import AlgebraicLoopError, CosimError
from .masters.fmi import STATUS_NAMES, status_name
from .masters.simulation import Simulation, simulate_ssp
from .recorder import Recorder, Result

__all__ = ["MASTERS", "AlgebraicLoopError", "CosimError", "Recorder", "Result", "STATUS_NAMES",
           "Simulation", "create", "options_for", "simulate_ssp", "status_name"]
