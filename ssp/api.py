"""The Python API a script can rely on (docs/api.md), exported from the package ``hydroleg``
itself: ``simulate`` a system by name or archive path at its defaults, ``sweep`` it on dask, find
what exists (``systems``, ``parameters``, ``signals``) and build a new system
(``SystemBuilder``).  Results carry their units, what ran and the trust report, and turn into a
pandas DataFrame (``pip install hydroleg[pandas]``)."""
from __future__ import annotations

from pathlib import Path

from . import packing
from .archive import open_ssp
from .builder import SystemBuilder
from .discovery import parameters, signals
from .discovery import systems as _systems
from .master import MASTERS, CosimError, Simulation
from .names import unknown
from .reader import SSPError, read_ssd
from .recorder import Result
from .sweeps import SweepResult
from .sweeps import sweep as _sweep

__all__ = ["CosimError", "Result", "SSPError", "SweepResult", "SystemBuilder", "master_names", "parameters",
           "signals", "simulate", "sweep", "systems"]


def archive(system: str, fmus: str = "pythonfmu") -> Path:
    """The .ssp archive of ``system``: a path as given, or a shipped system's built archive
    (built on first use); SSPError naming the closest systems otherwise."""
    path = Path(system)
    if path.suffix == ".ssp" or path.is_file():
        if not path.is_file():
            raise FileNotFoundError(f"no such SSP archive: {system}")
        return path
    if system not in packing.names():
        raise SSPError(unknown("system", system, packing.names(), "(a shipped system, or an .ssp path)"))
    built = packing.ssp_path(system, fmus)
    if not built.is_file():
        packing.build_everything(quiet=True)
    return built


def simulate(system: str, stop: float | None = None, step: float | None = None, master=None, *,
             params: dict | None = None, outputs: list[str] | None = None, fmus: str = "pythonfmu",
             **options) -> Result:
    """Run ``system`` (a shipped system's name or an .ssp path) from its start to ``stop`` with
    communication step ``step`` by ``master`` (a name of ``master_names()`` or a master object)
    and its ``options`` (rtol, atol, ...); None: the system's defaults, which the result names
    (``Result.meta``).  ``params``: {"component.variable" or a system parameter: value}.
    ``outputs``: the signals to keep (every recorded one by default), checked before the run.
    ``fmus``: the build of a shipped system's FMUs ("pythonfmu", "native", "native-fmi3")."""
    with open_ssp(archive(system, fmus)) as folder:
        sim = Simulation(read_ssd(folder), parameters=params)
        if outputs is not None:
            sim.check_outputs(outputs)
        start = sim.system.default_experiment.get("startTime")
        result = sim.run(stop, step, master, start_time=start, **options)
    return result if outputs is None else result.select(outputs)


def sweep(system: str, **kwargs) -> SweepResult:
    """A parameter sweep or Monte Carlo study of ``system`` on dask, as `hydroleg sweep`
    (hydroleg.ssp.sweeps.sweep's arguments: vary, sample, samples, oat, outputs -- signals or
    study metrics such as "step:hdu.F_out@0.01=1000" --, stop, step, master, out, workers,
    scheduler, ...).  ``SweepResult.cases``: the cases as a DataFrame when pandas is installed."""
    return _sweep(system, **kwargs)


def systems():
    """The shipped systems (discovery.SystemInfo: name, description, components, defaults, the
    experiments that run them)."""
    from .experiments import REGISTRY
    return _systems(REGISTRY)


def master_names() -> tuple[str, ...]:
    """The masters by name (``simulate(..., master=name)``): jacobi, gauss-seidel, multirate,
    iterative, adaptive, and ecco (the adaptive master's energy-conserving mode)."""
    from .masters import MODES
    return (*MASTERS, *MODES)
