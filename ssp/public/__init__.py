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

__all__ = ["CosimError", "Result", "SSPError", "SweepResult", "SystemBuilder", "master_names", "parameters",
           "signals", "simulate", "sweep", "systems"]


def __getattr__(name: str):
    """The API's names, imported on first use (PEP 562): importing any hydroleg.ssp or
    hydroleg.fmus module, or running the command line, does not load numpy, fmpy and dask."""
    if name in __all__:
        from hydroleg.ssp import api
        return getattr(api, name)
    raise AttributeError(f"module 'hydroleg' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
