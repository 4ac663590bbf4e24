"""Parse SSP 1.0 SystemStructure.ssd and .ssv files into dataclasses."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

from .archive import parse_xml

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
}
_SSD = "{%s}" % NS["ssd"]
_SSC = "{%s}" % NS["ssc"]
_SSV = "{%s}" % NS["ssv"]

CONNECTOR_KINDS = ("input", "output", "parameter", "calculatedParameter", "inout")
CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
SOURCE_KINDS = ("output", "calculatedParameter", "parameter")

Value = Union[float, int, bool, str]


class SSPError(ValueError):
    """Raised for invalid or unsupported SSP content."""


@dataclass
class Connector:
    name: str
    kind: str
    type: str | None  # None when the SSD does not declare a type
    unit: str = ""          # its ssc:Real unit attribute, if any
    description: str = ""


@dataclass
class Component:
    name: str
    source: str
    connectors: list[Connector] = field(default_factory=list)
    parameter_values: dict[str, Value] = field(default_factory=dict)
    step_multiplier: int = 1   # multirate master: steps every N communication steps
    sampled: bool = False      # a digital controller / filter that samples its inputs at the step's start
    # parameter -> the system parameter bound to it (a binding of the system's parameter set
    # through an ssm:ParameterMapping; its value is in parameter_values too)
    system_bound: dict[str, str] = field(default_factory=dict)
    # parameter -> where its value comes from: "system parameter <name>", the binding's source
    # ("resources/<set>.ssv"), or "inline" (ssd:ParameterValues in the SSD)
    parameter_origin: dict[str, str] = field(default_factory=dict)

    def connector(self, name: str) -> Connector | None:
        for c in self.connectors:
            if c.name == name:
                return c
        return None


@dataclass
class Connection:
    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    delay_line: bool = False   # a transmission line whose delay is the communication step

    def __str__(self) -> str:
        return (f"{self.start_element}.{self.start_connector} -> "
                f"{self.end_element}.{self.end_connector}")


@dataclass(frozen=True)
class BondSide:
    element: str
    effort: str    # connector whose value is the effort (pressure, force)
    flow: str      # connector whose value is the flow (volume flow, velocity)


@dataclass(frozen=True)
class PowerBond:
    """Two components exchanging power effort x flow over connections (org.hydroleg.power-bonds):
    ``a`` computes the power it sends as a.effort x a.flow, ``b`` the power it receives as
    b.effort x b.flow; positive from a to b."""
    name: str
    a: BondSide
    b: BondSide
    power: str = ""   # what the product is ("p q", "F v"), for the reports
    # a transmission line (TLM) between the sides: side a's Boolean parameter that switches it
    # on, its parameters for the characteristic impedance Zc and for the delay (0 or absent:
    # the communication step); the energy in transit is then part of the balance (energy.py)
    line: str = ""
    impedance: str = ""
    delay: str = ""

    def __str__(self) -> str:
        return self.name


# A system's default run (docs/cli.md, "Default experiment"): <ssd:DefaultExperiment startTime
# stopTime><ssd:Annotations><ssc:Annotation type="org.hydroleg.default-experiment"><hl:Run
# xmlns:hl="urn:hydroleg:default-experiment" master="gauss-seidel" stepSize="0.001"><hl:Option
# name="rtol" value="1e-3"/>...</hl:Run>.  An archive without it (someone else's SSP) runs with
# FALLBACK_MASTER and the DefaultExperiment's stepSize attribute, if any.
DEFAULT_EXPERIMENT_ANNOTATION = "org.hydroleg.default-experiment"
FALLBACK_MASTER = "gauss-seidel"


@dataclass(frozen=True)
class RunDefaults:
    """What a run of the system uses unless told otherwise: start, stop, step [s], master and
    the master's options; ``annotated``: they come from our annotation (else the fallback)."""
    start: float = 0.0
    stop: float | None = None
    step: float | None = None
    master: str = FALLBACK_MASTER
    options: dict = field(default_factory=dict)
    annotated: bool = False


