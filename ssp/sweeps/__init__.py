"""Parameter sweeps and Monte Carlo studies of an SSP system on dask.distributed
(docs/sweeps.md): ``sweep(system, stop, step, vary=..., sample=..., outputs=...)``."""
from __future__ import annotations

from .design import METRICS, Case, Design, parse_sample, parse_vary
from .runner import SweepResult, open_client, sweep

__all__ = ["METRICS", "Case", "Design", "SweepResult", "open_client", "parse_sample", "parse_vary", "sweep"]
