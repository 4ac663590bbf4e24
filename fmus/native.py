"""Native FMUs: every component as a plain C FMI 2.0 and FMI 3.0 co-simulation FMU.

From the same C core and parameter table as the pythonfmu FMU (fmus/build.py),
without Python at run time.  For each component and FMI version:

  1. stage sources/: the core, components/common, the FMI layer (fmus/fmi/:
     hl_fmi.c + fmi2Functions.c or fmi3Functions.c), the FMI headers, the
     generated <Model>_vars.h and <Model>_fmi.c (value-reference map, start
     values, token), a Makefile (and buildDescription.xml for FMI 3);
  2. build one shared library per platform with that Makefile (the flags of
     fmus/ccompile.CFLAGS: the linux64 binary computes what the pythonfmu
     FMU's core computes, bit for bit); cross builds only where the compiler
     is installed;
  3. write modelDescription.xml (the variable list of fmus/model_description,
     the pythonfmu FMU's), documentation/index.html (README + table) and
     zip build/native/fmi2/<Model>.fmu, build/native/fmi3/<Model>.fmu.

``python -m hydroleg.fmus.native`` builds every platform whose compiler is present;
``build_all(platforms)`` only the platforms given (ship only what you ran).
"""
from __future__ import annotations

import hashlib
import html
import os
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from . import ccompile, mdhtml, model_description as md, table as tbl
from .build import component_dirs
from .paths import NATIVE_DIR

HERE = Path(__file__).resolve().parent
FMI_DIR = HERE / "fmi"

GENERATOR = "hydroleg.fmus.native"
LINUX_LDFLAGS = "-Wl,--version-script=exports.map"   # export the fmi* functions only
EXPORTS_MAP = "{\n  global: fmi2*; fmi3*;\n  local: *;\n};\n"


@dataclass(frozen=True)
class Platform:
    name: str          # FMI 3.0 platform tuple (binaries/<name>/)
    fmi2: str          # FMI 2.0 binaries folder
    compiler: str      # "" = the system compiler (fmus.ccompile.compiler)
    ext: str
    ldflags: str

    def cc(self) -> str | None:
        if not self.compiler:
            try:
                return ccompile.compiler()
            except RuntimeError:
                return None
        return shutil.which(self.compiler)

    def folder(self, version: int) -> str:
        return self.fmi2 if version == 2 else self.name


PLATFORMS = {p.name: p for p in (
    Platform("x86_64-linux", "linux64", "", ".so", LINUX_LDFLAGS),
    Platform("x86_64-windows", "win64", "x86_64-w64-mingw32-gcc", ".dll", "-static-libgcc"),
    Platform("aarch64-linux", "aarch64-linux", "aarch64-linux-gnu-gcc", ".so", LINUX_LDFLAGS),
)}


def platform(name: str) -> Platform:
    """A platform by its FMI 3 tuple or FMI 2 folder name (linux64, win64, ...)."""
    for p in PLATFORMS.values():
        if name in (p.name, p.fmi2):
            return p
    raise KeyError(f"unknown platform {name!r}: one of {', '.join(PLATFORMS)}")


def available_platforms() -> list[str]:
    """Platforms whose compiler is installed here."""
    return [p.name for p in PLATFORMS.values() if p.cc()]


# What runs a binary of a cross platform here (the tests in tests/native do, and compare it
# with linux64): a platform is shipped by `hydroleg build` only where it can also be run.
RUNNERS = {"x86_64-windows": (("wine64", "wine"), None),
           "aarch64-linux": (("qemu-aarch64",), "/usr/aarch64-linux-gnu/lib")}


def shippable_platforms() -> list[str]:
    """Platforms with a compiler here and, for a cross platform, its emulator (wine, qemu-user)."""
    out = []
    for name in available_platforms():
        progs, sysroot = RUNNERS.get(name, ((), None))
        if progs and not any(shutil.which(p) for p in progs):
            continue
        if sysroot and not Path(sysroot).is_dir():
            continue
        out.append(name)
    return out


# What each cross platform needs here (Debian packages): `make cross-tools` installs them
CROSS_PACKAGES = {"x86_64-windows": ("gcc-mingw-w64-x86-64", "wine64"),
                  "aarch64-linux": ("gcc-aarch64-linux-gnu", "libc6-dev-arm64-cross", "qemu-user")}


