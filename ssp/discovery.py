"""What exists, from the tool itself (`hydroleg systems`, `hydroleg params`): the shipped systems
with their descriptions, components and default experiments, and every parameter and signal of
a system, an archive or an FMU with its value, unit, range, description and where the value
comes from.  Reads the archives (reader.py) and the FMUs' model descriptions; runs nothing."""
from __future__ import annotations

import contextlib
import math
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from fmpy import read_model_description

from . import packing
from .archive import check_archive, open_ssp
from .names import first_sentence, unknown
from .reader import SSPError, System, component_path, read_ssd


@dataclass(frozen=True)
class SystemInfo:
    name: str
    description: str          # the SSD's, its first sentence
    components: list[tuple[str, str]]   # (component, model identifier)
    start: float
    stop: float | None
    step: float | None
    master: str
    options: dict
    experiments: list[str]    # the experiments that run it at its defaults


@dataclass(frozen=True)
class Row:
    """One parameter or signal: its name, value (parameters; None for a signal), unit, range,
    description, and where the value comes from (parameters) or what it connects (signals)."""
    name: str
    value: object
    unit: str
    low: float | None
    high: float | None
    description: str
    origin: str


def systems(experiments: dict | None = None) -> list[SystemInfo]:
    """Every shipped system (ssp/systems/); ``experiments``: name -> Experiment of the registry
    (ssp/experiments), for the experiments that run each at its defaults."""
    out = []
    for name in packing.names():
        s = read_ssd(packing.SOURCES / name, source_tree=True)
        d = s.defaults
        runs = sorted(n for n, e in (experiments or {}).items() if getattr(e, "system", None) == name)
        out.append(SystemInfo(name, first_sentence(s.description), [(c.name, _model(c.source)) for c in s.components],
                              d.start, d.stop, d.step, d.master, dict(d.options), runs))
    return out


def _model(source: str) -> str:
    return Path(source).name.removesuffix(".fmu")


@contextlib.contextmanager
def opened(source: str, build: str = "pythonfmu"):
    """(System or None, {component: model description}) of a shipped system's name, an .ssp or
    an .fmu path (an FMU alone: one component named by its model identifier)."""
    path = Path(source)
    if path.suffix == ".fmu" and path.is_file():
        check_archive(path)
        with tempfile.TemporaryDirectory(prefix="hydroleg_fmu_") as d:
            with zipfile.ZipFile(path) as z:
                z.extract("modelDescription.xml", d)
            md = read_model_description(str(Path(d) / "modelDescription.xml"), validate=False)
            yield None, {md.coSimulation.modelIdentifier if md.coSimulation else path.stem: md}
        return
    if path.suffix != ".ssp" or not path.is_file():
        if source not in packing.names():
            raise SSPError(unknown("system", source, packing.names(), "(a shipped system, or an .ssp / .fmu path)"))
        path = packing.ssp_path(source, build)
    with open_ssp(path) as folder:
        system = read_ssd(folder)
        mds = {c.name: read_model_description(str(component_path(system, c)), validate=False)
               for c in system.components}
        yield system, mds


def _limit(x) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _start(v):
    """A variable's start value as a number or bool (fmpy keeps the text)."""
    text = v.start
    if text is None or not isinstance(text, str):
        return text
    if v.type == "Boolean":
        return text.strip().lower() in ("true", "1")
    try:
        return int(text) if v.type in ("Integer", "Enumeration") or v.type.startswith(("Int", "UInt")) else float(text)
    except ValueError:
        return text


def _parameter_rows(system: System | None, name: str, md) -> list[Row]:
    comp = system.component(name) if system is not None else None
    rows = []
    for v in md.modelVariables:
        if v.causality != "parameter":
            continue
        given = comp is not None and v.name in comp.parameter_values
        value = comp.parameter_values[v.name] if given else _start(v)
        origin = comp.parameter_origin.get(v.name, "SSD") if given else "FMU default"
        rows.append(Row(f"{name}.{v.name}", value, v.unit or "", _limit(v.min), _limit(v.max),
                        v.description or "", origin))
    return rows


