"""Build an SSP 1.0 system from components of this library and third-party FMUs (docs/build-a-system.md).

    b = SystemBuilder("my-joint", "One hip joint of the leg")
    b.component("valve", "ServoValve", parameters={"init_steady": True})       # ours, by model identifier
    b.component("cyl", "AsymmetricCylinder", parameters={"D_bore": 0.02})
    b.component("ctrl", "path/to/their.fmu")                                   # anyone's, by path
    b.connect("valve.qA", "cyl.qA")
    b.system_parameter("ps", 16e6, "Pa", "Supply pressure", binds=["valve.ps", "cyl.ps"])
    b.power_bond("port A", a=("valve", "pA", "qA"), b=("cyl", "pA", "qA"), power="p q")
    b.default_experiment(stop=1.0, step=2.5e-4)
    b.write_ssp("my-joint.ssp")            # or b.write_source("ssp/systems/my-joint/")

Every call checks what it is given against the FMU's variables (a library model's are those of
its parameter table, from which its modelDescription is generated; a third-party FMU's those of
its modelDescription.xml): names (with the closest ones when unknown), causality, type and the
declared range; an SSPError (a ValueError) before anything is written.  The files are those of
ssp/systems/<name>/ (SystemStructure.ssd, one <component>.ssv per component, system.ssv), in the
formats ssp/reader.py reads (its annotations: org.hydroleg.sampled, .multirate, .delay-line,
.power-bonds, .default-experiment); both writers validate them against the SSP 1.0 schemas fmpy
ships and read them back with read_ssd before they return.

`python -m hydroleg.ssp.builder regenerate [--check] [NAME ...]` rewrites the sources of the
shipped systems made by a script (ssp/systems/<name>/build_system.py, whose ``system()`` returns
the builder).
"""
from __future__ import annotations

import functools

import math
import numbers
import re
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from hydroleg.fmus import table as tbl
from hydroleg.fmus.paths import COMPONENTS, source_checkout
from . import packing
from .archive import check_archive, open_ssp, safe_xml_parser
from .names import unknown
from .reader import (DEFAULT_EXPERIMENT_ANNOTATION, DELAY_LINE_ANNOTATION, MULTIRATE_ANNOTATION, NS,
                     POWER_BONDS_ANNOTATION, SAMPLED_ANNOTATION, SOURCE_KINDS, SSPError, System, read_ssd)

# What a default experiment may name: the masters (ssp/masters MASTERS and MODES, a layer above:
# tests/systems/test_builder.py checks the two lists agree) and their options
MASTER_NAMES = ("jacobi", "gauss-seidel", "multirate", "iterative", "adaptive", "ecco")
RUN_OPTIONS = ("rtol", "atol", "min_step", "max_step", "coupling")
COUPLINGS = ("gauss-seidel", "jacobi")
SCRIPT = "build_system.py"      # ssp/systems/<name>/SCRIPT: the system's source, when it has one
SYSTEM_SET = "system.ssv"
_HL = {"multirate": "urn:hydroleg:multirate", "power-bonds": "urn:hydroleg:power-bonds",
       "default-experiment": "urn:hydroleg:default-experiment"}
_SCHEMA = Path(__import__("fmpy").__file__).parent / "ssp" / "schema"
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")
_CAUSALITY = {"parameters": "parameter", "inputs": "input", "outputs": "output", "calculated": "calculatedParameter"}
_FMI3_TYPES = {"Float64": "Real", "Float32": "Real", "Boolean": "Boolean", "String": "String"}


