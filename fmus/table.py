"""The one parameter table of a component (``components/<name>/<Model>.toml``).

Each variable is one line: name = { start, unit, range, description } under
``[parameters]``, ``[inputs]``, ``[outputs]`` or ``[calculated]``
(calculated parameters are computed by the core at initialisation).  The same
table generates the C header of the core (indices and valid ranges), the FMU
variables of the slave and the units of the modelDescription, so a value lives
in one place only.
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .units import base_unit

SECTIONS = ("parameters", "inputs", "outputs", "calculated")
# an input's `hold`: "start" = the core takes it as the value at the start of the step and
# extrapolates it over the step itself (e.g. a rod position with the rod velocity): an implicit
# master must give it the value at t, not an iterate at t + h (docs/masters.md)
HOLDS = ("", "start")
_RANGE = re.compile(r"^\s*([\[(])\s*([^,]+?)\s*,\s*([^,]+?)\s*([\])])\s*$")


@dataclass(frozen=True)
class Var:
    name: str
    section: str            # parameters | inputs | outputs | calculated
    index: int              # index in the core's array for that section
    type: str               # Real | Integer | Boolean
    start: float
    unit: str
    lo: float
    hi: float
    lo_open: bool
    hi_open: bool
    description: str
    hold: str = ""          # inputs: "start" = the value at the start of the step, which the
                            # core extrapolates itself (HOLDS); "" = held over the step as given

    @property
    def range_text(self) -> str:
        def f(v):
            return ("-inf" if v < 0 else "inf") if math.isinf(v) else f"{v:.6g}"
        return f"{'(' if self.lo_open else '['}{f(self.lo)}, {f(self.hi)}{')' if self.hi_open else ']'}"

    def in_range(self, v: float) -> bool:
        if not math.isfinite(v):
            return False
        ok_lo = v > self.lo if self.lo_open else v >= self.lo
        ok_hi = v < self.hi if self.hi_open else v <= self.hi
        return ok_lo and ok_hi


def parse_range(text: str) -> tuple[float, float, bool, bool]:
    m = _RANGE.match(text)
    if not m:
        raise ValueError(f"bad range {text!r}: write e.g. '(0, inf)' or '[0, 1]'")
    lo, hi = float(m.group(2)), float(m.group(3))
    if lo > hi:
        raise ValueError(f"bad range {text!r}: lower bound above upper bound")
    return lo, hi, m.group(1) == "(", m.group(4) == ")"


@dataclass(frozen=True)
class Table:
    model: str
    description: str
    variables: tuple[Var, ...]

    def section(self, name: str) -> list[Var]:
        return [v for v in self.variables if v.section == name]

    @property
    def parameters(self):
        return self.section("parameters")

    @property
    def inputs(self):
        return self.section("inputs")

    @property
    def outputs(self):
        """Core outputs: the [outputs] then the [calculated] entries (one C array)."""
        return self.section("outputs") + self.section("calculated")

    @property
    def start_of_step_inputs(self) -> list[str]:
        """The inputs the core takes as their value at the start of the step (hold = "start")."""
        return [v.name for v in self.inputs if v.hold == "start"]

    def by_name(self) -> dict[str, Var]:
        return {v.name: v for v in self.variables}


def load(path: str | Path) -> Table:
    path = Path(path)
    data = tomllib.loads(path.read_text())
    model = data.get("model")
    if not model:
        raise ValueError(f"{path}: missing 'model = \"Name\"'")
    variables: list[Var] = []
    seen: set[str] = set()
    for section in SECTIONS:
        entries = data.get(section, {})
        base = len(data.get("outputs", {})) if section == "calculated" else 0
        for i, (name, spec) in enumerate(entries.items()):
            if name in seen:
                raise ValueError(f"{path}: variable {name} declared twice")
            seen.add(name)
            if "description" not in spec or "unit" not in spec:
                raise ValueError(f"{path}: {name} needs a unit and a description")
            try:
                base_unit(spec["unit"])
            except ValueError as e:
                raise ValueError(f"{path}: {name}: {e}") from None
            vtype = spec.get("type", "Real")
            start = spec.get("start", 0.0)
            start = float(start) if not isinstance(start, bool) else float(start)
            default_range = "[0, 1]" if vtype == "Boolean" else "(-inf, inf)"
            lo, hi, lo_open, hi_open = parse_range(spec.get("range", default_range))
            hold = spec.get("hold", "")
            if hold not in HOLDS or (hold and section != "inputs"):
                raise ValueError(f"{path}: {name}: hold = {hold!r}: only inputs take hold, one of {HOLDS}")
            var = Var(name, section, base + i, vtype, start, spec["unit"], lo, hi,
                      lo_open, hi_open, spec["description"], hold)
            if section == "parameters" and not var.in_range(start):
                raise ValueError(f"{path}: default of {name} = {start} outside {var.range_text}")
            variables.append(var)
    return Table(model, data.get("description", ""), tuple(variables))


def _c_double(v: float) -> str:
    if math.isinf(v):
        return "HUGE_VAL" if v > 0 else "-HUGE_VAL"
    return repr(float(v))


def c_header(table: Table) -> str:
    """The generated <Model>_vars.h: indices and hl_var_info arrays."""
    guard = f"HL_{table.model.upper()}_VARS_H"
    lines = [f"/* generated from {table.model}.toml by fmus/table.py: do not edit */",
             f"#ifndef {guard}", f"#define {guard}", "#include <math.h>", '#include "hl_core.h"', ""]

    def block(prefix, items, count_name, info_name):
        lines.append("enum {")
        for v in items:
            lines.append(f"    {prefix}{v.name} = {v.index},")
        lines.append(f"    {count_name} = {len(items)}")
        lines.append("};")
        if items:
            lines.append(f"static const hl_var_info {info_name}[{count_name}] = {{")
            for v in items:
                lines.append(f'    {{"{v.name}", "{v.unit}", {_c_double(v.lo)}, {_c_double(v.hi)}, '
                             f"{int(v.lo_open)}, {int(v.hi_open)}}},")
            lines.append("};")
        lines.append("")

    block("P_", table.parameters, "NP", "PARAM_INFO")
    block("U_", table.inputs, "NU", "INPUT_INFO")
    block("Y_", table.outputs, "NY", "OUTPUT_INFO")
    lines.append(f"#endif /* {guard} */")
    return "\n".join(lines) + "\n"


def path_of(model: str) -> Path:
    """The table <model>.toml of the component folder that holds it (components/<name>/)."""
    from .paths import COMPONENTS
    hits = sorted(COMPONENTS.glob(f"*/{model}.toml"))
    if len(hits) != 1:
        raise KeyError(f"no component with a table {model}.toml" if not hits else f"{model}.toml twice: {hits}")
    return hits[0]


def defaults(model: str) -> dict[str, float]:
    """parameter name -> default (start) of a component's table, by model name: the one helper."""
    return {v.name: v.start for v in load(path_of(model)).parameters}
