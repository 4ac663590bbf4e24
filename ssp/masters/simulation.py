"""A co-simulation run: the system's FMUs, checked against their model descriptions;
``Simulation.prepare``, which wires one run of a master (base.Algorithm) into a
prepared.PreparedRun, and ``Simulation.run``, which drives it through the shared life cycle;
``simulate_ssp`` runs an .ssp archive.  What each master does: docs/masters.md."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from fmpy import read_model_description

from hydroleg.fmus.model_description import start_of_step_inputs

from ..archive import open_ssp
from ..binding import kind
from ..names import closest, listing, unknown
from ..reader import SSPError, System, component_path, read_ssd
from ..recorder import Recorder, Result
from . import algorithm_class, canonical, create, energy, graph, lifecycle, plausibility
from .base import Algorithm, Execution, Grid
from .failures import Failures
from .io import UnitIO
from .layout import SignalLayout
from .lifecycle import Unit
from .observer import RecordingObserver
from .prepared import PreparedRun



def _split_override(key: str, names: list[str], system: list[str] = ()) -> tuple[str, str]:
    best = None
    for n in names:
        if key.startswith(n + ".") and (best is None or len(n) > len(best)):
            best = n
    if best is None:
        if "." not in key:
            known = f"The system's parameters: {', '.join(system)}" if system else "The system has no parameters of its own"
            near = closest(key, system)
            hint = f"; did you mean {' or '.join(near)}?" if near else "."
            raise SSPError(f"parameter {key!r}: neither a system parameter nor '<component>.<variable>'{hint} {known}; "
                           f"its components: {listing(names)}")
        raise SSPError(f"parameter {key!r}: " + unknown("component", key.split(".", 1)[0], names))
    return best, key[len(best) + 1:]


def _settable(u: Unit) -> list[str]:
    return [n for n, v in u.vars.items() if v.causality == "parameter" and v.variability != "constant"]


def _not_a_parameter(u: Unit, vname: str, origin: str, feeds: dict) -> str:
    """Why ``u.vname`` cannot be set, and what to set instead."""
    v, full = u.vars.get(vname), f"{u.name}.{vname}"
    model = u.md.coSimulation.modelIdentifier
    if v is None:
        near = [f"{u.name}.{n}" for n in closest(vname, _settable(u))]
        hint = f"; did you mean {' or '.join(near)}?" if near else ""
        return (f"{origin} {full}: component {u.name!r} ({model}) has no parameter {vname!r}{hint} "
                f"Its parameters: {listing(_settable(u))}")
    desc = f" ({v.description})" if v.description else ""
    if v.causality == "calculatedParameter":
        return (f"{origin} {full}: a calculated parameter{desc}; set the parameters it is "
                f"calculated from instead")
    if v.causality == "output":
        return f"{origin} {full}: an output of {u.name!r}{desc}, computed by the FMU; it cannot be set"
    if v.causality == "input":
        src = feeds.get((u.name, vname))
        fed = f"; it is fed by {src[0]}.{src[1]}: set what computes that" if src else ""
        return f"{origin} {full}: an input of {u.name!r}{desc}, not a parameter{fed}"
    return f"{origin} {full}: a {v.causality} variable of {u.name!r}, not a parameter"


@dataclass(frozen=True)
class RunSettings:
    """What a run uses (Simulation.settings): the times [s], the master and its options, whether
    the defaults are the system's own (our annotation) and which settings were given."""
    start: float
    stop: float
    step: float
    master: str
    options: dict
    annotated: bool
    given: frozenset

    def meta(self, fmus: str) -> dict:
        """Result.meta / summary.json: master, step_s, start_s, stop_s, options, fmus, defaults."""
        return {"master": self.master, "step_s": self.step, "start_s": self.start, "stop_s": self.stop,
                "master_options": dict(self.options), "fmus": fmus,
                "defaults": "system" if self.annotated else "fallback"}

    def describe(self, fmus: str) -> str:
        """One line: master, step, times, FMU build, where each came from."""
        opts = "".join(f", {k} {v:g}" if isinstance(v, float) else f", {k} {v}" for k, v in self.options.items())
        source = "the system's defaults" if self.annotated else "hydroleg's defaults for an archive without ours"
        own = [k for k in ("master", "step", "stop") if k not in self.given]
        return (f"master {self.master}{opts}, step {self.step:g} s, {self.start:g} .. {self.stop:g} s, "
                f"{fmus} FMUs" + (f" ({', '.join(own)}: {source})" if own else ""))


