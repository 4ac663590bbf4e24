"""Parameter sweeps and Monte Carlo studies of an SSP system on dask.distributed
(docs/sweeps.md): ``sweep(system, stop, step, vary=..., sample=..., outputs=...)``."""
from __future__ import annotations

from .design import METRICS, REFERENCE_METRIC, SETTINGS, Case, Design, parse_oat, parse_sample, parse_vary
from .runner import SweepResult, open_client, sweep

__all__ = ["METRICS", "REFERENCE_METRIC", "SETTINGS", "Case", "Design", "SweepResult", "open_client", "parse_oat",
           "parse_sample", "parse_vary", "sweep"]