def platform_report(built: list[str]) -> str:
    """One line for `hydroleg build`: the platforms the native FMUs carry, and for each other one
    what it needs and how to get it."""
    line = f"native platforms: {', '.join(platform(p).folder(2) for p in built)}"
    missing = [p for p in PLATFORMS if p not in built]
    if not missing:
        return line
    need = "; ".join(f"{platform(p).folder(2)} needs {' '.join(CROSS_PACKAGES.get(p, ()))}" for p in missing)
    return f"{line} (not built: {need}; `make cross-tools` installs them, then `make build`)"


def _fmpy_headers(version: int) -> list[Path]:
    import fmpy
    inc = Path(fmpy.__file__).resolve().parent / "c-code"
    names = (("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h") if version == 2 else
             ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"))
    return [inc / n for n in names]


def input_files(component_dir: Path, version: int) -> list[Path]:
    """Every hand-written file a native FMU is built from (in sources/ under its own name)."""
    common = ccompile.COMMON
    return [*sorted(component_dir.glob("*.c")), *(common / s for s in ccompile.COMMON_SOURCES),
            *sorted(common.glob("*.h")), FMI_DIR / "hl_fmi.h", FMI_DIR / "hl_fmi.c",
            FMI_DIR / f"fmi{version}Functions.c", *_fmpy_headers(version)]


def token(component_dir: Path, table_path: Path, version: int) -> str:
    """GUID / instantiationToken: a hash of the table, the sources and this generator."""
    h = hashlib.sha256(f"fmi{version}".encode())
    for p in (table_path, *input_files(component_dir, version), HERE / "native.py", HERE / "model_description.py"):
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    d = h.hexdigest()
    return f"{{{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}}}"


# ------------------------------------------------------------------ generated C
def model_c(table: tbl.Table, tok: str) -> str:
    """<Model>_fmi.c: the constant tables hl_fmi.c needs (value-reference map, starts, token)."""
    buf = {"parameters": "p", "inputs": "u", "outputs": "y", "calculated": "y"}
    lines = [f"/* generated from {table.model}.toml by fmus/native.py: do not edit */",
             f'#include "{table.model}_vars.h"', '#include "hl_fmi.h"', "",
             "static const hl_fmi_var VARS[] = {"]
    for v in table.variables:
        lines.append(f"    {{\"{v.name}\", '{buf[v.section]}', '{v.type[0]}', {v.index}}},")
    lines.append("};")

    def starts(name, vs):
        values = ", ".join(repr(float(v.start)) for v in vs) or "0.0"
        lines.append(f"static const double {name}[] = {{{values}}};")

    starts("P_START", table.parameters)
    starts("U_START", table.inputs)
    check = "NULL"
    if table.inputs:
        check = "check_inputs"
        lines += ["", "static int check_inputs(const double *u, char *err, size_t errlen)",
                  "{", "    return hl_inputs_finite(INPUT_INFO, NU, u, err, errlen);", "}"]
    lines += ["", "const hl_fmi_core_api HL_FMI_CORE = {",
              "    hl_create, hl_free, hl_step, hl_outputs, hl_last_error, hl_check_param,",
              f"    hl_state_size, hl_get_state, hl_set_state, {check}, hl_check_state", "};",
              f'const hl_fmi_model HL_FMI_MODEL = {{"{table.model}", "{tok}", NP, NU, NY, {len(table.variables)},',
              "                                   VARS, P_START, U_START};", ""]
    return "\n".join(lines)


def c_sources(component_dir: Path, model: str, version: int) -> list[str]:
    """The C files compiled into the binary (names in sources/)."""
    return [*(p.name for p in sorted(component_dir.glob("*.c"))), *ccompile.COMMON_SOURCES,
            f"{model}_fmi.c", "hl_fmi.c", f"fmi{version}Functions.c"]


def makefile(model: str, sources: list[str]) -> str:
    flags = " ".join(ccompile.CFLAGS)
    return f"""# Rebuild the binary of {model} from these sources (generated by fmus/native.py;
# fmus/native.py builds the shipped binaries with this very file).
#   make                                      {model}.so with cc (Linux; binaries/linux64, x86_64-linux)
#   make CC=x86_64-w64-mingw32-gcc EXT=.dll LDFLAGS=-static-libgcc      (win64, x86_64-windows)
#   make CC=aarch64-linux-gnu-gcc                                        (aarch64-linux)
# The C flags are those of the pythonfmu build (fmus/ccompile.CFLAGS): keep them
# to get the same numbers (no -ffast-math, no -march).
MODEL   = {model}
EXT     = .so
CFLAGS  = {flags}
LDFLAGS = {LINUX_LDFLAGS}
SOURCES = {" ".join(sources)}
OUT     = $(MODEL)$(EXT)

$(OUT): $(SOURCES) $(wildcard *.h) exports.map
\t$(CC) $(CFLAGS) -I. $(SOURCES) -o $(OUT) $(LDFLAGS) -lm

clean:
\trm -f $(OUT)

.PHONY: clean
"""


def build_description(model: str, sources: list[str]) -> bytes:
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model,
                       description="Or run the Makefile next to this file (same sources, same flags)")
    opts = " ".join(f for f in ccompile.CFLAGS if not f.startswith("-D") and f not in ("-shared", "-fPIC"))
    sfs = ET.SubElement(bc, "SourceFileSet", language="C99", compilerOptions=opts)
    for s in sources:
        ET.SubElement(sfs, "SourceFile", name=s)
    for f in ccompile.CFLAGS:
        if f.startswith("-D"):
            name, _, value = f[2:].partition("=")
            ET.SubElement(sfs, "PreprocessorDefinition", name=name, value=value)
    ET.SubElement(sfs, "IncludeDirectory", name=".")
    ET.SubElement(bc, "Library", name="m", description="the C math library (libm)")
    return md.to_bytes(root)