class Simulation:
    """Co-simulation of a flat SSP :class:`System` by one of the masters (MASTERS)."""

    def __init__(self, system: System, parameters: dict[str, float] | None = None,
                 logger: Callable[[str, int, str, str], None] | None = None):
        self.system = system
        self.logger = logger
        names = [c.name for c in system.components]
        if len(set(names)) != len(names):
            raise SSPError("duplicate component names")
        if not names:
            raise SSPError(f"system {system.name!r} has no components")
        self.units: list[Unit] = []
        md_cache: dict[Path, tuple] = {}
        for comp in system.components:
            path = component_path(system, comp)
            if path not in md_cache:
                try:
                    md_cache[path] = (read_model_description(str(path), validate=False), start_of_step_inputs(path))
                except Exception as e:
                    raise SSPError(f"component {comp.name!r}: cannot read modelDescription of "
                                   f"{comp.source}: {e}") from e
            md, start_of_step = md_cache[path]
            if md.fmiVersion != "2.0" and not md.fmiVersion.startswith("3."):
                raise SSPError(f"component {comp.name!r}: FMI version {md.fmiVersion} is not supported")
            if md.coSimulation is None:
                raise SSPError(f"component {comp.name!r}: FMU does not support co-simulation")
            self.units.append(Unit(comp, md, path, start_of_step))
        self._by_name = {u.name: u for u in self.units}
        self._resolve_connector_types()

        self.parameter_values: dict[str, dict[str, object]] = {}
        self.set_parameters(parameters)
        self.order: list[str] = self.topological_order()

    def set_parameters(self, parameters: dict[str, float] | None) -> None:
        """The parameter values of the next runs: the SSD's bindings, then ``parameters``: a
        system parameter by its name ('ps': every component parameter bound to it, the
        system's ParameterMapping) or '<component>.<variable>', each checked against the model
        description.  A component parameter bound to a system parameter may only be given the
        system's value (SSPError naming both otherwise)."""
        names = [u.name for u in self.units]
        values: dict[str, dict[str, object]] = {u.name: dict(u.comp.parameter_values) for u in self.units}
        for u in self.units:
            for vname, value in values[u.name].items():
                self._check_parameter(u, vname, value, "parameter binding of the SSD:")
        system = dict(self.system.parameters)
        own = {}
        for key, value in (parameters or {}).items():
            if key in system:
                system[key] = value
                for cname, vname in self.system.bound_to(key):
                    self._check_parameter(self._by_name[cname], vname, value, f"system parameter {key}:")
                    values[cname][vname] = value
                continue
            cname, vname = _split_override(key, names, list(system))
            self._check_parameter(self._by_name[cname], vname, value, "parameter")
            own[(cname, vname)] = value
        for (cname, vname), value in own.items():
            sp = self._by_name[cname].comp.system_bound.get(vname)
            if sp is not None and value != system[sp]:
                raise SSPError(f"parameter {cname}.{vname} = {value!r} contradicts the system parameter {sp} = "
                               f"{system[sp]!r} bound to it (it sets {', '.join(f'{c}.{v}' for c, v in self.system.bound_to(sp))}); "
                               f"set {sp}={value!r} instead")
            values[cname][vname] = value
        self.parameter_values = values

    def check_outputs(self, names) -> None:
        """SSPError unless each name is a recorded connector ('component.connector'), or 'A-B'
        of two of them (a difference), with the closest names and the list."""
        recorded = self.recorded()
        for name in names:
            a, sep, b = name.partition("-")
            if name in recorded or (sep and a in recorded and b in recorded):
                continue
            bad = a if sep and a not in recorded else (b if sep else name)
            raise SSPError(unknown("output", bad, recorded, f"(in {name!r}: a recorded connector of "
                                   f"system {self.system.name!r}, or A-B of two)"))

    def units_by_name(self) -> dict[str, str]:
        """The unit of every variable ('component.variable') and system parameter that declares
        one (for labels: the sweep plots)."""
        out = {c.name: c.unit for c in self.system.parameter_connectors if c.unit}
        out.update({f"{u.name}.{v.name}": v.unit for u in self.units for v in u.md.modelVariables if v.unit})
        return out

    def recorded(self, kinds=("input", "output")) -> list[str]:
        """The names of the recorded signals ('component.connector', as Result.columns) of the
        connector ``kinds``."""
        return [f"{u.name}.{c.name}" for u in self.units for c in u.comp.connectors
                if c.kind in kinds and u.conn_types.get(c.name) != "String"]

    def close(self) -> None:
        """Free the instances a run with ``keep=True`` left loaded (a no-op otherwise)."""
        lifecycle.free_all(self.units)

    def _resolve_connector_types(self) -> None:
        """Each connector's type from the model description (conn_types); the connections' match."""
        for u in self.units:
            for c in u.comp.connectors:
                v = u.vars.get(c.name)
                if v is None:
                    raise SSPError(f"component {u.name!r}: connector {c.name!r} is not a variable of "
                                   f"the FMU {u.comp.source}")
                vtype = kind(v.type)   # Real (FMI 3: Float64), Integer (Int32, ...), Boolean, String
                ctype = kind(c.type)
                if ctype is not None and ctype != vtype:
                    raise SSPError(f"component {u.name!r}: connector {c.name!r} declared {c.type} "
                                   f"but the FMU variable is {v.type}")
                u.conn_types[c.name] = vtype
        for conn in self.system.connections:
            a = self._by_name[conn.start_element].conn_types[conn.start_connector]
            b = self._by_name[conn.end_element].conn_types[conn.end_connector]
            if a != b:
                raise SSPError(f"connection {conn}: type mismatch ({a} -> {b})")
            if a == "String":
                raise SSPError(f"connection {conn}: String connections are not supported")

    def _check_parameter(self, u: Unit, vname: str, value, origin: str):
        v = u.vars.get(vname)
        if v is None or v.causality != "parameter":
            feeds = {(c.end_element, c.end_connector): (c.start_element, c.start_connector)
                     for c in self.system.connections}
            raise SSPError(_not_a_parameter(u, vname, origin, feeds))
        if v.variability == "constant":
            raise SSPError(f"component {u.name!r}: variable {vname!r} is a constant and cannot be set")
        vkind = kind(v.type)   # FMI 2.0 and 3.0 types alike (Float64 is Real, Int32 Integer)
        if vkind == "Real":
            if isinstance(value, str):
                raise SSPError(f"component {u.name!r}: variable {vname!r} is {v.type}, got {value!r}")
        elif vkind == "Integer":
            if isinstance(value, str) or (isinstance(value, float) and not value.is_integer()):
                raise SSPError(f"component {u.name!r}: variable {vname!r} is {v.type}, got {value!r}")
        elif vkind == "Boolean":
            if not isinstance(value, (bool, int)) or value not in (0, 1, True, False):
                raise SSPError(f"component {u.name!r}: variable {vname!r} is Boolean, got {value!r}")
        elif vkind == "String":
            if not isinstance(value, str):
                raise SSPError(f"component {u.name!r}: variable {vname!r} is String, got {value!r}")

    def algebraic_loops(self) -> list[list[str]]:
        """The algebraic loops of the connection graph, each its component names in SSD order
        (graph.algebraic_loops)."""
        return graph.algebraic_loops(self.system, self.units)

    def topological_order(self) -> list[str]:
        """The order of a Gauss-Seidel pass (graph.topological_order): sampled components
        first, cycles broken by SSD order where no direct feedthrough waits."""
        return graph.topological_order(self.system, self.units)

    # ---------------------------------------------------------------------- run
    def run(self, stop_time: float | None = None, step_size: float | None = None,
            master: str | Algorithm | None = None, *, start_time: float | None = None,
            recorder: Recorder | None = None, keep: bool = False, energy_tol: float = energy.DEFAULT_TOL,
            strict: bool = False, **options) -> Result:
        """Co-simulation from ``start_time`` to ``stop_time``, recorded every ``step_size`` (the
        communication step; the adaptive master's output interval and grid), by ``master``: a
        master object (``Adaptive(rtol=1e-4)``) or the name of one (MASTERS, MODES), built with
        ``options`` (``create(master, **options)``: ``order`` of Gauss-Seidel, iterative and
        adaptive, ``multipliers`` of multirate, rtol, atol, max_iterations of iterative, rtol,
        atol, min_step, max_step, coupling of adaptive, ...; an option the master does not take
        is a ValueError).  Each None: the system's default (``settings``; its master's options
        too, unless another master is asked for).  What each master does, its options, its
        defaults and its statistics (Result.stats): docs/masters.md.  ``keep``: after a run that
        succeeded, reset the instances (fmi2Reset) and keep them, libraries loaded, for the next
        run of this Simulation (same results, bit for bit; a failed run frees them; ``close``
        frees them).  ``energy_tol``: the power bonds' residual above which a run warns
        (Result.energy, ssp/masters/energy.py); the components' plausibility warnings are in
        Result.plausibility (ssp/masters/plausibility.py); ``strict``: a plausibility warning
        stops the run (CosimError at the next recorded row).  The run's phases one by one:
        ``prepare``."""
        run = self.prepare(stop_time, step_size, master, start_time=start_time, recorder=recorder,
                           strict=strict, **options)
        try:
            run.start()
            run.advance()
            return run.finish(energy_tol)
        finally:
            run.close(keep=keep)

    def prepare(self, stop_time: float | None = None, step_size: float | None = None,
                master: str | Algorithm | None = None, *, start_time: float | None = None,
                recorder: Recorder | None = None, strict: bool = False, **options) -> PreparedRun:
        """One run, wired and not started (``run``'s arguments): the master built and checked
        against the system, its units in its order, the signal layout, the observer, the
        failures, the master set up over them; no FMU loaded yet.  Its phases: start(),
        advance(), finish() -> Result, close() (prepared.PreparedRun)."""
        settings = self.settings(stop_time, step_size, master, start_time, options)
        alg = master if isinstance(master, Algorithm) else create(settings.master, **settings.options)
        grid = Grid.of(settings.start, settings.stop, settings.step)
        alg.check(self, grid)
        self.order = alg.unit_order(self)
        units = [self._by_name[n] for n in self.order]
        layout = SignalLayout.build(self, held_delay_lines=alg.HOLDS_DELAY_LINES)
        recorder = recorder or Recorder()
        if strict:
            recorder.on_row = plausibility.strict_guard(units, lambda: observer.result(), recorder.on_row)
        observer = RecordingObserver(recorder, layout, grid.n_steps)
        failures = Failures(observer.result, layout.signals)
        ex = Execution(self, units, layout, UnitIO(layout, failures), failures, observer, grid)
        alg.setup(ex)
        return PreparedRun(alg, settings, ex)

    def settings(self, stop: float | None = None, step: float | None = None,
                 master: str | Algorithm | None = None, start: float | None = None,
                 options: dict | None = None) -> RunSettings:
        """The run's start, stop, step, master and options: those given, else the system's
        defaults (reader.RunDefaults: our SSD annotation, else the documented fallback); the
        system's master options only when its master runs (options given for a master that
        does not take them are the master's to refuse, base.Algorithm).  ``master`` may be a
        master object: then its name and the options it was built with (no ``options`` then).
        ValueError for an unknown master or a stop / step given nowhere."""
        d = self.system.defaults
        if isinstance(master, Algorithm):
            if any(v is not None for v in (options or {}).values()):
                raise ValueError(f"options {', '.join(k for k, v in options.items() if v is not None)} with the "
                                 f"master object {master!r}: give them to its constructor")
            name, opts = master.name, dict(master.given)
        else:
            name, opts = self._default_options(master, options)
        given = frozenset(k for k, v in (("stop", stop), ("step", step), ("master", master)) if v is not None)
        stop = d.stop if stop is None else stop
        step = d.step if step is None else step
        if stop is None or step is None:
            what = " and ".join(w for w, v in (("stop time", stop), ("step", step)) if v is None)
            raise ValueError(f"system {self.system.name!r} has no default {what}: give "
                             f"{'/'.join(f for f, v in (('--stop', stop), ('--step', step)) if v is None)}")
        return RunSettings(float(d.start if start is None else start), float(stop), float(step), name, opts,
                           d.annotated, given)

    def _default_options(self, master: str | None, options: dict | None) -> tuple[str, dict]:
        """The master's name (the system's without one) and its options: the system's where its
        master runs, then ``options`` (those not None)."""
        d = self.system.defaults
        name = canonical(master if master is not None else d.master)
        cls = algorithm_class(name)
        opts = dict(d.options) if name == canonical(d.master) else {}
        unused = sorted(k for k in opts if k not in cls.OPTIONS)
        if unused:
            raise SSPError(f"the system's default experiment gives master {name!r} the option(s) "
                           f"{', '.join(unused)}, which it does not take (it takes {', '.join(cls.OPTIONS) or 'none'})")
        opts.update({k: v for k, v in (options or {}).items() if v is not None})
        return name, opts

    def unit(self, name: str) -> Unit:
        """The FMU instance (Unit) of component ``name``."""
        return self._by_name[name]

    @property
    def fmu_build(self) -> str:
        """Which build the system's FMUs are: 'pythonfmu', 'native', 'native-fmi3', or 'mixed' /
        'other' (packing.BUILDS' names)."""
        def build(md) -> str:
            if (md.generationTool or "").startswith("PythonFMU"):
                return "pythonfmu"
            if (md.generationTool or "") == "hydroleg.fmus.native":
                return "native-fmi3" if md.fmiVersion.startswith("3") else "native"
            return "other"
        kinds = {build(u.md) for u in self.units}
        return kinds.pop() if len(kinds) == 1 else "mixed"

def simulate_ssp(path, stop_time: float | None = None, step_size: float | None = None,
                 master: str | Algorithm | None = None, *, parameters: dict[str, float] | None = None,
                 out_csv=None, start_time: float | None = None, logger=None,
                 energy_tol: float = energy.DEFAULT_TOL, strict: bool = False, on_start=None,
                 **options) -> Result:
    """Extract ``path`` (.ssp), read the SSD, run the co-simulation, optionally write CSV.
    stop_time, step_size, master, start_time: None is the system's default (Simulation.settings);
    ``master`` a name or a master object, ``options`` the master's (as Simulation.run).
    ``on_start(settings, fmus)``: called with the RunSettings and the FMU build before the run.
    The CSV is written to a temporary file and renamed: a failed run leaves an earlier one."""
    with open_ssp(path) as folder:
        sim = Simulation(read_ssd(folder), parameters=parameters, logger=logger)
        if on_start is not None:
            on_start(sim.settings(stop_time, step_size, master, start_time, options), sim.fmu_build)
        result = sim.run(stop_time, step_size, master, start_time=start_time, energy_tol=energy_tol,
                         strict=strict, **options)
    if out_csv is not None:
        result.to_csv(out_csv)
    return result