@dataclass
class System:
    name: str
    components: list[Component]
    connections: list[Connection]
    default_experiment: dict[str, float]
    root: Path
    power_bonds: list[PowerBond] = field(default_factory=list)
    defaults: RunDefaults = field(default_factory=RunDefaults)
    # the system's own parameters (ssd:System's parameter connectors, bound to a parameter set
    # of the system): name -> value, and their connectors (unit, description)
    parameters: dict[str, Value] = field(default_factory=dict)
    parameter_connectors: list[Connector] = field(default_factory=list)
    description: str = ""   # the ssd:System's description attribute

    def bound_to(self, name: str) -> list[tuple[str, str]]:
        """The (component, parameter) pairs the system parameter ``name`` sets."""
        return [(c.name, var) for c in self.components for var, sp in c.system_bound.items() if sp == name]

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)


def _parse(path: Path):
    # ArchiveError (DOCTYPE, malformed XML) propagates unchanged
    return parse_xml(path)


def _resolve_in_root(root: Path, rel: str, what: str) -> Path:
    if not rel:
        raise SSPError(f"{what}: empty source attribute")
    if rel.startswith("file:"):
        rel = rel[5:]
    if "\\" in rel or rel.startswith("/") or "://" in rel:
        raise SSPError(f"{what}: unsupported source {rel!r} (must be a relative path inside the archive)")
    p = Path(root, *[x for x in rel.split("/") if x not in ("", ".")])
    root_r = root.resolve()
    pr = p.resolve()
    if os.path.commonpath([str(root_r), str(pr)]) != str(root_r):
        raise SSPError(f"{what}: source {rel!r} points outside the archive")
    if not pr.is_file():
        raise SSPError(f"{what}: source file {rel!r} not found in the archive")
    return pr


def _parse_value(param_name: str, el, where: str) -> Value:
    for child in el:
        if not isinstance(child.tag, str) or not child.tag.startswith(_SSV):
            continue
        kind = child.tag[len(_SSV):]
        v = child.get("value")
        if v is None:
            raise SSPError(f"{where}: parameter {param_name!r} has no value attribute")
        try:
            if kind == "Real":
                return float(v)
            if kind in ("Integer", "Enumeration"):
                return int(v)
            if kind == "Boolean":
                vl = v.strip().lower()
                if vl in ("true", "1"):
                    return True
                if vl in ("false", "0"):
                    return False
                raise ValueError(v)
            if kind == "String":
                return v
        except ValueError:
            raise SSPError(f"{where}: parameter {param_name!r}: invalid {kind} value {v!r}") from None
        raise SSPError(f"{where}: parameter {param_name!r}: unsupported type ssv:{kind}")
    raise SSPError(f"{where}: parameter {param_name!r} has no value element")