@dataclass(frozen=True)
class Port:
    """One variable of an FMU: causality (parameter, input, output, calculatedParameter, ...),
    SSP type (Real, Integer, Boolean, String, Enumeration), unit, description and valid range."""
    name: str
    causality: str
    type: str
    unit: str = ""
    description: str = ""
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False

    @property
    def range_text(self) -> str:
        def f(v):
            return ("-inf" if v < 0 else "inf") if math.isinf(v) else f"{v:.6g}"
        return f"{'(' if self.lo_open else '['}{f(self.lo)}, {f(self.hi)}{')' if self.hi_open else ']'}"

    def value(self, v, what: str):
        """``v`` as this variable's type, checked against its range; SSPError naming ``what``."""
        if self.type == "Boolean" and type(v).__name__ == "bool_":      # numpy's
            v = bool(v)
        kinds = {"Real": numbers.Real, "Integer": numbers.Integral, "Enumeration": numbers.Integral,
                 "Boolean": bool, "String": str}
        # a bool is an int to Python, not a number here
        if not isinstance(v, kinds.get(self.type, object)) or (self.type != "Boolean" and isinstance(v, bool)):
            raise SSPError(f"{what} is {self.type}, got {type(v).__name__} {v!r}")
        if self.type in ("Boolean", "String"):
            return v
        v = float(v) if self.type == "Real" else int(v)
        inside = (math.isfinite(v) and (v > self.lo if self.lo_open else v >= self.lo)
                  and (v < self.hi if self.hi_open else v <= self.hi))
        if not inside:
            unit = f" {self.unit}" if self.unit and self.unit != "1" else ""
            raise SSPError(f"{what} = {v!r} is outside its range {self.range_text}{unit}")
        return v


@dataclass(frozen=True)
class Model:
    """What the builder knows of an FMU: its model identifier, its variables and where it is
    (``fmu``: a third-party FMU's path; None: ours, packing.fmu_dir(build)/<identifier>.fmu)."""
    identifier: str
    ports: dict
    fmu: Path | None = None

    @property
    def file(self) -> str:
        return self.fmu.name if self.fmu is not None else f"{self.identifier}.fmu"


def library_models() -> list[str]:
    """The model identifiers of this library's components (components/<name>/<Model>.toml)."""
    return sorted(p.stem for p in COMPONENTS.glob("*/*.toml"))


def _library_model(identifier: str) -> Model:
    t = tbl.load(tbl.path_of(identifier))
    ports = {v.name: Port(v.name, _CAUSALITY[v.section], v.type, v.unit, v.description, v.lo, v.hi,
                          v.lo_open, v.hi_open) for v in t.variables}
    return Model(t.model, ports)


def _bound(text) -> float | None:
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def _fmu_model(path: Path) -> Model:
    from fmpy import read_model_description
    if not path.is_file():
        raise SSPError(f"FMU {path} not found")
    check_archive(path)
    md = read_model_description(str(path), validate=False)
    if md.coSimulation is None:
        raise SSPError(f"{path.name}: not a co-simulation FMU (no CoSimulation element in its modelDescription)")
    ports = {}
    for v in md.modelVariables:
        kind = _FMI3_TYPES.get(v.type, "Integer" if v.type.startswith(("Int", "UInt")) else v.type)
        lo, hi = _bound(v.min), _bound(v.max)
        ports[v.name] = Port(v.name, v.causality or "local", kind, v.unit or "", v.description or "",
                             -math.inf if lo is None else lo, math.inf if hi is None else hi)
    return Model(md.coSimulation.modelIdentifier, ports, path.resolve())


def model(model_or_fmu_path) -> Model:
    """A library model by identifier ("ServoValve") or an FMU by path (ending in .fmu)."""
    text = str(model_or_fmu_path)
    if isinstance(model_or_fmu_path, Path) or text.endswith(".fmu") or "/" in text:
        return _fmu_model(Path(text))
    if text not in library_models():
        raise SSPError(unknown("model", text, library_models(), "(a model of this library, or the path of an .fmu)"))
    return _library_model(text)


@dataclass
class _Component:
    name: str
    model: Model
    connectors: list[str]
    parameters: dict
    sampled: bool
    multiplier: int
    bound: dict = field(default_factory=dict)     # parameter -> system parameter

    def what(self, var: str) -> str:
        return f"{self.name}.{var} ({self.model.identifier})"


@dataclass(frozen=True)
class _SystemParameter:
    name: str
    value: object
    type: str
    unit: str
    description: str


@dataclass(frozen=True)
class _Bond:
    name: str
    a: tuple
    b: tuple
    power: str
    line: str
    impedance: str
    delay: str


@dataclass(frozen=True)
class _Run:
    start: float
    stop: float
    step: float
    master: str
    options: dict


