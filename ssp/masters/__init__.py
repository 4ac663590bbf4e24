"""The co-simulation masters, one module each, behind one interface (base.Algorithm).

This module is the registry: the masters' names (MASTERS, what ``Simulation.run(master=...)``
and ``hydroleg ... --master`` accept) and their classes, imported on first use so that the
command line can list the names without loading numpy and fmpy; ``create(name, **options)``
builds one with its options.  See docs/masters.md.
"""
from __future__ import annotations

import importlib

# name -> (module, class); the order is the documented one
_REGISTRY = {
    "jacobi": ("jacobi", "Jacobi"),
    "gauss-seidel": ("gauss_seidel", "GaussSeidel"),
    "multirate": ("jacobi", "Multirate"),
    "iterative": ("iterative", "Iterative"),
    "adaptive": ("adaptive", "Adaptive"),
    "ecco": ("ecco", "Ecco"),   # the adaptive master's ECCO mode (energy residual, PI control)
}
# the five masters; "ecco" is a mode of the adaptive master (ecco.py), accepted everywhere a
# master is, listed apart so that what iterates over the masters (the accuracy study, the
# bench, the systems test) keeps to the five
MODES = ("ecco",)
MASTERS = tuple(n for n in _REGISTRY if n not in MODES)
_ALIASES = {"gs": "gauss-seidel", "gaussseidel": "gauss-seidel"}


def normalise(name: str) -> str:
    """``name`` in lower case with "-" for "_" and the aliases gs / gaussseidel resolved (master
    names, and the adaptive master's couplings, which are master names too)."""
    name = str(name).lower().replace("_", "-")
    return _ALIASES.get(name, name)


def canonical(master: str) -> str:
    """The registry name of ``master`` (normalise); ValueError for an unknown one."""
    name = normalise(master)
    if name not in _REGISTRY:
        raise ValueError(f"unknown master algorithm {name!r} (use one of {', '.join(MASTERS + MODES)})")
    return name


def algorithm_class(master: str):
    """The Algorithm subclass registered as ``master`` (a name of MASTERS)."""
    module, cls = _REGISTRY[canonical(master)]
    return getattr(importlib.import_module(f"{__name__}.{module}"), cls)


def create(master: str, **options):
    """The master registered as ``master`` built with ``options`` (its own; None: the default):
    ``create("adaptive", rtol=1e-4)`` is ``Adaptive(rtol=1e-4)``.  ValueError for an unknown
    master, or an option it does not take or a bad value (naming the master and its options)."""
    return algorithm_class(master)(**options)


def takers(option: str) -> list[str]:
    """The masters (MASTERS and MODES) that take ``option``."""
    return [n for n in _REGISTRY if option in algorithm_class(n).OPTIONS]


def options_for(master: str, options: dict) -> dict:
    """The subset of ``options`` (None = default) that ``master`` takes, so that one set of
    command-line options (rtol, atol, min_step, max_step, coupling) can serve runs of several
    masters."""
    if master not in _REGISTRY:
        return {}
    used = algorithm_class(master).OPTIONS
    return {k: v for k, v in options.items() if v is not None and k in used}