def _parse_parameter_set(pset, where: str, prefix: str) -> dict[str, Value]:
    if pset.tag != _SSV + "ParameterSet":
        raise SSPError(f"{where}: expected ssv:ParameterSet, found {pset.tag}")
    values: dict[str, Value] = {}
    for p in pset.iterfind("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        if not name:
            raise SSPError(f"{where}: ssv:Parameter without name")
        if prefix:
            if not name.startswith(prefix):
                # not meant for this component
                continue
            name = name[len(prefix):]
        if name in values:
            raise SSPError(f"{where}: parameter {name!r} defined twice")
        values[name] = _parse_value(name, p, where)
    return values


def read_ssv(path) -> dict[str, Value]:
    """Read a stand-alone .ssv parameter file."""
    path = Path(path)
    return _parse_parameter_set(_parse(path).getroot(), path.name, "")


def _binding_set(b, where: str, root: Path, source_tree: bool):
    """The parameter set element a ssd:ParameterBinding binds, and its description."""
    src = b.get("source")
    if src:
        src = src.split("#", 1)[0]
        if source_tree and src.startswith("resources/"):
            src = src[len("resources/"):]      # packing.pack puts the folder's files under resources/
        p = _resolve_in_root(root, src, where)
        return _parse(p).getroot(), f"{where} ({src})"
    pv = b.find("ssd:ParameterValues", NS)
    if pv is None:
        raise SSPError(f"{where}: neither source nor ssd:ParameterValues given")
    psets = [c for c in pv if isinstance(c.tag, str)]
    if len(psets) != 1:
        raise SSPError(f"{where}: ssd:ParameterValues must contain exactly one ssv:ParameterSet")
    return psets[0], where


def _mapping(b, where: str) -> dict[str, str] | None:
    """An inline ssd:ParameterMapping's entries: the set's name -> the element's parameter (None:
    no mapping; only inline ssm:ParameterMapping is read)."""
    pm = b.find("ssd:ParameterMapping", NS)
    if pm is None:
        return None
    if pm.get("source"):
        raise SSPError(f"{where}: an external ssm parameter mapping is not supported (give it inline)")
    entries = {}
    for e in pm.iterfind("ssm:ParameterMapping/ssm:MappingEntry", NS):
        if not e.get("source") or not e.get("target"):
            raise SSPError(f"{where}: ssm:MappingEntry needs source and target")
        entries[e.get("source")] = e.get("target")
    return entries


def _parse_bindings(comp_el, comp_name: str, root: Path, source_tree: bool = False, own: bool = False,
                    origin: dict[str, str] | None = None) -> tuple[dict[str, Value], dict[str, str]]:
    """The values of an element's ParameterBindings, later bindings overriding earlier ones, and
    the parameters bound through a mapping to the system's parameters (parameter -> system
    parameter; the binding of the system's own set, SSP 1.0 ssm:ParameterMapping: only the
    mapped names are applied, under their target names).  A mapped value that contradicts the
    element's own value for the same parameter is refused, naming both.  ``origin`` (if given)
    gets, per parameter, where its value comes from (Component.parameter_origin)."""
    origin = {} if origin is None else origin
    values: dict[str, Value] = {}
    bound: dict[str, str] = {}
    for b in comp_el.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        where = f"{comp_name if own else f'component {comp_name!r}'} parameter binding"
        pset, where = _binding_set(b, where, root, source_tree)
        got = _parse_parameter_set(pset, where, b.get("prefix", "") or "")
        mapping = _mapping(b, where)
        if mapping is None:
            values.update(got)
            origin.update(dict.fromkeys(got, b.get("source", "").split("#", 1)[0] or "inline"))
            continue
        for src, target in mapping.items():
            if src not in got:
                raise SSPError(f"{where}: mapped parameter {src!r} is not in the set")
            if target in values and values[target] != got[src]:
                raise SSPError(f"{comp_name}.{target} = {values[target]!r} contradicts the system parameter "
                               f"{src} = {got[src]!r} bound to it; set {src} (the system's) instead")
            values[target] = got[src]
            bound[target] = src
            origin[target] = f"system parameter {src}"
    return values, bound


def _connector_unit(conn_el) -> str:
    for child in conn_el:
        if isinstance(child.tag, str) and child.tag == _SSC + "Real":
            return child.get("unit", "")
    return ""


def _connector_type(conn_el) -> str | None:
    for child in conn_el:
        if isinstance(child.tag, str) and child.tag.startswith(_SSC):
            t = child.tag[len(_SSC):]
            if t in CONNECTOR_TYPES:
                return t
    return None


def component_path(system: System, comp: Component) -> Path:
    """Absolute path of a component's FMU inside the extracted archive."""
    return _resolve_in_root(system.root, comp.source, f"component {comp.name!r}")


MULTIRATE_ANNOTATION = "org.hydroleg.multirate"


def _step_multiplier(el, name: str) -> int:
    """<ssd:Annotations><ssc:Annotation type="org.hydroleg.multirate"><StepMultiplier value="N"/>"""
    for ann in el.iterfind("ssd:Annotations/ssc:Annotation", NS):
        if ann.get("type") != MULTIRATE_ANNOTATION:
            continue
        for child in ann:
            if not isinstance(child.tag, str) or not child.tag.endswith("StepMultiplier"):
                continue
            try:
                n = int(child.get("value", ""))
            except ValueError:
                n = 0
            if n < 1:
                raise SSPError(f"component {name!r}: StepMultiplier value must be an integer >= 1, "
                               f"got {child.get('value')!r}")
            return n
    return 1


SAMPLED_ANNOTATION = "org.hydroleg.sampled"


def _sampled(el) -> bool:
    """<ssd:Annotations><ssc:Annotation type="org.hydroleg.sampled"/>: the component is a
    sampled-data controller or filter (Gauss-Seidel steps it before the rest)."""
    return any(ann.get("type") == SAMPLED_ANNOTATION for ann in el.iterfind("ssd:Annotations/ssc:Annotation", NS))


DELAY_LINE_ANNOTATION = "org.hydroleg.delay-line"


def _delay_line(el) -> bool:
    """<ssd:Connection ...><ssd:Annotations><ssc:Annotation type="org.hydroleg.delay-line"/>:
    the connection is one end of a transmission line (TLM) whose delay is the communication
    step: the value sent at t is the one to use over [t, t + h].  The iterative master feeds
    it its value at the start of the step (as Jacobi) instead of iterating it."""
    return any(ann.get("type") == DELAY_LINE_ANNOTATION
               for ann in el.iterfind("ssd:Annotations/ssc:Annotation", NS))


def read_ssd(folder, source_tree: bool = False) -> System:
    """Parse ``folder/SystemStructure.ssd`` of an extracted SSP into a :class:`System`.

    source_tree: the folder is a system's source folder (``ssp/systems/<name>/``, what
    packing.pack zips): a binding's ``resources/<x>.ssv`` is the folder's ``<x>.ssv`` and
    the FMUs (built elsewhere) are not looked for."""
    root = Path(folder)
    ssd_path = root / "SystemStructure.ssd"
    if not ssd_path.is_file():
        raise SSPError(f"SystemStructure.ssd not found in {root}")
    doc = _parse(ssd_path).getroot()
    if doc.tag != _SSD + "SystemStructureDescription":
        raise SSPError(f"SystemStructure.ssd: root element is {doc.tag}, "
                       "expected ssd:SystemStructureDescription (SSP 1.0)")
    sys_el = doc.find("ssd:System", NS)
    if sys_el is None:
        raise SSPError("SystemStructure.ssd: no ssd:System element")
    sys_name = sys_el.get("name") or doc.get("name") or "system"
    components = _read_components(sys_el, root, source_tree)
    params, pconns = _system_parameters(sys_el, root, source_tree, components)
    by_name = {c.name: c for c in components}
    connections = _read_connections(sys_el, by_name)
    bonds = _read_power_bonds(sys_el, by_name, connections)
    de = _default_experiment(doc)
    return System(sys_name, components, connections, de, root, bonds, _run_defaults(doc, de), params, pconns,
                  sys_el.get("description", ""))


def _read_components(sys_el, root: Path, source_tree: bool) -> list[Component]:
    components: list[Component] = []
    names: set[str] = set()
    elements = sys_el.find("ssd:Elements", NS)
    for el in (elements if elements is not None else []):
        if not isinstance(el.tag, str):
            continue
        if el.tag == _SSD + "System":
            raise SSPError(f"nested system {el.get('name')!r}: only flat systems are supported")
        if el.tag == _SSD + "SignalDictionaryReference":
            raise SSPError("signal dictionaries are not supported")
        if el.tag != _SSD + "Component":
            continue
        name = el.get("name")
        if not name:
            raise SSPError("ssd:Component without name attribute")
        if name in names:
            raise SSPError(f"duplicate component name {name!r}")
        names.add(name)
        ctype = el.get("type", "application/x-fmu-sharedlibrary")
        if ctype != "application/x-fmu-sharedlibrary":
            raise SSPError(f"component {name!r}: unsupported component type {ctype!r}")
        source = el.get("source") or ""
        if not source_tree:
            _resolve_in_root(root, source, f"component {name!r}")
        origin: dict[str, str] = {}
        values, bound = _parse_bindings(el, name, root, source_tree, origin=origin)
        components.append(Component(name, source, _read_connectors(el, name), values,
                                    _step_multiplier(el, name), _sampled(el), bound, origin))
    return components


def _system_parameters(sys_el, root: Path, source_tree: bool, components: list[Component]):
    """The system's parameter connectors and their values (its own ParameterBindings); each
    component's system-bound parameter checked: a system parameter that exists, and the same
    value as the system's where the component's own set gives one too."""
    conns = [c for c in _read_connectors(sys_el, "system") if c.kind == "parameter"]
    values, _ = _parse_bindings(sys_el, f"system {sys_el.get('name')!r}", root, source_tree, own=True)
    names = {c.name for c in conns}
    for name in values:
        if name not in names:
            raise SSPError(f"system parameter binding: {name!r} is not a parameter connector of the system")
    for comp in components:
        for var, sp in comp.system_bound.items():
            if sp not in names:
                raise SSPError(f"component {comp.name!r}: {var} is mapped to {sp!r}, not a parameter of the system "
                               f"(its parameters: {', '.join(sorted(names)) or 'none'})")
    return values, conns


def _read_connectors(el, name: str) -> list[Connector]:
    connectors: list[Connector] = []
    seen = set()
    for c in el.iterfind("ssd:Connectors/ssd:Connector", NS):
        cname = c.get("name")
        if not cname:
            raise SSPError(f"component {name!r}: connector without name")
        if cname in seen:
            raise SSPError(f"component {name!r}: duplicate connector name {cname!r}")
        seen.add(cname)
        kind = c.get("kind")
        if kind not in CONNECTOR_KINDS:
            raise SSPError(f"component {name!r}: connector {cname!r} has invalid kind {kind!r}")
        connectors.append(Connector(cname, kind, _connector_type(c), _connector_unit(c), c.get("description", "")))
    return connectors


def _connection_ends(conn: Connection, by_name: dict[str, Component]) -> list[Connector]:
    ends = []
    for role, elem, cname in (("start", conn.start_element, conn.start_connector),
                              ("end", conn.end_element, conn.end_connector)):
        if not elem:
            raise SSPError(f"connection {conn}: {role} refers to a system-level connector "
                           "(only flat systems are supported)")
        comp = by_name.get(elem)
        if comp is None:
            raise SSPError(f"connection {conn}: unknown {role} element {elem!r}")
        k = comp.connector(cname)
        if k is None:
            raise SSPError(f"connection {conn}: unknown {role} connector {cname!r} "
                           f"of component {elem!r}")
        ends.append(k)
    return ends


def _read_connections(sys_el, by_name: dict[str, Component]) -> list[Connection]:
    connections: list[Connection] = []
    connected_inputs: dict[tuple[str, str], Connection] = {}
    for c in sys_el.iterfind("ssd:Connections/ssd:Connection", NS):
        conn = Connection(c.get("startElement") or "", c.get("startConnector") or "",
                          c.get("endElement") or "", c.get("endConnector") or "", _delay_line(c))
        start, end = _connection_ends(conn, by_name)
        if start.type and end.type and start.type != end.type:
            raise SSPError(f"connection {conn}: type mismatch ({start.type} -> {end.type})")
        if start.kind not in SOURCE_KINDS:
            raise SSPError(f"connection {conn}: start connector is of kind {start.kind!r}, "
                           "expected output, parameter or calculatedParameter")
        if end.kind != "input":
            raise SSPError(f"connection {conn}: end connector is of kind {end.kind!r}, expected input")
        key = (conn.end_element, conn.end_connector)
        if key in connected_inputs:
            raise SSPError(f"input {conn.end_element}.{conn.end_connector} is connected twice "
                           f"({connected_inputs[key]} and {conn})")
        connected_inputs[key] = conn
        connections.append(conn)
    return connections


def _default_experiment(doc) -> dict[str, float]:
    default_experiment: dict[str, float] = {}
    de = doc.find("ssd:DefaultExperiment", NS)
    if de is not None:
        for attr in ("startTime", "stopTime", "stepSize"):
            v = de.get(attr)
            if v is not None:
                try:
                    default_experiment[attr] = float(v)
                except ValueError:
                    raise SSPError(f"ssd:DefaultExperiment: invalid {attr} {v!r}") from None
    return default_experiment


def _run_defaults(doc, de: dict[str, float]) -> RunDefaults:
    """The system's RunDefaults: the DefaultExperiment's times and our annotation's master,
    step and options (see DEFAULT_EXPERIMENT_ANNOTATION)."""
    run = None
    for ann in doc.iterfind("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation", NS):
        if ann.get("type") == DEFAULT_EXPERIMENT_ANNOTATION:
            run = next((el for el in ann.iter() if isinstance(el.tag, str) and el.tag.endswith("}Run")), None)
    step, master, options = de.get("stepSize"), FALLBACK_MASTER, {}
    if run is not None:
        master = run.get("master") or FALLBACK_MASTER
        step = _annotated_float(run.get("stepSize"), "stepSize") if run.get("stepSize") else step
        for opt in run:
            if isinstance(opt.tag, str) and opt.tag.endswith("}Option"):
                name, value = opt.get("name") or "", opt.get("value") or ""
                if not name:
                    raise SSPError(f"{DEFAULT_EXPERIMENT_ANNOTATION}: an Option without a name")
                options[name] = value if name == "coupling" else _annotated_float(value, name)
    if step is not None and not (step > 0 and step < float("inf")):
        raise SSPError(f"{DEFAULT_EXPERIMENT_ANNOTATION}: stepSize must be finite and > 0, got {step!r}")
    return RunDefaults(de.get("startTime", 0.0), de.get("stopTime"), step, master, options, run is not None)


def _annotated_float(text, name: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise SSPError(f"{DEFAULT_EXPERIMENT_ANNOTATION}: {name} {text!r} is not a number") from None


POWER_BONDS_ANNOTATION = "org.hydroleg.power-bonds"


def _read_power_bonds(sys_el, by_name: dict[str, Component], connections: list[Connection]) -> list[PowerBond]:
    """<ssd:System>...<ssd:Annotations><ssc:Annotation type="org.hydroleg.power-bonds">
    <hl:PowerBonds><hl:PowerBond name="N" power="p q"><hl:Side element="A" effort="e" flow="f"/><hl:Side .../>
    </hl:PowerBond>...</hl:PowerBonds> (the SSP schema allows one element in an Annotation):
    each side's effort and flow are Real connectors of its element, each
    connected to the other side's element (the pair of connections that carries the power).
    A transmission line between them: line="tlm" impedance="Zc_A" delay="T_line", parameters
    of side a's element (docs/energy.md)."""
    bonds: list[PowerBond] = []
    for ann in sys_el.iterfind("ssd:Annotations/ssc:Annotation", NS):
        if ann.get("type") != POWER_BONDS_ANNOTATION:
            continue
        for el in ann.iter():   # the bonds, in one container element (an Annotation holds one)
            if not isinstance(el.tag, str) or el.tag.rsplit("}", 1)[-1] != "PowerBond":
                continue
            name = el.get("name") or ""
            sides = [BondSide(s.get("element") or "", s.get("effort") or "", s.get("flow") or "")
                     for s in el if isinstance(s.tag, str) and s.tag.endswith("Side")]
            if not name or any(b.name == name for b in bonds):
                raise SSPError(f"power bond {name!r}: needs a unique, non-empty name")
            if len(sides) != 2:
                raise SSPError(f"power bond {name!r}: needs exactly two Side elements, got {len(sides)}")
            for side, other in (sides, sides[::-1]):
                _check_bond_side(name, side, other, by_name, connections)
            line, imp = el.get("line") or "", el.get("impedance") or ""
            if bool(line) != bool(imp):
                raise SSPError(f"power bond {name!r}: a line needs both 'line' and 'impedance'")
            bonds.append(PowerBond(name, sides[0], sides[1], el.get("power") or "", line, imp,
                                   el.get("delay") or ""))
    return bonds


def _check_bond_side(name: str, side: BondSide, other: BondSide, by_name: dict[str, Component],
                     connections: list[Connection]) -> None:
    comp = by_name.get(side.element)
    if comp is None:
        raise SSPError(f"power bond {name!r}: unknown element {side.element!r}")
    for cname in (side.effort, side.flow):
        k = comp.connector(cname)
        if k is None or k.type not in (None, "Real"):
            raise SSPError(f"power bond {name!r}: {side.element}.{cname} is not a Real connector")
        linked = any((c.start_element, c.start_connector, c.end_element) == (side.element, cname, other.element)
                     or (c.end_element, c.end_connector, c.start_element) == (side.element, cname, other.element)
                     for c in connections)
        if not linked:
            raise SSPError(f"power bond {name!r}: {side.element}.{cname} is not connected to {other.element!r}")