class SystemBuilder:
    """One flat SSP system; see the module's docstring.  Every method returns the builder."""

    def __init__(self, name: str, description: str = "", note: str = ""):
        if not name or not name.strip():
            raise SSPError("a system needs a name")
        self.name, self.description = name, description
        # a line for the head of every file written (e.g. what generated them)
        self.note = note or "Written by hydroleg.ssp.builder."
        if "--" in self.note or self.note.endswith("-"):
            raise SSPError(f"note {note!r}: an XML comment holds no '--' and does not end in '-'")
        self._components: dict[str, _Component] = {}
        self._connections: list[tuple[str, str, str, str, bool]] = []
        self._parameters: dict[str, _SystemParameter] = {}
        self._bonds: list[_Bond] = []
        self._run: _Run | None = None

    # -- components ------------------------------------------------------------------------------
    def component(self, name: str, model_or_fmu_path, parameters: dict | None = None, sampled: bool = False,
                  multiplier: int = 1, connectors: list[str] | None = None) -> "SystemBuilder":
        """Add a component: a model of this library by identifier or an FMU by path; ``parameters``
        its parameter values (its .ssv); ``sampled``: a sampled-data controller or filter
        (org.hydroleg.sampled); ``multiplier``: the multirate master steps it every N
        communication steps; ``connectors``: the variables the system shows (and records), in
        this order (default: every input and output of the FMU)."""
        if not isinstance(name, str) or not _NAME.fullmatch(name) or name == SYSTEM_SET.removesuffix(".ssv"):
            raise SSPError(f"component name {name!r}: letters, digits, '_' and '-', starting with a letter or '_' "
                           f"(it names its .ssv file; {SYSTEM_SET.removesuffix('.ssv')!r} is the system's)")
        if name in self._components:
            raise SSPError(f"component {name!r} added twice")
        if isinstance(multiplier, bool) or not isinstance(multiplier, numbers.Integral) or multiplier < 1:
            raise SSPError(f"component {name!r}: multiplier must be an integer >= 1, got {multiplier!r}")
        m = model(model_or_fmu_path)
        other = next((c for c in self._components.values() if c.model.file == m.file and c.model.fmu != m.fmu), None)
        if other is not None:
            raise SSPError(f"component {name!r}: another FMU named {m.file} is already used by {other.name!r}")
        signals = [p.name for p in m.ports.values() if p.causality in ("input", "output")]
        for c in connectors or []:
            if c not in m.ports:
                raise SSPError(unknown("connector", c, signals, f"of component {name!r} ({m.identifier})"))
        comp = _Component(name, m, list(dict.fromkeys(connectors)) if connectors is not None else signals,
                          {}, bool(sampled), int(multiplier))
        for var, value in (parameters or {}).items():
            comp.parameters[var] = self._parameter(comp, var).value(value, f"parameter {comp.what(var)}")
        self._components[name] = comp
        return self

    def _comp(self, name: str, what: str = "") -> _Component:
        if name not in self._components:
            raise SSPError(unknown("component", name, list(self._components), what))
        return self._components[name]

    @staticmethod
    def _parameter(comp: _Component, var: str) -> Port:
        """The parameter ``var`` of ``comp``: an SSPError for an unknown name, a calculated one or
        a signal."""
        port = comp.model.ports.get(var)
        params = [p.name for p in comp.model.ports.values() if p.causality == "parameter"]
        if port is None:
            raise SSPError(unknown("parameter", var, params, f"of component {comp.name!r} ({comp.model.identifier})"))
        if port.causality == "calculatedParameter":
            raise SSPError(f"{comp.what(var)} is a calculated parameter ({port.description}); "
                           "set the parameters it is calculated from instead")
        if port.causality != "parameter":
            raise SSPError(f"{comp.what(var)} is an {port.causality}, not a parameter")
        return port

    @staticmethod
    def _split(ref: str, what: str) -> tuple[str, str]:
        if not isinstance(ref, str) or "." not in ref:
            raise SSPError(f"{what} {ref!r}: write it as component.variable")
        return tuple(ref.split(".", 1))

    def _connector(self, comp: _Component, var: str, what: str) -> Port:
        """The connector ``var`` of ``comp`` (a parameter used as a source is added to its
        connectors)."""
        port = comp.model.ports.get(var)
        if port is None:
            raise SSPError(unknown("connector", var, comp.connectors, f"of component {comp.name!r} "
                                   f"({comp.model.identifier}) in {what}"))
        if var not in comp.connectors:
            if port.causality in ("input", "output"):
                raise SSPError(f"{what}: {comp.what(var)} is not among the connectors given for {comp.name!r} "
                               f"({', '.join(comp.connectors)}); add it there")
            comp.connectors.append(var)
        return port

    # -- connections -----------------------------------------------------------------------------
    def connect(self, start: str, end: str, delay_line: bool = False) -> "SystemBuilder":
        """Connect the output (or parameter) ``start`` ("component.variable") to the input ``end``;
        ``delay_line``: one end of a transmission line whose delay is the communication step
        (org.hydroleg.delay-line)."""
        what = f"connection {start} -> {end}"
        (sc, sv), (ec, ev) = self._split(start, f"{what}: start"), self._split(end, f"{what}: end")
        s_comp, e_comp = self._comp(sc, f"({what})"), self._comp(ec, f"({what})")
        s_port, e_port = s_comp.model.ports.get(sv), e_comp.model.ports.get(ev)
        if s_port is not None and s_port.causality not in SOURCE_KINDS:
            raise SSPError(f"{what}: {start} is an {s_port.causality}; a connection starts at an output "
                           "(or a parameter) and ends at an input")
        if e_port is not None and e_port.causality != "input":
            raise SSPError(f"{what}: {end} is an {e_port.causality}, not an input; a connection ends at an input")
        s_port, e_port = self._connector(s_comp, sv, what), self._connector(e_comp, ev, what)
        if s_port.type != e_port.type:
            raise SSPError(f"{what}: the types differ ({start} is {s_port.type}, {end} is {e_port.type})")
        feeding = next((c for c in self._connections if (c[2], c[3]) == (ec, ev)), None)
        if feeding is not None:
            raise SSPError(f"input {end} is connected twice: from {feeding[0]}.{feeding[1]} and from {start}")
        self._connections.append((sc, sv, ec, ev, bool(delay_line)))
        return self

    # -- system parameters -----------------------------------------------------------------------
    def system_parameter(self, name: str, value, unit: str = "", description: str = "",
                         binds: list[str] = ()) -> "SystemBuilder":
        """A parameter of the system (a parameter connector of ssd:System, its value in
        system.ssv) that sets every parameter ``binds`` names ("component.parameter", each
        bound through an inline ssm:ParameterMapping of that component): one value for all."""
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise SSPError(f"system parameter name {name!r}: letters, digits, '_' and '-' (no '.')")
        if name in self._parameters:
            raise SSPError(f"system parameter {name!r} declared twice")
        if not binds:
            raise SSPError(f"system parameter {name!r}: binds no parameter (give binds=['component.parameter', ...])")
        targets = []
        for ref in binds:
            cname, var = self._split(ref, f"system parameter {name!r} binds")
            comp = self._comp(cname, f"(system parameter {name!r} binds {ref})")
            try:
                port = self._parameter(comp, var)
            except SSPError as e:
                raise SSPError(f"system parameter {name!r} binds {ref}: {e}") from None
            if var in comp.bound:
                raise SSPError(f"{comp.what(var)} is bound twice: to {comp.bound[var]!r} and to {name!r}")
            if var in comp.parameters:
                raise SSPError(f"{comp.what(var)} has its own value {comp.parameters[var]!r} and is bound to the "
                               f"system parameter {name!r}: give the value once, as the system's")
            targets.append((comp, var, port))
        kinds = {p.type for _, _, p in targets}
        if len(kinds) > 1:
            raise SSPError(f"system parameter {name!r} binds parameters of different types: "
                           + ", ".join(f"{c.name}.{v} {p.type}" for c, v, p in targets))
        checked = [p.value(value, f"system parameter {name} (binding {c.what(v)})") for c, v, p in targets]
        for comp, var, _ in targets:
            comp.bound[var] = name
        self._parameters[name] = _SystemParameter(name, checked[0], kinds.pop(), unit, description)
        return self

    # -- power bonds -----------------------------------------------------------------------------
    def power_bond(self, name: str, a: tuple, b: tuple, power: str = "", line: str = "", impedance: str = "",
                   delay: str = "") -> "SystemBuilder":
        """A power bond (org.hydroleg.power-bonds, docs/energy.md): side ``a`` = (component,
        effort, flow) sends a.effort x a.flow, side ``b`` receives b.effort x b.flow; every
        effort and flow a Real connector connected to the other side's component.  ``line``,
        ``impedance``, ``delay``: side a's parameters of a transmission line between them (its
        Boolean switch, its impedance Zc, its delay)."""
        what = f"power bond {name!r}"
        if not name or any(x.name == name for x in self._bonds):
            raise SSPError(f"{what}: needs a unique, non-empty name")
        sides = []
        for side in (a, b):
            if not isinstance(side, (tuple, list)) or len(side) != 3:
                raise SSPError(f"{what}: a side is (component, effort, flow), got {side!r}")
            comp = self._comp(side[0], f"({what})")
            for var in side[1:]:
                if self._connector(comp, var, what).type != "Real":
                    raise SSPError(f"{what}: {comp.what(var)} is not a Real connector")
            sides.append(tuple(side))
        if bool(line) != bool(impedance):
            raise SSPError(f"{what}: a transmission line needs both 'line' and 'impedance'")
        comp_a = self._components[sides[0][0]]
        for var, kind in ((line, "Boolean"), (impedance, "Real"), (delay, "Real")):
            if var and self._parameter(comp_a, var).type != kind:
                raise SSPError(f"{what}: {comp_a.what(var)} is not a {kind} parameter")
        self._bonds.append(_Bond(name, sides[0], sides[1], power, line, impedance, delay))
        return self

    def _check_bonds(self) -> None:
        for bond in self._bonds:
            for side, other in ((bond.a, bond.b), (bond.b, bond.a)):
                for var in side[1:]:
                    if not any((s, sv, e) == (side[0], var, other[0]) or (e, ev, s) == (side[0], var, other[0])
                               for s, sv, e, ev, _ in self._connections):
                        raise SSPError(f"power bond {bond.name!r}: {side[0]}.{var} is not connected to {other[0]!r} "
                                       "(a bond's efforts and flows are the connections between its two sides)")

    # -- default experiment ----------------------------------------------------------------------
    def default_experiment(self, stop: float, step: float, master: str = "gauss-seidel", start: float = 0.0,
                           options: dict | None = None) -> "SystemBuilder":
        """The system's default run (org.hydroleg.default-experiment): start and stop time,
        communication step, master and the master's options (rtol, atol, min_step, max_step,
        coupling)."""
        if not all(isinstance(x, numbers.Real) and math.isfinite(x) for x in (start, stop, step)):
            raise SSPError(f"default experiment: start, stop and step must be finite numbers, got {start!r}, "
                           f"{stop!r}, {step!r}")
        if stop <= start or step <= 0:
            raise SSPError(f"default experiment: needs stop > start and step > 0, got start={start!r} "
                           f"stop={stop!r} step={step!r}")
        if master not in MASTER_NAMES:
            raise SSPError(unknown("master", master, MASTER_NAMES, "(default experiment)"))
        opts = {}
        for k, v in (options or {}).items():
            if k not in RUN_OPTIONS:
                raise SSPError(unknown("option", k, RUN_OPTIONS, "of a default experiment"))
            if k == "coupling" and v not in COUPLINGS:
                raise SSPError(f"default experiment: coupling {v!r}: one of {', '.join(COUPLINGS)}")
            if k != "coupling" and (isinstance(v, bool) or not isinstance(v, numbers.Real) or not v > 0):
                raise SSPError(f"default experiment: option {k} must be a number > 0, got {v!r}")
            opts[k] = v if k == "coupling" else float(v)
        self._run = _Run(float(start), float(stop), float(step), master, opts)
        return self

    # -- writing ---------------------------------------------------------------------------------
    def files(self) -> dict[str, bytes]:
        """The system's source files, name -> content: SystemStructure.ssd, <component>.ssv,
        system.ssv (checked, not written)."""
        if not self._components:
            raise SSPError(f"system {self.name!r} has no component")
        self._check_bonds()
        out = {"SystemStructure.ssd": _document(_ssd(self), self.note)}
        for comp in self._components.values():
            if comp.parameters or comp.bound:
                types = {k: comp.model.ports[k].type for k in comp.parameters}
                out[f"{comp.name}.ssv"] = _document(_parameter_set("default", comp.parameters, types), self.note)
        if self._parameters:
            values = {p.name: p.value for p in self._parameters.values()}
            types = {p.name: p.type for p in self._parameters.values()}
            out[SYSTEM_SET] = _document(_parameter_set("system", values, types), self.note)
        return out

    def write_source(self, folder) -> Path:
        """Write the system's source folder (the layout of ssp/systems/<name>/, what
        packing.pack zips): SystemStructure.ssd and the .ssv files; other .ssv files in the
        folder are removed.  Validated and read back (read_ssd, source_tree=True) first."""
        files = self.files()
        folder = Path(folder)
        with tempfile.TemporaryDirectory(prefix="hydroleg_builder_") as td:
            _write(Path(td), files)
            _validate(Path(td))
            read_ssd(td, source_tree=True)
        folder.mkdir(parents=True, exist_ok=True)
        for stale in folder.glob("*.ssv"):
            if stale.name not in files:
                stale.unlink()
        _write(folder, files)
        return folder

    def write_ssp(self, path, build: str = "pythonfmu") -> Path:
        """Write the SSP archive ``path``: the source files and every FMU under resources/ (ours
        from packing.fmu_dir(build), built by `make build`); validated and read back first."""
        files, path = self.files(), Path(path)
        fmus = {c.model.file: (c.model.fmu or packing.fmu_dir(build) / c.model.file) for c in self._components.values()}
        for name, fmu in fmus.items():
            if not fmu.is_file():
                raise SSPError(f"{name}: {fmu} not built (run `make build` or `hydroleg build`)")
        with tempfile.TemporaryDirectory(prefix="hydroleg_builder_") as td:
            src, fmu_dir = Path(td) / "src" / "system", Path(td) / "fmus"
            _write(src, files)
            _validate(src)
            fmu_dir.mkdir()
            for name, fmu in fmus.items():
                try:
                    (fmu_dir / name).symlink_to(fmu.resolve())
                except OSError:         # no symbolic links here: a copy
                    shutil.copyfile(fmu, fmu_dir / name)
            archive = packing.pack("system", fmu_dir, Path(td) / "out", src.parent)
            with open_ssp(archive) as folder:
                _validate(folder)
                read_ssd(folder)
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.part")
            shutil.copyfile(archive, tmp)
            tmp.replace(path)
        return path

    def read(self) -> System:
        """The system as ssp/reader.py reads what write_source writes."""
        with tempfile.TemporaryDirectory(prefix="hydroleg_builder_") as td:
            _write(Path(td), self.files())
            return read_ssd(td, source_tree=True)