def stage_sources(component_dir: Path, table: tbl.Table, version: int, tok: str, dest: Path) -> list[str]:
    """Fill dest (the FMU's sources/) and return the C files of the binary."""
    dest.mkdir(parents=True, exist_ok=True)
    for p in input_files(component_dir, version):
        shutil.copy2(p, dest / p.name)
    (dest / f"{table.model}_vars.h").write_text(tbl.c_header(table))
    (dest / f"{table.model}_fmi.c").write_text(model_c(table, tok))
    (dest / "exports.map").write_text(EXPORTS_MAP)
    sources = c_sources(component_dir, table.model, version)
    (dest / "Makefile").write_text(makefile(table.model, sources))
    if version == 3:
        (dest / "buildDescription.xml").write_bytes(build_description(table.model, sources))
    return sources


def compile_binary(sources_dir: Path, model: str, plat: Platform, out: Path) -> Path:
    """Run the shipped Makefile for one platform (in a copy: sources/ stays clean)."""
    cc = plat.cc()
    if not cc:
        raise RuntimeError(f"no compiler for {plat.name} ({plat.compiler or 'cc'})")
    with tempfile.TemporaryDirectory(prefix=f"hl_native_{plat.name}_") as td:
        work = Path(td) / "src"
        shutil.copytree(sources_dir, work)
        cmd = ["make", "-s", "-C", str(work), f"CC={cc}", f"EXT={plat.ext}", f"LDFLAGS={plat.ldflags}"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode:
            raise RuntimeError(f"{model} for {plat.name}: {' '.join(cmd)}\n{r.stdout}{r.stderr}")
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(work / f"{model}{plat.ext}", out)
    return out


# ------------------------------------------------------------------ modelDescription
_FMI2_TYPE = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"}
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def _type_attrs(v: md.Variable) -> dict[str, str]:
    a = {}
    if v.has_start:
        a["start"] = v.start_text()
    if v.var.type == "Real":
        a["unit"] = v.var.unit
        a.update(v.bounds())
    return a


def model_description_fmi2(table: tbl.Table, tok: str, sources: list[str]) -> bytes:
    root = ET.Element("fmiModelDescription", fmiVersion="2.0", modelName=table.model, guid=tok,
                      description=table.description, generationTool=GENERATOR,
                      variableNamingConvention="structured", numberOfEventIndicators="0")
    cs = ET.SubElement(root, "CoSimulation", modelIdentifier=table.model, needsExecutionTool="false",
                       canHandleVariableCommunicationStepSize="true", canInterpolateInputs="false",
                       maxOutputDerivativeOrder="0", canRunAsynchronuously="false",
                       canBeInstantiatedOnlyOncePerProcess="false", canNotUseMemoryManagementFunctions="true",
                       canGetAndSetFMUstate="true", canSerializeFMUstate="true",
                       providesDirectionalDerivative="false")
    files = ET.SubElement(cs, "SourceFiles")
    for s in sources:
        ET.SubElement(files, "File", name=s)
    root.append(md.unit_definitions(md.real_units(table)))
    root.append(md.log_categories())
    va = md.vendor_annotations(table)
    if va is not None:
        root.append(va)
    mv = ET.SubElement(root, "ModelVariables")
    for v in md.variables(table):
        attrs = dict(name=v.var.name, valueReference=str(v.vr), description=v.var.description,
                     causality=v.causality, variability=v.variability)
        if v.initial:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        ET.SubElement(sv, _FMI2_TYPE[v.var.type], _type_attrs(v))
    ms = ET.SubElement(root, "ModelStructure")
    md.fmi2_model_structure(ms, [(v.var.name, v.causality) for v in md.variables(table)])
    return md.to_bytes(root)


def model_description_fmi3(table: tbl.Table, tok: str) -> bytes:
    """FMI 3.0: the same variables and value references, plus the independent
    variable `time` (value reference = number of table variables)."""
    root = ET.Element("fmiModelDescription", fmiVersion="3.0", modelName=table.model, instantiationToken=tok,
                      description=table.description, generationTool=GENERATOR,
                      variableNamingConvention="structured")
    ET.SubElement(root, "CoSimulation", modelIdentifier=table.model, needsExecutionTool="false",
                  canBeInstantiatedOnlyOncePerProcess="false", canGetAndSetFMUState="true",
                  canSerializeFMUState="true", providesDirectionalDerivatives="false",
                  providesAdjointDerivatives="false", providesPerElementDependencies="false",
                  canHandleVariableCommunicationStepSize="true", maxOutputDerivativeOrder="0",
                  providesIntermediateUpdate="false", mightReturnEarlyFromDoStep="false",
                  canReturnEarlyAfterIntermediateUpdate="false", hasEventMode="false",
                  providesEvaluateDiscreteStates="false")
    root.append(md.unit_definitions([*md.real_units(table), "s"]))
    root.append(md.log_categories())
    mv = ET.SubElement(root, "ModelVariables")
    variables = md.variables(table)
    ET.SubElement(mv, "Float64", name="time", valueReference=str(len(variables)), causality="independent",
                  variability="continuous", unit="s", description="Simulation time")
    for v in variables:
        attrs = dict(name=v.var.name, valueReference=str(v.vr), description=v.var.description,
                     causality=v.causality, variability=v.variability)
        if v.initial:
            attrs["initial"] = v.initial
        attrs.update(_type_attrs(v))
        ET.SubElement(mv, _FMI3_TYPE[v.var.type], attrs)
    ms = ET.SubElement(root, "ModelStructure")
    for v in variables:   # outputs: no direct feedthrough (see fmi2_model_structure)
        if v.causality == "output":
            ET.SubElement(ms, "Output", valueReference=str(v.vr), dependencies="")
    for v in variables:
        if v.causality in ("output", "calculatedParameter"):
            ET.SubElement(ms, "InitialUnknown", valueReference=str(v.vr))
    an = md.vendor_annotations(table, 3)   # after ModelStructure (FMI 3.0 order)
    if an is not None:
        root.append(an)
    return md.to_bytes(root)


# ------------------------------------------------------------------ documentation
def documentation(component_dir: Path, table: tbl.Table, version: int, platforms: list[Platform]) -> str:
    readme = component_dir / "README.md"
    body = [mdhtml.to_html(readme.read_text()) if readme.exists() else f"<h1>{html.escape(table.model)}</h1>"]
    body.append(f"<h2>Variables of this FMU (FMI {version}.0)</h2>")
    body.append(f"<p>{html.escape(table.description)}</p>")
    rows = ["<tr><th>value reference</th><th>name</th><th>causality</th><th>type</th><th>unit</th>"
            "<th>start</th><th>range</th><th>description</th></tr>"]
    for v in md.variables(table):
        start = v.start_text() if v.has_start else ""
        rng = v.var.range_text if v.var.section == "parameters" else ""
        cells = (str(v.vr), v.var.name, v.causality, v.var.type, v.var.unit, start, rng, v.var.description)
        rows.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
    body.append("<table>\n" + "\n".join(rows) + "\n</table>")
    folders = ", ".join(p.folder(version) for p in platforms)
    body.append(f"<h2>Build</h2><p>Native FMU built by <code>fmus/native.py</code> from the C core and the "
                f"parameter table; binaries: {html.escape(folders)}. <code>sources/</code> holds every file and a "
                "Makefile to rebuild the binary (see its head for the cross compilers).</p>")
    return mdhtml.page(f"{table.model} (hydroleg)", "\n".join(body))


# ------------------------------------------------------------------ FMUs
def _table_path(component_dir: Path) -> Path:
    tables = list(component_dir.glob("*.toml"))
    if len(tables) != 1:
        raise RuntimeError(f"{component_dir}: expected exactly one parameter table (*.toml)")
    return tables[0]


def build_fmu(component_dir: Path, version: int, platforms: list[str], out_dir: Path | None = None) -> Path:
    """Build build/native/fmi<version>/<Model>.fmu with binaries for the platforms given."""
    plats = [platform(p) for p in platforms]
    if not plats:
        raise ValueError("no platform to build for")
    table_path = _table_path(component_dir)
    table = tbl.load(table_path)
    tok = token(component_dir, table_path, version)
    out_dir = out_dir or NATIVE_DIR / f"fmi{version}"
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="hl_native_") as td:
        src = Path(td) / "sources"
        sources = stage_sources(component_dir, table, version, tok, src)
        binaries = {f"binaries/{p.folder(version)}/{table.model}{p.ext}":
                    compile_binary(src, table.model, p, Path(td) / "bin" / p.name / f"{table.model}{p.ext}")
                    for p in plats}
        mdx = model_description_fmi2(table, tok, sources) if version == 2 else model_description_fmi3(table, tok)
        target = out_dir / f"{table.model}.fmu"
        tmp = target.with_suffix(".fmu.part")
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", mdx)
            for arc, path in binaries.items():
                z.write(path, arc)
            for p in sorted(src.iterdir()):
                z.write(p, f"sources/{p.name}")
            z.writestr("documentation/index.html", documentation(component_dir, table, version, plats))
        os.replace(tmp, target)
    return target


