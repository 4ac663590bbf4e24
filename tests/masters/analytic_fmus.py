"""Tiny pythonfmu slaves with known exact solutions, for the master tests
(tests/test_masters_analytic.py).  Every slave keeps all of its state in
registered variables, so pythonfmu's default FMU state (the registered
variables) is the complete state and rollback is exact.

Model identifiers and module names start with ``Hla`` / ``hla_`` so that they
collide with no other FMU in the process (each FMU's resources/ is on the one
interpreter's sys.path).
"""
from __future__ import annotations

import re
import textwrap
import zipfile
from pathlib import Path

# x' = -a x + b u, u held over the step: integrated exactly.
FIRST_ORDER = '''
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class HlaFirstOrder(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.a = 1.0
        self.b = 0.0
        self.y0 = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        for p in ("a", "b", "y0"):
            self.register_variable(Real(p, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self.y = self.y0

    def do_step(self, current_time, step_size):
        e = math.exp(-self.a * step_size)
        self.y = self.y * e + self.b * self.u * (1.0 - e) / self.a
        return True
'''

# y = g x + r at once (direct feedthrough, declared in ModelStructure).
FEEDTHROUGH = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class HlaFeedthrough(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.y = 0.0
        self.g = 1.0
        self.r = 0.0
        self.register_variable(Real("x", causality=Fmi2Causality.input, setter=self._set_x))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        for p in ("g", "r"):
            self.register_variable(Real(p, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def _set_x(self, value):
        self.x = value
        self.y = self.g * self.x + self.r

    def exit_initialization_mode(self):
        self.y = self.g * self.x + self.r

    def do_step(self, current_time, step_size):
        self.y = self.g * self.x + self.r
        return True
'''

# m x'' = F, F held over the step: integrated exactly.
MASS = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class HlaMass(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.F = 0.0
        self.x = 0.0
        self.v = 0.0
        self.m = 1.0
        self.x0 = 0.0
        self.register_variable(Real("F", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Real("v", causality=Fmi2Causality.output))
        for p in ("m", "x0"):
            self.register_variable(Real(p, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        acc = self.F / self.m
        self.x = self.x + self.v * step_size + 0.5 * acc * step_size * step_size
        self.v = self.v + acc * step_size
        return True
'''

# F = -k x - c v of the inputs held over the step (reported at the step's end).
SPRING = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class HlaSpring(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.v = 0.0
        self.F = 0.0
        self.k = 1.0
        self.c = 0.0
        self.register_variable(Real("x", causality=Fmi2Causality.input))
        self.register_variable(Real("v", causality=Fmi2Causality.input))
        self.register_variable(Real("F", causality=Fmi2Causality.output))
        for p in ("k", "c"):
            self.register_variable(Real(p, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self.F = -self.k * self.x - self.c * self.v

    def do_step(self, current_time, step_size):
        self.F = -self.k * self.x - self.c * self.v
        return True
'''

# Mass m1 on a spring k whose far end moves with the held input v2: with d = x1 - x2,
# d'' = -(k/m1) d over the step (x2' = v2 held), integrated exactly.  Outputs: the spring's force
# on the far end F = k d, the mass's velocity v1.  Its energy m1 v1^2/2 + F^2/(2k) changes by
# exactly -integral(F v2) over a step: the power it sends through the far end is F v2.
SPRING_MASS = '''
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class HlaSpringMass(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.v2 = 0.0
        self.F = 0.0
        self.v1 = 0.0
        self.d = 0.0
        self.m1 = 1.0
        self.k = 1.0
        self.d0 = 0.0
        self.register_variable(Real("v2", causality=Fmi2Causality.input))
        self.register_variable(Real("F", causality=Fmi2Causality.output))
        self.register_variable(Real("v1", causality=Fmi2Causality.output))
        self.register_variable(Real("d", causality=Fmi2Causality.local))
        for p in ("m1", "k", "d0"):
            self.register_variable(Real(p, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self.d = self.d0
        self.F = self.k * self.d

    def do_step(self, current_time, step_size):
        w = math.sqrt(self.k / self.m1)
        c, s = math.cos(w * step_size), math.sin(w * step_size)
        dd = self.v1 - self.v2
        self.d, dd = self.d * c + dd / w * s, -self.d * w * s + dd * c
        self.v1 = dd + self.v2
        self.F = self.k * self.d
        return True
'''

# y = base - jump sign(x - centre) at once (sign(0) = 1): a switching law whose loop with y -> x has no
# fixed point (the map jumps across the diagonal at x = centre).
SWITCH = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class HlaSwitch(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.y = 0.0
        self.base = 0.0
        self.jump = 1.0
        self.centre = 0.0
        self.register_variable(Real("x", causality=Fmi2Causality.input, setter=self._set_x))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        for p in ("base", "jump", "centre"):
            self.register_variable(Real(p, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def _law(self):
        d = self.x - self.centre
        return self.base - self.jump * (1.0 if d >= 0 else -1.0)

    def _set_x(self, value):
        self.x = value
        self.y = self._law()

    def exit_initialization_mode(self):
        self.y = self._law()

    def do_step(self, current_time, step_size):
        self.y = self._law()
        return True
'''

SLAVES = {  # key: (module name, source, {output: [inputs it depends on directly]})
    "first_order": ("hla_first_order.py", FIRST_ORDER, {"y": []}),
    "feedthrough": ("hla_feedthrough.py", FEEDTHROUGH, {"y": ["x"]}),
    "mass": ("hla_mass.py", MASS, {"x": [], "v": []}),
    "spring": ("hla_spring.py", SPRING, {"F": []}),
    "switch": ("hla_switch.py", SWITCH, {"y": ["x"]}),
    "spring_mass": ("hla_spring_mass.py", SPRING_MASS, {"F": [], "v1": []}),
}


def set_output_dependencies(fmu: Path, deps: dict[str, list[str]]) -> None:
    """Write ModelStructure <Outputs> dependencies into a built FMU (pythonfmu 0.7
    leaves the attribute out, which FMI 2.0 reads as 'depends on everything')."""
    with zipfile.ZipFile(fmu) as z:
        items = {n: z.read(n) for n in z.namelist()}
    md = items["modelDescription.xml"].decode("utf-8")
    names = re.findall(r'<ScalarVariable[^>]*\bname="([^"]+)"', md)
    index = {n: i + 1 for i, n in enumerate(names)}

    def patch(m):
        name = names[int(m.group(1)) - 1]
        if name not in deps:
            return m.group(0)
        d = " ".join(str(index[i]) for i in deps[name])
        return f'<Unknown index="{m.group(1)}" dependencies="{d}"'

    outputs = re.search(r"<Outputs>.*?</Outputs>", md, re.S)
    new = re.sub(r'<Unknown index="(\d+)"', patch, outputs.group(0))
    items["modelDescription.xml"] = (md[:outputs.start()] + new + md[outputs.end():]).encode("utf-8")
    tmp = fmu.with_suffix(".part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for n, data in items.items():
            z.writestr(n, data)
    tmp.replace(fmu)


def build_all(dest: Path) -> dict[str, Path]:
    from pythonfmu.builder import FmuBuilder

    out = {}
    for key, (module, text, deps) in SLAVES.items():
        src = dest / "src" / key
        src.mkdir(parents=True)
        script = src / module
        script.write_text(textwrap.dedent(text))
        fmu = Path(FmuBuilder.build_FMU(script, dest=dest, canGetAndSetFMUstate=True))
        set_output_dependencies(fmu, deps)
        out[key] = fmu
    return out