def _write(folder: Path, files: dict[str, bytes]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)


@functools.cache
def _schema(name: str) -> etree.XMLSchema:
    """An SSP 1.0 schema of fmpy's, parsed once per process (a pure function, memoised)."""
    return etree.XMLSchema(etree.parse(str(_SCHEMA / f"{name}.xsd")))


def _validate(folder: Path) -> None:
    """SystemStructure.ssd and every .ssv under ``folder`` against the SSP 1.0 schemas (the
    inline ssm:ParameterMappings too: the SSD schema leaves them unchecked)."""
    def check(schema, el, where):
        if not schema.validate(el):
            raise SSPError(f"{where} does not validate against the SSP 1.0 schema: {schema.error_log.last_error}")
    ssd_doc = etree.parse(str(folder / "SystemStructure.ssd"), safe_xml_parser())
    check(_schema("SystemStructureDescription"), ssd_doc, "SystemStructure.ssd")
    for pm in ssd_doc.iterfind(".//ssm:ParameterMapping", NS):
        check(_schema("SystemStructureParameterMapping"), etree.ElementTree(pm), "an ssm:ParameterMapping")
    for ssv in sorted(folder.rglob("*.ssv")):
        check(_schema("SystemStructureParameterValues"), etree.parse(str(ssv), safe_xml_parser()), ssv.name)


