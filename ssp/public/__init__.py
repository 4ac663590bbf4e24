"""hydroleg: FMI co-simulation components for hydraulically actuated legged robots.

The public Python API (docs/api.md); everything else is reached through its modules
(hydroleg.ssp..., hydroleg.fmus...) and private by convention.  This file is the package
``hydroleg`` itself: pyproject.toml maps it from ssp/public/.

    import hydroleg
    r = hydroleg.simulate("hdu-step")                  # a shipped system at its defaults
    r["hdu.F_out"], r.units["hdu.F_out"], r.meta["master"], r.verdict.status
    df = r.to_dataframe()                              # pandas (pip install hydroleg[pandas])
"""
from __future__ import annotations

from hydroleg.ssp.api import (CosimError, Result, SSPError, SweepResult, SystemBuilder, master_names, parameters,
                              signals, simulate, sweep, systems)

__all__ = ["CosimError", "Result", "SSPError", "SweepResult", "SystemBuilder", "master_names", "parameters",
           "signals", "simulate", "sweep", "systems"]
