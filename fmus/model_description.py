"""modelDescription pieces from a component's table, shared by both builders.

fmus/build.py adds them to pythonfmu's FMI 2.0 modelDescription; fmus/native.py
writes whole FMI 2.0 and FMI 3.0 modelDescriptions from them.  One variable
list (``variables``), so both FMUs of a component have the same variables,
value references (table order: parameters, inputs, outputs, calculated, from
0), units, ranges and descriptions.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from . import table as tbl
from .units import BASE, base_unit

CAUSALITY = {"parameters": "parameter", "inputs": "input", "outputs": "output",
             "calculated": "calculatedParameter"}
VARIABILITY = {"parameters": "fixed", "inputs": "continuous", "outputs": "continuous", "calculated": "fixed"}
LOG_CATEGORIES = (("logStatusWarning", "Log messages with status Warning."),
                  ("logStatusDiscard", "Log messages with status Discard."),
                  ("logStatusError", "Log messages with status Error."),
                  ("logStatusFatal", "Log messages with status Fatal."),
                  ("logAll", "Log all messages."))


@dataclass(frozen=True)
class Variable:
    """One FMU variable of a table entry."""
    var: tbl.Var
    vr: int

    @property
    def causality(self) -> str:
        return CAUSALITY[self.var.section]

    @property
    def variability(self) -> str:
        return VARIABILITY[self.var.section]

    @property
    def initial(self) -> str | None:
        return "calculated" if self.var.section == "calculated" else None

    @property
    def has_start(self) -> bool:
        return self.var.section in ("parameters", "inputs")

    def start_text(self) -> str:
        v = self.var.start
        if self.var.type == "Boolean":
            return "true" if v else "false"
        if self.var.type == "Integer":
            return str(int(v))
        return repr(float(v))

    def bounds(self) -> dict[str, str]:
        """min / max of a Real parameter (finite bounds only, as in the pythonfmu FMU)."""
        if self.var.type != "Real" or self.var.section != "parameters":
            return {}
        out = {}
        if math.isfinite(self.var.lo):
            out["min"] = repr(self.var.lo)
        if math.isfinite(self.var.hi):
            out["max"] = repr(self.var.hi)
        return out


def variables(table: tbl.Table) -> list[Variable]:
    return [Variable(v, vr) for vr, v in enumerate(table.variables)]


def unit_definitions(units) -> ET.Element:
    """<UnitDefinitions> of the given unit strings (sorted; FMI 2.0 and 3.0 alike)."""
    ud = ET.Element("UnitDefinitions")
    for u in sorted(set(units)):
        unit_el = ET.SubElement(ud, "Unit", name=u)
        exps = base_unit(u)
        if exps is not None:   # None: a fractional exponent, which FMI cannot express
            ET.SubElement(unit_el, "BaseUnit", {k: str(exps[k]) for k in BASE if k in exps})
    return ud


def real_units(table: tbl.Table) -> list[str]:
    return sorted({v.unit for v in table.variables if v.type == "Real"})


def fmi2_model_structure(ms: ET.Element, causalities: list[tuple[str, str]]) -> None:
    """Fill an FMI 2.0 <ModelStructure> from (name, causality) in ModelVariables order.

    Outputs change only in doStep (no direct feedthrough: an input set at t
    reaches the outputs at t + h), so their dependencies are empty;
    InitialUnknowns lists every output and calculated parameter (dependencies
    omitted: they depend on all parameters) as FMI 2.0 asks."""
    for old in list(ms):
        ms.remove(old)
    index = {name: i + 1 for i, (name, _) in enumerate(causalities)}
    outputs = [n for n, c in causalities if c == "output"]
    calculated = [n for n, c in causalities if c == "calculatedParameter"]
    if outputs:
        out_el = ET.SubElement(ms, "Outputs")
        for n in outputs:
            ET.SubElement(out_el, "Unknown", index=str(index[n]), dependencies="")
    if outputs or calculated:
        init_el = ET.SubElement(ms, "InitialUnknowns")
        for n in sorted(outputs + calculated, key=index.get):
            ET.SubElement(init_el, "Unknown", index=str(index[n]))


def log_categories() -> ET.Element:
    el = ET.Element("LogCategories")
    for name, text in LOG_CATEGORIES:
        ET.SubElement(el, "Category", name=name, description=text)
    return el


# Annotations of ours, FMI 2.0: <VendorAnnotations><Tool name="org.hydroleg"><StartOfStepInputs names="a b"/>;
# FMI 3.0: <Annotations><Annotation type="org.hydroleg"><StartOfStepInputs names="a b"/>
VENDOR = "org.hydroleg"


def vendor_annotations(table: tbl.Table, version: int = 2) -> ET.Element | None:
    """Our annotations of a table (its start-of-step inputs), or None: FMI 2.0 <VendorAnnotations>
    <Tool>, FMI 3.0 <Annotations><Annotation type=...>."""
    names = table.start_of_step_inputs
    if not names:
        return None
    outer, inner = ("VendorAnnotations", "Tool") if version == 2 else ("Annotations", "Annotation")
    el = ET.Element(outer)
    ET.SubElement(ET.SubElement(el, inner, **({"name": VENDOR} if version == 2 else {"type": VENDOR})),
                  "StartOfStepInputs", names=" ".join(names))
    return el


def start_of_step_inputs(fmu: str | Path) -> frozenset[str]:
    """The start-of-step inputs an FMU (.fmu archive or extracted folder) declares in its
    modelDescription's VendorAnnotations (FMI 3.0: Annotations; none for FMUs not built here)."""
    fmu = Path(fmu)
    if fmu.is_dir():
        data = (fmu / "modelDescription.xml").read_bytes()
    else:
        with zipfile.ZipFile(fmu) as z:
            data = z.read("modelDescription.xml")
    root = ET.fromstring(data)
    names: set[str] = set()
    tools = [(t, t.get("name")) for t in root.iterfind("VendorAnnotations/Tool")] + \
        [(a, a.get("type")) for a in root.iterfind("Annotations/Annotation")]   # FMI 2.0, FMI 3.0
    for tool, name in tools:
        if name == VENDOR:
            for el in tool.iterfind("StartOfStepInputs"):
                names.update((el.get("names") or "").split())
    return frozenset(names)


def to_bytes(root: ET.Element) -> bytes:
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")