def is_current(component_dir: Path, version: int, platforms: list[str], out_dir: Path | None = None) -> bool:
    """The FMU exists, carries the token of today's sources and exactly these platforms' binaries."""
    table_path = _table_path(component_dir)
    model = table_path.stem
    fmu = (out_dir or NATIVE_DIR / f"fmi{version}") / f"{model}.fmu"
    if not fmu.exists():
        return False
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        root = ET.fromstring(z.read("modelDescription.xml"))
    tok = root.get("guid" if version == 2 else "instantiationToken")
    plats = [platform(p) for p in platforms]
    wanted = {f"binaries/{p.folder(version)}/{model}{p.ext}" for p in plats}
    return tok == token(component_dir, table_path, version) and \
        {n for n in names if n.startswith("binaries/")} == wanted


def build_all(platforms: list[str] | None = None, versions=(2, 3), out_root: Path | None = None) -> list[Path]:
    """Every component for FMI 2.0 and 3.0; platforms default to those with a compiler here."""
    platforms = available_platforms() if platforms is None else [platform(p).name for p in platforms]
    out_root = out_root or NATIVE_DIR

    def one(d: Path, v: int) -> Path:   # an FMU carrying today's token and platforms is not rebuilt
        out = out_root / f"fmi{v}"
        if is_current(d, v, platforms, out):
            return out / f"{_table_path(d).stem}.fmu"
        return build_fmu(d, v, platforms, out)
    jobs = [(d, v) for d in component_dirs() for v in versions]
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        futures = [pool.submit(one, d, v) for d, v in jobs]
        return [f.result() for f in futures]


def main(argv: list[str] | None = None) -> None:
    import argparse
    ap = argparse.ArgumentParser(prog="python -m hydroleg.fmus.native", description=__doc__.split("\n\n")[0])
    ap.add_argument("--platform", action="append", type=lambda s: platform(s).name,
                    help=f"build for this platform only (repeatable; {', '.join(PLATFORMS)} or the FMI 2 "
                         "folder names linux64, win64); default: every platform with a compiler here")
    args = ap.parse_args(argv)
    plats = args.platform or available_platforms()
    missing = [p for p in PLATFORMS if p not in plats]
    print(f"platforms: {', '.join(plats)}" + (f" (not built: {', '.join(missing)})" if missing else ""))
    for p in build_all(plats):
        print(f"built {os.path.relpath(p)}")


if __name__ == "__main__":
    main(sys.argv[1:])