# -- the XML -------------------------------------------------------------------------------------
def _q(prefix: str, tag: str) -> str:
    return f"{{{NS.get(prefix) or _HL[prefix]}}}{tag}"


def _sub(parent, prefix: str, tag: str, **attrs):
    el = etree.SubElement(parent, _q(prefix, tag))
    for k, v in attrs.items():
        el.set(k, v)
    return el


def _hl(parent, kind: str, tag: str, **attrs):
    """An element of our annotation ``kind`` in its own namespace (urn:hydroleg:<kind>)."""
    el = etree.SubElement(parent, _q(kind, tag), nsmap={"hl": _HL[kind]})
    for k, v in attrs.items():
        el.set(k, v)
    return el


def _text(value, kind: str) -> str:
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Real":
        return repr(float(value))
    return str(value)


def _document(root, note: str) -> bytes:
    etree.indent(root, space="  ")
    for el in root.iter():
        if len(el) == 1 and len(el[0]) == 0:      # one leaf inside: on one line (<Connector ...><ssc:Real/>)
            el.text, el[0].tail = None, None
    for el in root.iter(_q("ssv", "Parameters")):
        if len(el) == 0:
            el.text = "\n  "     # <ssv:Parameters>...</ssv:Parameters>: where packing adds the system's values
    body = etree.tostring(root, encoding="unicode")
    return f'<?xml version="1.0" encoding="UTF-8"?>\n<!-- {note} -->\n{body}\n'.encode()