def _system_rows(system: System, mds: dict) -> list[Row]:
    """The system's own parameters: the value of its set, the unit and description of its
    connector, the range of the component parameters it sets (the narrowest)."""
    rows = []
    for c in system.parameter_connectors:
        bound = system.bound_to(c.name)
        lows, highs = [], []
        for comp, var in bound:
            v = next(x for x in mds[comp].modelVariables if x.name == var)
            lows.append(_limit(v.min))
            highs.append(_limit(v.max))
        low = max((x for x in lows if x is not None), default=None)
        high = min((x for x in highs if x is not None), default=None)
        sets = ", ".join(f"{a}.{b}" for a, b in bound) or "nothing"
        rows.append(Row(c.name, system.parameters.get(c.name), c.unit, low, high, c.description,
                        f"system parameter (sets {sets})"))
    return rows


def parameters(source: str, component: str | None = None, build: str = "pythonfmu") -> list[Row]:
    """Every parameter of ``source`` (a shipped system's name, an .ssp or an .fmu path) with its
    value there, or those of one ``component``; a system's own parameters first."""
    with opened(source, build) as (system, mds):
        names = _pick(mds, component, source)
        rows = _system_rows(system, mds) if system is not None and component is None else []
        for n in names:
            rows += _parameter_rows(system, n, mds[n])
        return rows


def signals(source: str, kind: str, component: str | None = None, build: str = "pythonfmu") -> list[Row]:
    """The ``kind`` ("input" / "output") signals of ``source``: name, unit, range, description,
    and (in a system) what each is connected to."""
    with opened(source, build) as (system, mds):
        names = _pick(mds, component, source)
        links: dict[str, list[str]] = {}
        for c in (system.connections if system is not None else []):
            a, b = f"{c.start_element}.{c.start_connector}", f"{c.end_element}.{c.end_connector}"
            links.setdefault(a, []).append(f"-> {b}")
            links.setdefault(b, []).append(f"<- {a}")
        rows = []
        for n in names:
            for v in mds[n].modelVariables:
                if v.causality == kind:
                    full = f"{n}.{v.name}"
                    rows.append(Row(full, None, v.unit or "", _limit(v.min), _limit(v.max), v.description or "",
                                    ", ".join(links.get(full, ["not connected" if system is not None else ""]))))
        return rows


def _pick(mds: dict, component: str | None, source: str) -> list[str]:
    if component is None:
        return list(mds)
    if component not in mds:
        raise SSPError(unknown("component", component, list(mds), f"of {source}"))
    return [component]


def _fmt(x) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def table(rows: list[Row], signals_only: bool = False) -> str:
    """The rows as an aligned text table (the command line's)."""
    head = (("name", "unit", "min", "max", "connected", "description") if signals_only else
            ("name", "value", "unit", "min", "max", "from", "description"))
    body = [((r.name, r.unit, _fmt(r.low), _fmt(r.high), r.origin, r.description) if signals_only else
             (r.name, _fmt(r.value), r.unit, _fmt(r.low), _fmt(r.high), r.origin, r.description)) for r in rows]
    widths = [max(len(str(x[i])) for x in [head, *body]) for i in range(len(head) - 1)]
    return "\n".join("  ".join([*(str(c).ljust(w) for c, w in zip(line[:-1], widths)), line[-1]]).rstrip()
                     for line in [head, *body])


def systems_table(infos: list[SystemInfo]) -> str:
    """`hydroleg systems`: per system its description, components and default experiment."""
    out = []
    for s in infos:
        opts = "".join(f", {k}={v}" for k, v in s.options.items())
        stop = f"{s.stop:g} s" if s.stop is not None else "no default stop"
        step = f"{s.step:g} s" if s.step is not None else "no default step"
        out.append(f"{s.name}\n    {s.description}\n"
                   f"    components: {', '.join(f'{c} ({m})' for c, m in s.components)}\n"
                   f"    default experiment: {stop}, step {step}, master {s.master}{opts}"
                   + (f"\n    run by: hydroleg run {', '.join(s.experiments)}" if s.experiments else ""))
    return "\n".join(out)