def _parameter_set(name: str, values: dict, types: dict):
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"]})
    root.set("version", "1.0")
    root.set("name", name)
    params = _sub(root, "ssv", "Parameters")
    for var, value in values.items():
        kind = "Integer" if types[var] == "Enumeration" else types[var]
        _sub(_sub(params, "ssv", "Parameter", name=var), "ssv", kind, value=_text(value, kind))
    return root


def _connector(parent, name: str, kind: str, vtype: str, unit: str = "", description: str = ""):
    attrs = {"name": name, "kind": kind, **({"description": description} if description else {})}
    conn = _sub(parent, "ssd", "Connector", **attrs)
    _sub(conn, "ssc", vtype, **({"unit": unit} if unit and vtype == "Real" else {}))


def _ssd(b: SystemBuilder):
    root = etree.Element(_q("ssd", "SystemStructureDescription"),
                         nsmap={k: NS[k] for k in ("ssd", "ssc", "ssv", "ssm")})
    root.set("version", "1.0")
    root.set("name", b.name)
    system = _sub(root, "ssd", "System", name=b.name, **({"description": b.description} if b.description else {}))
    if b._parameters:
        conns = _sub(system, "ssd", "Connectors")
        for p in b._parameters.values():
            _connector(conns, p.name, "parameter", p.type, p.unit, p.description)
        _sub(_sub(system, "ssd", "ParameterBindings"), "ssd", "ParameterBinding", source=f"resources/{SYSTEM_SET}")
    elements = _sub(system, "ssd", "Elements")
    for comp in b._components.values():
        _component(elements, comp, [p for p in b._parameters if p in comp.bound.values()])
    if b._connections:
        conns = _sub(system, "ssd", "Connections")
        for s, sv, e, ev, delay_line in b._connections:
            c = _sub(conns, "ssd", "Connection", startElement=s, startConnector=sv, endElement=e, endConnector=ev)
            if delay_line:
                _sub(_sub(c, "ssd", "Annotations"), "ssc", "Annotation", type=DELAY_LINE_ANNOTATION)
    if b._bonds:
        ann = _sub(_sub(system, "ssd", "Annotations"), "ssc", "Annotation", type=POWER_BONDS_ANNOTATION)
        bonds = _hl(ann, "power-bonds", "PowerBonds")
        for bond in b._bonds:
            attrs = {k: v for k, v in (("name", bond.name), ("power", bond.power), ("line", bond.line),
                                       ("impedance", bond.impedance), ("delay", bond.delay)) if v}
            el = _sub(bonds, "power-bonds", "PowerBond", **attrs)
            for side in (bond.a, bond.b):
                _sub(el, "power-bonds", "Side", element=side[0], effort=side[1], flow=side[2])
    if b._run is not None:
        _default_experiment(root, b._run)
    return root


def _component(elements, comp: _Component, system_params: list[str]) -> None:
    el = _sub(elements, "ssd", "Component", name=comp.name, type="application/x-fmu-sharedlibrary",
              source=f"resources/{comp.model.file}")
    conns = _sub(el, "ssd", "Connectors") if comp.connectors else None
    for var in comp.connectors:
        port = comp.model.ports[var]
        _connector(conns, var, port.causality, port.type)
    if comp.parameters or comp.bound:
        bindings = _sub(el, "ssd", "ParameterBindings")
        _sub(bindings, "ssd", "ParameterBinding", source=f"resources/{comp.name}.ssv")
        if comp.bound:
            binding = _sub(bindings, "ssd", "ParameterBinding", source=f"resources/{SYSTEM_SET}")
            mapping = _sub(_sub(binding, "ssd", "ParameterMapping"), "ssm", "ParameterMapping", version="1.0")
            by_sp = {sp: var for var, sp in comp.bound.items()}
            for sp in system_params:
                _sub(mapping, "ssm", "MappingEntry", source=sp, target=by_sp[sp])
    if comp.sampled or comp.multiplier > 1:
        anns = _sub(el, "ssd", "Annotations")
        if comp.sampled:
            _sub(anns, "ssc", "Annotation", type=SAMPLED_ANNOTATION)
        if comp.multiplier > 1:
            ann = _sub(anns, "ssc", "Annotation", type=MULTIRATE_ANNOTATION)
            _hl(ann, "multirate", "StepMultiplier", value=str(comp.multiplier))


def _default_experiment(root, run: _Run) -> None:
    de = _sub(root, "ssd", "DefaultExperiment", startTime=repr(run.start), stopTime=repr(run.stop))
    ann = _sub(_sub(de, "ssd", "Annotations"), "ssc", "Annotation", type=DEFAULT_EXPERIMENT_ANNOTATION)
    r = _hl(ann, "default-experiment", "Run", master=run.master, stepSize=repr(run.step))
    for k, v in run.options.items():
        _sub(r, "default-experiment", "Option", name=k, value=v if k == "coupling" else repr(v))


# -- the shipped systems made by scripts ---------------------------------------------------------
def scripts() -> dict[str, Path]:
    """Shipped system name -> its builder script (ssp/systems/<name>/build_system.py)."""
    return {p.parent.name: p for p in sorted(packing.SOURCES.glob(f"*/{SCRIPT}"))}


def scripted(name: str) -> SystemBuilder:
    """The builder of the shipped system ``name``: its script's ``system()``."""
    import runpy
    found = scripts()
    if name not in found:
        raise SSPError(unknown("scripted system", name, list(found)))
    return runpy.run_path(str(found[name]), run_name=f"hydroleg_build_{name.replace('-', '_')}")["system"]()


def regenerate(names=None, into=None) -> dict[str, list[str]]:
    """Write the sources of the scripted systems ``names`` (default: all) into ``into``/<name>
    (default: their folders, ssp/systems/<name>/); per system the files whose content changed."""
    if into is None and not source_checkout():
        raise SSPError("regenerate writes the systems' sources of a checkout (ssp/systems/); give into=FOLDER")
    changed = {}
    for name in names or list(scripts()):
        builder = scripted(name)
        target = (Path(into) if into is not None else packing.SOURCES) / name
        before = {p.name: p.read_bytes() for p in target.glob("*.ss[dv]")} if target.is_dir() else {}
        files = builder.files()
        builder.write_source(target)
        changed[name] = sorted(n for n in set(files) | set(before) if before.get(n) != files.get(n))
    return changed


def out_of_sync(names=None) -> dict[str, list[str]]:
    """Per scripted system the source files that differ from what its script writes."""
    out = {}
    for name in names or list(scripts()):
        files = scripted(name).files()
        shipped = {p.name: p.read_bytes() for p in (packing.SOURCES / name).glob("*.ss[dv]")}
        diff = sorted(n for n in set(files) | set(shipped) if files.get(n) != shipped.get(n))
        if diff:
            out[name] = diff
    return out


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="python -m hydroleg.ssp.builder",
                                 description="Rewrite the sources of the shipped systems made by a builder script.")
    sub = ap.add_subparsers(dest="command", required=True)
    reg = sub.add_parser("regenerate", help="ssp/systems/<name>/ from its build_system.py")
    reg.add_argument("names", nargs="*", help="systems (default: every one with a script)")
    reg.add_argument("--check", action="store_true", help="write nothing; exit 1 if a source is out of date")
    a = ap.parse_args(argv)
    try:
        if a.check:
            stale = out_of_sync(a.names or None)
            for name, diff in stale.items():
                print(f"{name}: out of date ({', '.join(diff)}): run python -m hydroleg.ssp.builder regenerate {name}")
            return 1 if stale else 0
        for name, diff in regenerate(a.names or None).items():
            print(f"{name}: {'rewrote ' + ', '.join(diff) if diff else 'up to date'}")
    except SSPError as e:
        print(f"hydroleg.ssp.builder: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
